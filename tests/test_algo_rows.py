"""Algorithms as rows of one program (``sweep.algo=[...]``): each row equals the same row trained
alone with ``algo=<id>``; rows take their algo's YAML values; bad combinations end in one line.

Two layers, so that every algo id is covered without compiling a training program per id:

* the surrogate functions, for every id of ``ALGOS``: selected by a traced index among all ids
  (alone and under vmap, where ``lax.switch`` becomes a select), the loss, its diagnostics and
  its gradient equal the one-algo function's. A multi-algo program differs from a one-algo
  program in nothing else (the trainer passes ``hyper.algo_index`` through).
* whole training runs for ids covering every base term (ratio_clip, sqrt_clip, sqrt, ratio,
  logp) and every kind of penalty (none, bc, kl, w2 with the Gaussians' parameters): the rows of
  one program against the runs alone, same keys, same episodes, parameters to float32 rounding.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from overlap_jax.run import compose, config, rows as rows_lib, runs, train
from overlap_jax.tools import report
from overlap_jax.core import surrogates
from overlap_jax.run.config import ConfigError

from conftest import CARTPOLE_TINY
from helpers import assert_close, assert_leaf_close

IDS = tuple(surrogates.ALGOS)
RNG = np.random.default_rng(0)
N = 64
LOGP_OLD = jnp.asarray(RNG.normal(-1.0, 0.3, N), jnp.float32)
LOGP = LOGP_OLD + jnp.asarray(RNG.normal(0.0, 0.3, N), jnp.float32)
ADV = jnp.asarray(RNG.normal(0.0, 1.0, N), jnp.float32)
DIST_OLD = (jnp.asarray(RNG.normal(0, 1, (N, 2)), jnp.float32), jnp.full((N, 2), 0.8, jnp.float32))
DIST_NEW = (DIST_OLD[0] + 0.1, DIST_OLD[1] * 1.1)
EPS, BETA = 0.2, 0.7
# values computed by two differently fused XLA programs agree to float32 rounding
TOL = dict(rtol=2e-6, atol=1e-7)


def _loss(algo, logp, index=None):
    return surrogates.policy_loss(algo, logp, LOGP_OLD, ADV, EPS, BETA, DIST_OLD, DIST_NEW, index=index)


def _selected(lp, k):
    """Everything a program reads of the surrogate, for the row's algo among all ids."""
    loss, info = _loss(IDS, lp, k)
    grad = jax.grad(lambda l: _loss(IDS, l, k)[0])(lp)
    clip = surrogates.ratio_diagnostics(IDS, lp, LOGP_OLD, ADV, EPS, index=k)["clip_frac"]
    pen = surrogates.penalty_value(IDS, surrogates.ratios(lp, LOGP_OLD), DIST_OLD, DIST_NEW, index=k)
    return loss, info, grad, clip, pen, surrogates.has_penalty(IDS, k)


def test_selected_surrogate_equals_one_algo_surrogate():
    """Every id, selected by a traced index among all ids (one compiled program for all), gives
    the one-algo loss, info, gradient, clip fraction, penalty and penalty flag."""
    selected = jax.jit(_selected)
    for i, algo in enumerate(IDS):
        loss, info, g, clip, pen, has_pen = selected(LOGP, jnp.asarray(i, jnp.int32))
        loss1, info1 = _loss(algo, LOGP)
        np.testing.assert_allclose(loss, loss1, **TOL, err_msg=algo)
        np.testing.assert_allclose(g, jax.grad(lambda lp: _loss(algo, lp)[0])(LOGP), **TOL, err_msg=algo)
        for k in info1:
            np.testing.assert_allclose(info[k], info1[k], **TOL, err_msg=f"{algo} {k}")
        d1 = surrogates.ratio_diagnostics(algo, LOGP, LOGP_OLD, ADV, EPS)
        assert float(clip) == float(d1["clip_frac"]), algo
        x = surrogates.ratios(LOGP, LOGP_OLD)
        np.testing.assert_allclose(pen, surrogates.penalty_value(surrogates.get(algo), x, DIST_OLD, DIST_NEW),
                                   **TOL, err_msg=algo)
        assert bool(has_pen) == (surrogates.get(algo).penalty is not None), algo


def test_selection_under_vmap_is_per_row():
    """Under vmap (a batched index: every branch computed, one selected per row), row k's loss
    and gradient are those of its own algo, for all ids at once."""
    idx = jnp.arange(len(IDS), dtype=jnp.int32)
    lp = jnp.broadcast_to(LOGP, (len(IDS), N))
    loss = jax.jit(jax.vmap(lambda l, k: _loss(IDS, l, k)[0]))(lp, idx)
    grads = jax.jit(jax.vmap(jax.grad(lambda l, k: _loss(IDS, l, k)[0])))(lp, idx)
    for k, algo in enumerate(IDS):
        np.testing.assert_allclose(loss[k], _loss(algo, LOGP)[0], **TOL, err_msg=algo)
        np.testing.assert_allclose(grads[k], jax.grad(lambda l: _loss(algo, l)[0])(LOGP), **TOL, err_msg=algo)
    # the losses really differ between algos (the index reached the selection)
    assert len(set(np.round(np.asarray(loss), 5))) > 5


def test_multi_algo_loss_needs_an_index():
    with pytest.raises(ValueError, match="pass index"):
        _loss(("ppo", "bppo"), LOGP)


# ---- configuration ----------------------------------------------------------------------------

# The shared tiny CartPole layout (conftest.CARTPOLE_TINY) without its algo: bppo trained alone
# is then the session's cartpole_run itself.
TINY = [o for o in CARTPOLE_TINY if not o.startswith(("env=", "algo="))]


def test_rows_take_their_algos_yaml_values_and_swept_values_win():
    """Row order: first sweep key slowest, seeds fastest; btrpo's rows get its YAML beta (1.0),
    ppo's the default (0.0), as algo=<id> gives; a plain override applies to every algo and a
    swept value beats both."""
    cfg = config.load(["env=cartpole", "seeds=2", "sweep.algo=[ppo,btrpo]"])
    assert cfg.static.algo == "ppo+btrpo" and cfg.static.algo_ids == ("ppo", "btrpo")
    rows = rows_lib.rows(cfg)
    assert [(r.seed, r.hyper["algo"]) for r in rows] == [(0, "ppo"), (1, "ppo"), (0, "btrpo"), (1, "btrpo")]
    _, h = rows_lib.row_inputs(cfg, rows)
    assert h.algo_index.dtype == jnp.int32 and h.algo_index.tolist() == [0, 0, 1, 1]
    alone = {a: config.load(["env=cartpole", f"algo={a}"]).hyper for a in ("ppo", "btrpo")}
    assert h.beta.tolist() == [alone["ppo"].beta] * 2 + [alone["btrpo"].beta] * 2 == [0.0, 0.0, 1.0, 1.0]
    cfg = config.load(["env=cartpole", "seeds=1", "beta=0.25", "sweep.algo=[ppo,btrpo]", "sweep.beta=[0.5,2.0]"])
    _, h = rows_lib.row_inputs(cfg, rows_lib.rows(cfg))
    assert h.beta.tolist() == [0.5, 2.0, 0.5, 2.0]  # the algo key given first: it is the slowest
    cfg = config.load(["env=cartpole", "seeds=1", "beta=0.25", "sweep.algo=[ppo,btrpo]"])
    assert rows_lib.row_inputs(cfg, rows_lib.rows(cfg))[1].beta.tolist() == [0.25, 0.25]


@pytest.mark.parametrize("overrides, message", [
    (["sweep.algo=[ppo,wpo]"], "algo=wpo needs continuous actions"),
    (["sweep.algo=[ppo,bppo]", "clip_eps=1.5"], "clip_eps must be < 1 for bppo"),
    (["sweep.algo=[ppo,bppo]", "sweep.clip_eps=[0.2,1.5]"], "clip_eps must be < 1 for bppo"),
    (["sweep.algo=[ppo,trpo]"], "different update rules"),
    (["sweep.algo=[ppo,ppo_typo]"], "unknown algo 'ppo_typo'"),
    (["sweep.algo=[ppo,ppo]"], "repeats a value"),
    (["algo=ppo", "sweep.algo=[ppo,bppo]"], "given plainly"),
])
def test_bad_algo_sweeps_end_in_one_line(overrides, message):
    with pytest.raises(ConfigError, match=message) as e:
        config.load(["env=cartpole", *overrides])
    assert "\n" not in str(e.value)


def test_algos_with_different_static_keys_cannot_share_a_program():
    """Two algos whose composed configs differ in a static key: one line naming the key."""
    a = compose.mapping(["algo=ppo"])
    b = dict(compose.mapping(["algo=bppo"]), epochs=7)
    with pytest.raises(ConfigError, match=r"algo=ppo and algo=bppo set different static keys \(epochs\)"):
        config._algo_rows({"ppo": a, "bppo": b}, ("ppo", "bppo"))


# ---- whole runs -------------------------------------------------------------------------------

quiet = lambda *a, **k: None  # noqa: E731


def _compare_rows(multi: dict, alone: dict, k: int, seeds: int, discrete: bool = True) -> None:
    """Rows k*seeds ... of ``multi`` against ``alone`` (two programs: see tests/helpers.py).
    Discrete actions: the same episodes (identical sampled actions give identical integer
    returns); continuous actions: the rewards depend on the action values, so the returns, like
    the parameters, agree to float32 rounding (the two programs fuse the loss differently)."""
    sl = slice(k * seeds, (k + 1) * seeds)
    for key in ("final_return", "final_eval_return_det"):
        if discrete:
            assert multi[key][sl] == alone[key], key
        else:
            assert_close(multi[key][sl], alone[key], err_msg=key)
    for a, b in zip(jax.tree.leaves(multi["_state"]), jax.tree.leaves(alone["_state"])):
        a, b = np.asarray(a)[sl], np.asarray(b)
        if np.issubdtype(b.dtype, np.floating):
            assert_leaf_close(a, b)
        else:  # counters and PRNG keys: exact by construction
            np.testing.assert_array_equal(a, b)


@pytest.fixture(scope="module")
def cartpole_algo_rows(tmp_path_factory):
    d = str(tmp_path_factory.mktemp("algo_rows") / "run")
    cfg = config.load(["env=cartpole", *TINY, "sweep.algo=[ppo,bppo,btrpo,trpo_kl,vpg]", f"run_dir={d}"])
    return d, train.run(cfg, runs.prepare(cfg), log=quiet)


@pytest.mark.parametrize("k, algo", list(enumerate(["ppo", "bppo", "btrpo", "trpo_kl", "vpg"])))
def test_cartpole_algo_rows_equal_runs_alone(cartpole_algo_rows, cartpole_run, k, algo):
    _, multi = cartpole_algo_rows
    if algo == "bppo":  # the session's CARTPOLE_TINY run is bppo alone
        alone = cartpole_run[1]
    else:
        alone = train.run(config.load(["env=cartpole", *TINY, f"algo={algo}"]), None, log=quiet)
    _compare_rows(multi, alone, k, 2)


@pytest.mark.slow
def test_continuous_algo_rows_with_wpo_equal_runs_alone():
    """wpo's W2 penalty reads the Gaussians' parameters: wpo's row (beside a ppo row, whose
    equality with ppo alone the CartPole test checks) equals wpo trained alone."""
    env = ["env=mountain_car_continuous", *TINY, "seeds=1"]
    multi = train.run(config.load(env + ["sweep.algo=[ppo,wpo]"]), None, log=quiet)
    _compare_rows(multi, train.run(config.load(env + ["algo=wpo"]), None, log=quiet), 1, 1, discrete=False)


def test_algo_rows_carry_hp_algo_and_resume_config(cartpole_algo_rows):
    """metrics.csv / eval.csv carry hp_algo per row; the summary's grid names each algo; the run
    directory's config reads back to the same program (resume)."""
    d, summary = cartpole_algo_rows
    df = runs.read_metrics(d)
    assert list(df.columns[:3]) == ["row", "seed", "hp_algo"]
    first = df[df["update"] == 1].sort_values("row")
    assert first.hp_algo.tolist() == [a for a in ["ppo", "bppo", "btrpo", "trpo_kl", "vpg"] for _ in (0, 1)]
    assert (df[df.hp_algo == "btrpo"].beta == 1.0).all() and (df[df.hp_algo == "ppo"].beta == 0.0).all()
    assert "hp_algo" in runs.read_metrics(d, "eval.csv").columns
    assert [g["hyper"]["algo"] for g in summary["grid"]] == ["ppo", "bppo", "btrpo", "trpo_kl", "vpg"]
    # the report groups the rows by their algo and names each method after it
    res = report.load([d])
    assert res.scores.groupby("method").size().to_dict() == {a: 2 for a in ["ppo", "bppo", "btrpo", "trpo_kl", "vpg"]}
    assert (res.scores.algo == res.scores.method).all()
    assert set(res.curves.algo) == {"ppo", "bppo", "btrpo", "trpo_kl", "vpg"}
    with open(f"{d}/config.yaml") as f:
        saved = config.from_saved(yaml.safe_load(f))
    cfg = config.load(["env=cartpole", *TINY, "sweep.algo=[ppo,bppo,btrpo,trpo_kl,vpg]", f"run_dir={d}"])
    assert saved.static == cfg.static and saved.algo_hyper == cfg.algo_hyper and saved.sweep == cfg.sweep
