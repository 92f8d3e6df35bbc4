"""Rows: the runs one compiled program trains side by side.

``sweep.lr=[1e-4,3e-4] sweep.clip_eps=[0.1,0.2] seeds=4`` gives R = 2 x 2 x 4 = 16 rows: the
cartesian grid of the traced sweep (first key slowest) times the seeds (fastest). Row
``g * seeds + k`` is grid point ``g`` with seed ``seed + k`` and uses the same PRNG key as a plain
run with ``seed=seed+k``, so every row is the run you would get by setting those values by hand.
The traced hyperparameters (``options.Hyper``) get a leading axis R and are vmapped together with
the keys. Under ``jax.distributed.initialize()`` each process takes the rows with
``row % process_count == process_index`` (rows are independent: no cross-host communication).
"""

from __future__ import annotations

import itertools
import json
from typing import Any, Collection, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from overlap_jax.run.schema import Config
from overlap_jax.core.options import Hyper
# prng_keys lives in the core, beside trainer.seed_keys (which needs it and must not import
# the run layer); rows keeps the name, the rows' keys are made with it
from overlap_jax.core.trainer import prng_keys
from overlap_jax.run.stats import iqm


class Row(NamedTuple):
    """One trained row: its index, its seed and the values of every swept key."""

    row: int
    seed: int
    hyper: dict[str, Any]


# ---- rows ---------------------------------------------------------------------------------


def as_rows(rows: Sequence[Any], offset: int = 0) -> list[Row]:
    """``Row``s as they are; plain seeds become rows ``offset + i`` with no swept values."""
    return [r if isinstance(r, Row) else Row(offset + i, int(r), {}) for i, r in enumerate(rows)]


def rows(cfg: Config) -> list[Row]:
    """The rows of ``cfg``: grid points of the traced sweep (first key slowest) x seeds. The
    values of a static-sweep program (``cfg.program``) are part of every row's ``hyper``."""
    keys = [k for k, _ in cfg.sweep]
    grid = list(itertools.product(*(v for _, v in cfg.sweep)))  # [()] without a sweep
    fixed = dict(cfg.program)
    out = []
    for g, point in enumerate(grid):
        for k in range(cfg.seeds):
            out.append(Row(g * cfg.seeds + k, cfg.seed + k, {**fixed, **dict(zip(keys, point))}))
    return out


def row_inputs(cfg: Config, rows: Sequence[Row]) -> tuple[jax.Array, Hyper]:
    """PRNG keys [R, 2] and a ``Hyper`` of float32 arrays [R] for ``rows``. A row's value of a
    key is its swept value, else its algo's (multi-algo programs: ``cfg.algo_hyper``, as
    ``algo=<id>`` would give), else ``cfg.hyper``'s; ``algo_index`` says which of
    ``cfg.static.algo_ids`` it trains."""
    keys = prng_keys([r.seed for r in rows])
    names = list(cfg.hyper.values())  # Hyper's and the rule's traced options
    cache: dict = {}  # the rows of one grid point share their values: computed once per point
    values = [_row_values(cfg, names, r, cache) for r in rows]
    table = np.asarray([v[0] for v in values], np.float32).reshape(len(rows), len(names))
    index = np.asarray([v[1] for v in values], np.int32)
    hyper = cfg.hyper.with_values(**{k: jnp.asarray(table[:, i]) for i, k in enumerate(names)})
    return keys, hyper.replace(algo_index=jnp.asarray(index))


def _row_values(cfg: Config, names: Sequence[str], r: Row, cache: dict) -> tuple[tuple[float, ...], int]:
    """(every traced value of ``names``, algo index) of row ``r``, looked up in ``cache`` by its
    swept values."""
    at = tuple(sorted((k, repr(v)) for k, v in r.hyper.items()))
    if at not in cache:
        ids = cfg.static.algo_ids
        base = dict(cfg.algo_hyper).get(r.hyper.get("algo"), cfg.hyper).values()
        cache[at] = (tuple(float(r.hyper.get(n, base[n])) for n in names),
                     ids.index(r.hyper["algo"]) if len(ids) > 1 else 0)
    return cache[at]


def hp_keys(cfg: Config) -> list[str]:
    """The swept keys, as they become ``hp_<key>`` columns (static-program keys first)."""
    return [k for k, _ in cfg.program] + [k for k, _ in cfg.sweep]


def process_share(all_rows: Sequence[Row], index: int, count: int) -> list[Row]:
    """The rows process ``index`` of ``count`` trains (round robin, so shares differ by <= 1)."""
    return [r for r in all_rows if r.row % count == index]


def local_rows(cfg: Config) -> list[Row]:
    """``rows(cfg)``, restricted to this process's share when several processes run."""
    r = rows(cfg)
    n = jax.process_count()
    return process_share(r, jax.process_index(), n) if n > 1 else r


# ---- results ------------------------------------------------------------------------------


def row_records(rows: Sequence[Row]) -> list[dict[str, Any]]:
    """``summary.json``'s ``rows``: one ``{"row", "seed", "hyper"}`` per row."""
    return [{"row": r.row, "seed": r.seed, "hyper": jsonable(r.hyper)} for r in rows]


def grid_summary(rows: Sequence[Row], final: np.ndarray, eval_det: np.ndarray | None = None,
                 failed: Collection[int] = ()) -> list[dict[str, Any]]:
    """Per grid point (rows with equal ``hyper``): its rows, seeds, mean and IQM of ``final``
    (training episodes) and of ``eval_det`` (the last deterministic evaluation), if given. Rows
    whose ``row`` is in ``failed`` (stopped by the NaN/Inf guard) are left out of the means and
    listed as ``failed_rows``; a point whose rows all failed has None for them."""
    groups: dict[str, list[int]] = {}
    for i, r in enumerate(rows):
        groups.setdefault(json.dumps(jsonable(r.hyper)), []).append(i)
    out = []
    for key, idx in groups.items():
        ok = [i for i in idx if rows[i].row not in failed]
        x = np.asarray(final)[ok]
        g = {"hyper": json.loads(key), "rows": [rows[i].row for i in idx],
             "seeds": [rows[i].seed for i in idx],
             "final_return_mean": float(x.mean()) if ok else None,
             "final_return_iqm": iqm(x) if ok else None}
        if eval_det is not None:
            e = np.asarray(eval_det)[ok]
            g.update(final_eval_return_det_mean=float(e.mean()) if ok else None,
                     final_eval_return_det_iqm=iqm(e) if ok else None)
        if len(ok) < len(idx):
            g["failed_rows"] = [rows[i].row for i in idx if rows[i].row in failed]
        out.append(g)
    return out


def jsonable(h: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in h.items()}


def hp_text(v: Any) -> str:
    """A swept value as a CSV cell: numbers as %.7g, lists as 64x64."""
    if isinstance(v, (list, tuple)):
        return "x".join(str(x) for x in v)
    if isinstance(v, float):
        return f"{v:.7g}"
    return str(v)
