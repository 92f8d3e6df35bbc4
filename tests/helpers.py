"""Comparisons of results from two different compiled programs (tests import them from here).

Two programs that compute the same thing with other shapes -- a grid row of an 8-row program
against the same configuration in a 2-row one, a seed inside a vmapped batch against the seed
alone, a sharded against an unsharded run, 8 rows as 4 sequential 2-row chunks, evaluation in
its own program or inside the chunk -- agree exactly where that holds by construction and to
float32 rounding elsewhere. XLA:CPU compiles a reduction's order from its operand's shape
([rows, batch] or [batch]) and the processor's vector units, so whether two such programs agree
bit for bit depends on the CPU (AMD EPYC with AVX2 and Intel with AVX-512 differ). The same
compiled program run twice on the same inputs (resume, determinism) is bit-exact everywhere and
is compared with plain equality in the tests, each with its reason next to it.
"""

from __future__ import annotations

from typing import Any, Iterable

import jax
import numpy as np
import pandas as pd

# float32 (24-bit significand): one rounding difference in a reduction is ~1e-7 relative, and
# training for tens of updates carries it to ~1e-6. Measured: a grid row of an 8-row program
# against the same run in a 2-row one, 32 updates (AMD EPYC): <= 2e-6 absolute on value_loss and
# grad_norm (scale 1-10); sharded over 4 devices against 1: <= 1e-6, and <= 6e-6 on metrics of
# scale 1-10 after 16 updates of 64x64 networks (Intel Xeon). RTOL bounds that, with margin for
# other CPUs, on quantities of scale >= ~0.1. ATOL is for quantities that can be near zero
# (explained_var, policy_loss, kl, h2, log-ratio means, small weights), where no relative bound
# holds: 1 - x for x near 1 keeps the absolute rounding of x (~1e-7) and loses the relative one
# (measured there: <= 4e-7 absolute, up to 1e-2 relative).
RTOL = 2e-5
ATOL = 2e-6
# A row-partitioned (shard_map, 4 devices) program against the unpartitioned one, when the suite
# compiles with XLA's elemental emitters (conftest): the same episodes, and float metrics within
# <= 2e-4 absolute (grad_norm, of scale ~2) and <= 7e-5 (logr_min, explained_var, near zero) after
# 32 updates (AMD EPYC; with the fusion emitters <= 1e-6). (rtol, atol), about 3x that.
SHARDED_TOL = (2e-4, 2e-4)

# Exact in every program by construction: counts and integers (a sum of integers < 2**24 is exact
# in any order), the update / env-step counters, the lr schedule (one elementwise IEEE operation of
# the same inputs whatever the shape), the swept values, the NaN/Inf bitmask, and episode lengths
# (means of integers over the same finished episodes: a sum exact in any order, one division).
# They presuppose identical trajectories: the same keys draw the same actions unless a
# probability differs by rounding exactly at a draw's threshold, which no test has ever hit.
EXACT_COLUMNS = frozenset({
    "row", "seed", "update", "env_steps", "episodes", "episode_length", "nonfinite", "lr",
    "length_det", "length_stoch", "eval_length_det", "eval_length_stoch",
})
# CartPole pays 1 per step: its returns are integer-valued, hence exact like the lengths.
CARTPOLE_EXACT = EXACT_COLUMNS | {"episode_return", "return_det", "return_stoch",
                                  "eval_return_det", "eval_return_stoch"}


def _is_exact(name: str, exact: Iterable[str]) -> bool:
    return name in exact or name.startswith("hp_")


def assert_close(a: Any, b: Any, err_msg: str = "", tol: tuple[float, float] = (RTOL, ATOL)) -> None:
    """Float arrays from two programs: equal to float32 rounding (``tol`` = (rtol, atol); NaN = NaN)."""
    np.testing.assert_allclose(np.asarray(a, np.float64), np.asarray(b, np.float64), rtol=tol[0],
                               atol=tol[1], equal_nan=True, err_msg=err_msg)


def assert_leaf_close(a: Any, b: Any, err_msg: str = "") -> None:
    """A float leaf of a train state (a weight matrix, a bias, an Adam moment) from two programs:
    equal to float32 rounding at the leaf's own scale, ``|a - b| <= ATOL + RTOL * max|b|``. An
    element's error after training is the accumulated rounding of its gradients, whose size does
    not shrink with the element (measured: a 0.018 weight of a leaf of scale 1 off by 3e-6 after
    32 updates, a multi-algo row against the algo alone), so the elementwise relative bound of
    ``assert_close`` is wrong for a leaf's small elements."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    scale = float(np.max(np.abs(b[np.isfinite(b)]), initial=0.0))
    np.testing.assert_allclose(a, b, rtol=0, atol=ATOL + RTOL * scale, equal_nan=True, err_msg=err_msg)


def assert_frames_match(a: pd.DataFrame, b: pd.DataFrame, exact: Iterable[str] = CARTPOLE_EXACT,
                        tol: tuple[float, float] = (RTOL, ATOL)) -> None:
    """metrics.csv / eval.csv frames (same rows in the same order) of two programs: the same
    columns, ``exact`` columns (and every ``hp_*``) equal, every other column ``assert_close``."""
    exact = frozenset(exact)
    assert list(a.columns) == list(b.columns), (list(a.columns), list(b.columns))
    assert len(a) == len(b), (len(a), len(b))
    a, b = a.reset_index(drop=True), b.reset_index(drop=True)
    same = [c for c in a.columns if _is_exact(c, exact)]
    pd.testing.assert_frame_equal(a[same], b[same], check_dtype=False)
    for c in a.columns:
        if c not in same:
            assert_close(a[c].to_numpy(float), b[c].to_numpy(float), err_msg=c, tol=tol)


def assert_metrics_match(a: dict[str, Any], b: dict[str, Any], names: Iterable[str],
                         exact: Iterable[str] = CARTPOLE_EXACT) -> None:
    """Per-update metric arrays of two programs (``{name: array}``), as ``assert_frames_match``."""
    exact = frozenset(exact)
    for name in names:
        x, y = np.asarray(a[name]), np.asarray(b[name])
        assert x.shape == y.shape, (name, x.shape, y.shape)
        if _is_exact(name, exact):
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            assert_close(x, y, err_msg=name)


def assert_trees_close(a: Any, b: Any) -> None:
    """Two pytrees (train states, parameters) of two programs: the same structure and shapes;
    integer, boolean and key leaves (counters, RNG keys, env flags) equal, float leaves
    ``assert_leaf_close``."""
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for i, (x, y) in enumerate(zip(jax.tree.leaves(a), jax.tree.leaves(b))):
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape, (i, x.shape, y.shape)
        if np.issubdtype(x.dtype, np.floating):
            assert_leaf_close(x, y, err_msg=f"leaf {i}")
        else:
            np.testing.assert_array_equal(x, y, err_msg=f"leaf {i}")
