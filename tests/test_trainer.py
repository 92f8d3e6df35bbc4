"""The pure program: shapes, finiteness, vmapped seeds equal single runs, learning on CartPole."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from overlap_jax import config
from overlap_jax.trainer import METRIC_NAMES, Trainer, make_train, seed_keys

from conftest import load

TINY = ("env=cartpole", "total_steps=2048", "num_envs=4", "num_steps=128")


@pytest.fixture(scope="module")
def vmapped_run():
    cfg = load(*TINY, "algo=bppo")
    train = make_train(cfg)
    return cfg, train, jax.jit(jax.vmap(train))(seed_keys(0, 3))


def test_metrics_shapes_and_finite(vmapped_run):
    cfg, _, (state, metrics) = vmapped_run
    assert set(metrics) == set(METRIC_NAMES)
    for name, v in metrics.items():
        assert v.shape == (3, cfg.static.num_updates), name
        assert np.all(np.isfinite(v)), name
    assert np.all(np.asarray(state.update) == cfg.static.num_updates)
    # sanity of diagnostics: ratios positive, min <= mean <= max, bc in (0, 1.01]
    m = {k: np.asarray(v) for k, v in metrics.items()}
    assert np.all(m["ratio_min"] > 0)
    assert np.all(m["ratio_min"] <= m["ratio_mean"]) and np.all(m["ratio_mean"] <= m["ratio_max"])
    assert np.all(m["ratio_p99"] <= m["ratio_max"])
    assert np.all(m["kl_exact"] >= 0) and np.all(m["bc_exact"] <= 1.0 + 1e-6)
    np.testing.assert_allclose(m["h2"], 1 - m["bc"], atol=1e-6)
    # lr anneals linearly from lr: update u uses lr * (1 - u / num_updates)
    n = cfg.static.num_updates
    np.testing.assert_allclose(m["lr"][0], cfg.hyper.lr * (1 - np.arange(n) / n), rtol=1e-5)


def test_seed_k_of_vmapped_equals_single_run(vmapped_run):
    """Seed k trained inside a vmapped batch follows the same trajectory as the seed trained alone:
    identical episodes (every sampled action agreed) and parameters/metrics equal to float32
    rounding. Bit-exactness does not hold on XLA:CPU: reductions are code-generated differently
    for a [3, B] than for a [B] operand and differ in the last bit (measured: <= 1e-7 absolute
    after 4 updates). optim.py removes the larger sources (Adam's pow, divisions by broadcast
    scalars) that made whole trajectories diverge."""
    _, train, (state, metrics) = vmapped_run
    k = 1
    s1, m1 = jax.jit(train)(seed_keys(1, 1)[0])
    for name in ("episode_return", "episode_length", "episodes"):
        np.testing.assert_array_equal(np.asarray(metrics[name][k]), np.asarray(m1[name]), err_msg=name)
    for name in METRIC_NAMES:
        np.testing.assert_allclose(np.asarray(metrics[name][k]), np.asarray(m1[name]),
                                   rtol=2e-5, atol=1e-6, err_msg=name)
    for a, b in zip(jax.tree.leaves(state.params), jax.tree.leaves(s1.params)):
        np.testing.assert_allclose(np.asarray(a[k]), np.asarray(b), rtol=1e-5, atol=1e-6)


def test_single_update_params_bit_exact_under_vmap():
    """From the same initial states, one update (rollout, GAE, all epochs, Adam, clipping) gives
    bit-identical parameters for a seed inside a vmapped batch and alone. (The initialisation
    itself is only equal to rounding: its Gram-Schmidt mat-vecs compile differently batched.)"""
    cfg = load(*TINY, "algo=bppo")
    tr = Trainer(cfg.static)
    h = cfg.hyper.as_arrays()
    init = jax.jit(tr.init)
    states = [init(k, h) for k in seed_keys(0, 3)]
    batched = jax.tree.map(lambda *xs: jax.numpy.stack(xs), *states)
    p3 = jax.jit(jax.vmap(lambda st: tr.update(st, h)[0].params))(batched)
    p1 = jax.jit(lambda st: tr.update(st, h)[0].params)(states[1])
    for a, b in zip(jax.tree.leaves(p3), jax.tree.leaves(p1)):
        np.testing.assert_array_equal(np.asarray(a[1]), np.asarray(b))


def test_seeds_differ(vmapped_run):
    _, _, (_, metrics) = vmapped_run
    r = np.asarray(metrics["ratio_max"])
    assert not np.array_equal(r[0], r[1])


def test_hyper_is_traced_not_static():
    """Changing lr / clip_eps / beta reuses one compiled program (they are inputs)."""
    cfg = load(*TINY, "algo=btrpo")
    tr = Trainer(cfg.static)
    h = cfg.hyper.as_arrays()
    f = jax.jit(lambda key, h: tr.update(tr.init(key, h), h))
    f(jax.random.PRNGKey(0), h)
    h2 = h.replace(lr=h.lr * 3, clip_eps=h.clip_eps * 0.5, beta=h.beta + 1.0)
    _, m2 = f(jax.random.PRNGKey(0), h2)
    assert f._cache_size() == 1
    assert float(m2["beta"]) == pytest.approx(float(h.beta) + 1.0)


def test_vpg_and_penalised_algos_run():
    for algo in ("vpg", "trpo_kl", "bppo_kl"):
        cfg = load("env=cartpole", "total_steps=512", "num_envs=4", "num_steps=128", f"algo={algo}")
        _, m = jax.jit(make_train(cfg))(jax.random.PRNGKey(0))
        assert all(np.all(np.isfinite(v)) for v in m.values()), algo


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "bppo"])
def test_learns_cartpole(algo):
    """ppo and bppo reach mean return >= 475 on CartPole-v1 with the default budget."""
    cfg = load("env=cartpole", f"algo={algo}")
    _, m = jax.jit(jax.vmap(make_train(cfg)))(seed_keys(0, cfg.seeds))
    final = np.asarray(m["episode_return"])[:, -10:].mean(axis=1)
    print(algo, final)
    assert final.mean() >= 475, final
