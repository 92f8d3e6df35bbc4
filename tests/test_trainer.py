"""The pure program: shapes, finiteness, vmapped seeds equal single runs, learning on CartPole."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from overlap_jax.run import config
from overlap_jax.core.trainer import EVAL_NAMES, METRIC_NAMES, Trainer, make_train, seed_keys

import learning
from conftest import NOTEBOOK_OVERRIDES, TINY_NET, load
from helpers import assert_close, assert_metrics_match, assert_trees_close

TINY = ("env=cartpole", "total_steps=2048", *NOTEBOOK_OVERRIDES)  # 4 updates of 4 envs x 128 steps


@pytest.fixture(scope="module")
def vmapped_run():
    """3 seeds in one program: the notebook's in-notebook task too (conftest.NOTEBOOK_OVERRIDES)."""
    cfg = load(*TINY, "algo=bppo")
    train = make_train(cfg)
    return cfg, train, jax.jit(jax.vmap(train))(seed_keys(0, 3))


def test_metrics_shapes_and_finite(vmapped_run):
    cfg, _, (state, metrics) = vmapped_run
    assert set(metrics) == set(METRIC_NAMES) | set(EVAL_NAMES)
    for name, v in metrics.items():
        assert v.shape == (3, cfg.static.num_updates), name
        assert np.all(np.isfinite(v)), name  # 4 updates: eval_interval 1, every update evaluated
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
    rounding (helpers.py). Bit-exactness does not hold on XLA:CPU: reductions are code-generated
    differently for a [3, B] than for a [B] operand and differ in the last bit (measured: <= 1e-7
    absolute after 4 updates). optim.py removes the larger sources (Adam's pow, divisions by
    broadcast scalars) that made whole trajectories diverge."""
    _, train, (state, metrics) = vmapped_run
    k = 1
    s1, m1 = jax.jit(train)(seed_keys(1, 1)[0])
    assert_metrics_match(jax.tree.map(lambda x: x[k], metrics), m1, METRIC_NAMES + EVAL_NAMES)
    assert_trees_close(jax.tree.map(lambda x: x[k], state.params), s1.params)


def test_single_update_under_vmap_equals_alone():
    """From the same initial states, one update (rollout, GAE, all epochs, Adam, clipping) gives
    the same parameters for a seed inside a vmapped batch and alone, to float32 rounding
    (helpers.py; bit for bit on the CPUs measured, Intel and AMD EPYC, but a [3]-row and an
    unbatched program are two programs). Before optim.py, Adam's pow alone made them differ by
    ~1e-4. (The initialisation itself is only equal to rounding: its Gram-Schmidt mat-vecs
    compile differently batched.)"""
    cfg = load(*TINY, "algo=bppo")
    tr = Trainer(cfg.static)
    h = cfg.hyper.as_arrays()
    init = jax.jit(tr.init)
    states = [init(k, h) for k in seed_keys(0, 3)]
    batched = jax.tree.map(lambda *xs: jax.numpy.stack(xs), *states)
    p3 = jax.jit(jax.vmap(lambda st: tr.update(st, h)[0].params))(batched)
    p1 = jax.jit(lambda st: tr.update(st, h)[0].params)(states[1])
    assert_trees_close(jax.tree.map(lambda x: x[1], p3), p1)


def test_seeds_differ(vmapped_run):
    _, _, (_, metrics) = vmapped_run
    r = np.asarray(metrics["ratio_max"])
    assert not np.array_equal(r[0], r[1])


def test_hyper_is_traced_not_static():
    """Changing lr / clip_eps / beta / adam_eps reuses one compiled program (they are inputs), and
    the changes reach the update: beta is reported, adam_eps moves the parameters. (This test
    also holds what test_adam_eps_is_a_traced_hyperparameter checked, on its own program.)"""
    cfg = load(*TINY, "algo=btrpo")
    tr = Trainer(cfg.static)
    h = cfg.hyper.as_arrays()
    f = jax.jit(lambda key, h: tr.update(tr.init(key, h), h))
    s1, _ = f(jax.random.PRNGKey(0), h)
    h2 = h.replace(lr=h.lr * 3, clip_eps=h.clip_eps * 0.5, beta=h.beta + 1.0)
    _, m2 = f(jax.random.PRNGKey(0), h2)
    s3, _ = f(jax.random.PRNGKey(0), h.replace(adam_eps=h.adam_eps * 1e5))  # 1e-5 -> 1
    assert f._cache_size() == 1
    assert float(m2["beta"]) == pytest.approx(float(h.beta) + 1.0)
    assert _max_param_diff(s1, s3) > 1e-5


@pytest.mark.slow
def test_vpg_and_penalised_algos_run():
    """vpg, trpo_kl and bppo_kl train with finite metrics, as rows of one program (one compile:
    test_algo_rows checks that a row equals its algo run alone)."""
    from overlap_jax.run import rows as rows_lib

    cfg = load("env=cartpole", "total_steps=512", "num_envs=4", "num_steps=128", *TINY_NET,
               "eval_every=0", "seeds=1", "sweep.algo=[vpg,trpo_kl,bppo_kl]")
    rs = rows_lib.rows(cfg)
    _, m = jax.jit(jax.vmap(make_train(cfg)))(*rows_lib.row_inputs(cfg, rs))
    assert [r.hyper["algo"] for r in rs] == ["vpg", "trpo_kl", "bppo_kl"]
    for i, r in enumerate(rs):
        assert all(np.all(np.isfinite(np.asarray(v)[i])) for v in m.values()), r.hyper["algo"]


@pytest.mark.slow
def test_evaluation_schedule_and_training_untouched():
    """Evaluations run after every eval_every-th update and after the last; they use their own
    envs and RNG stream, so the training metrics equal those of a run without evaluation: the
    same episodes exactly, the rest to float32 rounding (two programs: helpers.py)."""
    tiny = ("env=cartpole", "total_steps=1024", "num_envs=4", "num_steps=32", "algo=ppo", *TINY_NET)
    keys = seed_keys(0, 2)
    _, m = jax.jit(jax.vmap(make_train(load(*tiny, "eval_every=3", "eval_episodes=3"))))(keys)
    _, m0 = jax.jit(jax.vmap(make_train(load(*tiny, "eval_every=0"))))(keys)
    assert set(m0) == set(METRIC_NAMES)
    evaluated = np.flatnonzero(np.isfinite(np.asarray(m["eval_return_det"][0])))
    np.testing.assert_array_equal(evaluated + 1, [3, 6, 8])
    assert_metrics_match(m, m0, METRIC_NAMES)
    # CartPole pays 1 per step: return == length, within the 500-step limit
    for mode in ("det", "stoch"):
        r, n = np.asarray(m[f"eval_return_{mode}"]), np.asarray(m[f"eval_length_{mode}"])
        np.testing.assert_array_equal(r[:, evaluated], n[:, evaluated])
        assert np.all((n[:, evaluated] >= 1) & (n[:, evaluated] <= 500))


def test_a_chunk_evaluates_its_recorded_snapshots_from_a_traced_start_too():
    """``update_chunk`` records the evaluated updates' snapshots and evaluates them in the same
    program (the CLI's path, inside): from a Python-int start it has exactly the schedule's
    slots (3 of 8 updates at eval_every=3), from a traced one the most a chunk can have (4, one
    skipped); both give the same episodes (CartPole: integer returns and lengths)."""
    cfg = load("env=cartpole", "total_steps=1024", "num_envs=4", "num_steps=32", "algo=ppo", *TINY_NET,
               "eval_every=3", "eval_episodes=2")
    tr, h = Trainer(cfg.static), cfg.hyper.as_arrays()
    assert tr.eval_slots(8, 0) == 3 and tr.eval_slots(8, jnp.int32(0)) == 4 and tr.eval_slots(2, 3) == 0
    st = tr.init(jax.random.PRNGKey(0), h)
    fixed = jax.jit(lambda s: tr.update_chunk(s, h, 8, 0)[1])(st)
    traced = jax.jit(lambda s, u: tr.update_chunk(s, h, 8, u)[1])(st, jnp.int32(0))
    np.testing.assert_array_equal(np.flatnonzero(np.isfinite(np.asarray(fixed["eval_return_det"]))) + 1, [3, 6, 8])
    for name in EVAL_NAMES:
        np.testing.assert_array_equal(np.asarray(fixed[name]), np.asarray(traced[name]), err_msg=name)


def test_evaluate_matches_python_loop():
    """Trainer.evaluate's deterministic episodes equal a plain Python loop over the single-env
    adapter from the same reset keys, with argmax actions, stopping at the first termination.
    Exact across the two programs: CartPole's return and length are step counts, equal whenever
    every argmax agrees (logits within rounding of a tie would be needed to differ)."""
    cfg = load("env=cartpole", "total_steps=1024", "num_envs=4", "num_steps=32", "algo=ppo", *TINY_NET)
    tr = Trainer(cfg.static)
    state = jax.jit(tr.init)(jax.random.PRNGKey(3), cfg.hyper.as_arrays())
    n, key = 3, jax.random.PRNGKey(7)
    res = jax.jit(tr.evaluate, static_argnums=3)(state.params, state.obs_stats, key, n)
    # the key derivation of Trainer.evaluate -> VecEnv.reset
    k_env, _ = jax.random.split(key)
    _, k = jax.random.split(k_env)
    reset_keys = jax.random.split(k, 2 * n)
    env = tr.env.env
    act = jax.jit(lambda obs: tr.act(state.params, state.obs_stats, obs[None])[0])
    step = jax.jit(env.step)
    for i in range(n):
        st, obs = env.reset(reset_keys[i])
        ret, length = 0.0, 0
        while length < tr.env.max_episode_steps:
            st, obs, r, term = step(jax.random.PRNGKey(0), st, act(obs))
            ret, length = ret + float(r), length + 1
            if bool(term):
                break
        assert float(res.return_det[i]) == ret and float(res.length_det[i]) == length, i


@pytest.mark.slow
def test_ppo_and_bppo_learn_cartpole():
    """ppo and bppo as rows of one program (the default conventions, cartpole.yaml's layout,
    150k env steps, no evaluation): at least 1 of the 3 seeds of each scores >= 475
    (``learning.CARTPOLE_SGD``). Without the evaluation episodes the program compiles in ~10 s
    instead of ~16 and trains the same: at eval_every=0 seeds 0-63 of both algos score exactly
    what they scored with evaluation (128 of 128 equal; evaluation has its own envs and RNG), so
    the 192-seed rates below, measured with evaluation, are this layout's.

    Measured on the 2-core AMD EPYC at this layout (``experiments/learning_rates.py``, pooled in
    results/learning_tests/rates.csv): below 475, ppo 1 of 192 seeds (p = 0.005, 95% upper bound
    0.025), bppo 5 of 192 (p = 0.026, upper 0.054); the test then fails with probability 1.8e-5
    per run (1.8e-4 at the upper bounds; with 4 seeds needing 2, as before, 7e-5 and 6.6e-4, at
    a third more time). At 100k steps (the layout before) ppo 7 and bppo 4 of 64 stalled, and the
    old "mean of 4 seeds >= 475" failed about 1 run in 5. With the advantages' sign flipped every
    seed scores 8.7, with lr = 1e-9 21-25: the test fails."""
    learning.CARTPOLE_SGD.assert_passes()


@pytest.mark.slow
def test_ppo_with_brax_conventions_learns_cartpole():
    """ppo with brax.training's conventions (``conventions=brax``: segment GAE recomputed per
    minibatch, observation statistics updated first, lecun init, Adam eps 1e-8; 8-step segments
    for CartPole's 32-step rollouts), 150k env steps, no evaluation (as the test above: 64 of 64
    seeds score what they did with evaluation): at least 1 of 3 seeds scores >= 475
    (``learning.CARTPOLE_PPO_BRAX``).

    Measured (2-core AMD EPYC, results/learning_tests/rates.csv): 0 of 64 seeds below 475 (95%
    upper bound of p 0.046): the test fails with probability 9.7e-5 per run at that bound (with
    4 seeds needing 2, as before, 3.7e-4). At 100k steps 4 of 64 stalled (233-454). With the
    advantages' sign flipped every seed scores 8.7-8.8: the test fails."""
    learning.CARTPOLE_PPO_BRAX.assert_passes()


# ---- brax.training's conventions, as options (unroll_length, recompute_adv, obs_norm_update,
# network.init, adam_eps, entropy) -------------------------------------------------------------


def test_tanh_sample_entropy_against_hand_computed():
    """entropy=tanh_sample: the pre-squash Gaussian's entropy plus log(1 - tanh(u)^2) at
    u = mean + std * noise, summed over action dimensions; stable where tanh saturates; its
    gradient pulls the mean towards 0 (the exact Gaussian entropy does not depend on it)."""
    from overlap_jax.core.networks import ActionHead

    head = ActionHead(discrete=False, squash="tanh")
    mean, std, noise = np.array([0.5, -1.0]), np.array([0.3, 0.8]), np.array([1.0, -0.5])
    u = mean + std * noise
    gauss = np.sum(0.5 * np.log(2 * np.pi * np.e * std ** 2))
    want = gauss + np.sum(np.log(1.0 - np.tanh(u) ** 2))
    got = head.entropy((jnp.asarray(mean), jnp.asarray(std)), "tanh_sample", jnp.asarray(noise))
    np.testing.assert_allclose(float(got), want, rtol=1e-5)
    np.testing.assert_allclose(float(head.entropy((jnp.asarray(mean), jnp.asarray(std)))), gauss, rtol=1e-6)
    far = head.entropy((jnp.array([30.0]), jnp.array([1.0])), "tanh_sample", jnp.zeros(1))
    np.testing.assert_allclose(float(far), 0.5 * np.log(2 * np.pi * np.e) + 2 * (np.log(2) - 30), rtol=1e-5)
    g = jax.grad(lambda m: head.entropy((m, jnp.asarray(std)), "tanh_sample", jnp.asarray(noise)))(jnp.asarray(mean))
    assert float(g[0]) < 0 < float(g[1])  # u = 0.8 and -1.4: the bonus pushes both towards 0


@pytest.mark.slow
def test_tanh_sample_entropy_in_the_update_uses_the_rollout_noise():
    """In the loss, entropy=tanh_sample evaluates log(1 - tanh(u)^2) at mean + std * noise with
    the rollout's noise; with one epoch of one minibatch the loss sees the rollout's policy, so
    u is the stored action and the reported entropy is computable from the batch alone."""
    cfg = load("env=mountain_car_continuous", "algo=ppo", "num_envs=4", "num_steps=16",
               "total_steps=64", "epochs=1", "minibatches=1", "network.squash=tanh",
               "entropy=tanh_sample", *TINY_NET)
    tr, hyper = Trainer(cfg.static), cfg.hyper.as_arrays()
    state = tr.init(jax.random.PRNGKey(0), hyper)
    _, k_roll, _ = jax.random.split(state.key, 3)
    _, _, batch, _, _ = tr.collect(state.params, state.obs_stats, state.env_state, k_roll, hyper)
    _, metrics = jax.jit(tr.update)(state, hyper)
    std, u = np.asarray(batch.dist_params[1], np.float64), np.asarray(batch.action, np.float64)
    want = np.mean(np.sum(0.5 * np.log(2 * np.pi * np.e * std ** 2) + np.log(1 - np.tanh(u) ** 2), axis=-1))
    gauss = np.mean(np.sum(0.5 * np.log(2 * np.pi * np.e * std ** 2), axis=-1))
    np.testing.assert_allclose(float(metrics["entropy"]), want, rtol=1e-4)
    assert want < gauss - 1e-3  # the squashing term is really there


SMALL = ("env=cartpole", "algo=ppo", "num_envs=4", "num_steps=16", "total_steps=64", *TINY_NET)


def _init(*overrides):
    cfg = load(*SMALL, *overrides)
    tr, hyper = Trainer(cfg.static), cfg.hyper.as_arrays()
    return tr, hyper, tr.init(jax.random.PRNGKey(0), hyper)


def _one_update(*overrides):
    tr, hyper, state = _init(*overrides)
    return tr, hyper, state, jax.jit(tr.update)(state, hyper)


def _max_param_diff(a, b) -> float:
    return max(float(np.max(np.abs(np.asarray(x) - np.asarray(y))))
               for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params)))


@pytest.mark.slow
def test_recompute_adv_with_one_minibatch_equals_rollout_gae(unroll=4):
    """With one epoch of one minibatch the critic is still the rollout's when the loss recomputes
    GAE, so recomputing must change nothing; with more minibatches it must (the recomputing
    program with 2 minibatches is the next test's)."""
    base = ("epochs=1", "minibatches=1", f"unroll_length={unroll}")
    _, _, _, (fixed, _) = _one_update(*base)
    _, _, _, (recomputed, _) = _one_update(*base, "recompute_adv=true")
    assert_trees_close(fixed.params, recomputed.params)  # two programs, the same arithmetic
    more = ("minibatches=2", f"unroll_length={unroll}")
    _, _, _, (fixed, _) = _one_update(*more)
    _, _, _, (recomputed, _) = _one_update(*more, "recompute_adv=true")
    assert _max_param_diff(fixed, recomputed) > 1e-4


def test_unroll_length_cuts_gae_into_independent_segments():
    """GAE with unroll_length=L equals GAE run on each L-step segment alone, bootstrapping the
    segment's last step from V(s_{t+1}); the segments tensor holds the same steps, env-major."""
    from overlap_jax.core import gae

    L = 4
    tr, hyper, state, _ = _one_update(f"unroll_length={L}", "recompute_adv=true", "minibatches=2")
    env_state, traj, batch, nxt, _ = tr.collect(state.params, state.obs_stats, state.env_state,
                                             state.key, hyper)
    T, N = traj.reward.shape
    adv = np.asarray(batch.adv).reshape(T, N)
    for j in range(T // L):
        sl = slice(j * L, (j + 1) * L)
        ref, _ = gae.gae(traj.reward[sl] * hyper.reward_scale, traj.value[sl], nxt[sl], traj.terminated[sl],
                         traj.terminated[sl] | traj.truncated[sl], hyper.gamma, hyper.gae_lambda)
        np.testing.assert_allclose(adv[sl], ref, rtol=1e-5, atol=1e-6)
    whole, _ = gae.gae(traj.reward * hyper.reward_scale, traj.value, nxt, traj.terminated,
                       traj.terminated | traj.truncated, hyper.gamma, hyper.gae_lambda)
    assert np.max(np.abs(np.asarray(whole) - adv)) > 1e-3  # the cut matters
    seg = tr.segments(traj, env_state, nxt, batch, state.obs_stats, hyper)
    assert seg.obs.shape == (N * T // L, L, traj.obs.shape[-1])
    e, j = 2, 1  # segment k = e * (T / L) + j holds env e's steps j*L .. j*L + L - 1
    k = e * (T // L) + j
    np.testing.assert_array_equal(seg.action[k], traj.action[j * L:(j + 1) * L, e])
    np.testing.assert_allclose(seg.obs[k], state.obs_stats.normalize(traj.obs[j * L:(j + 1) * L, e]), rtol=1e-5)
    np.testing.assert_allclose(seg.boot_obs[k], state.obs_stats.normalize(traj.obs[(j + 1) * L, e]), rtol=1e-5)
    last = e * (T // L) + T // L - 1  # the env's last segment bootstraps from the state after the rollout
    np.testing.assert_allclose(seg.boot_obs[last], state.obs_stats.normalize(env_state.obs[e]), rtol=1e-5)


def test_obs_norm_update_before_trains_on_the_updated_normalisation():
    """With a negligible lr the policy does not move, so the ratios are exactly 1 when the update
    sees the rollout's normalisation ("after") and not 1 when the statistics absorbed the batch
    first ("before", brax's order); the statistics after the update are the same (to float32
    rounding: two programs, helpers.py)."""
    _, _, _, (after, m_after) = _one_update("lr=1e-12", "anneal_lr=false")
    _, _, _, (before, m_before) = _one_update("lr=1e-12", "anneal_lr=false", "obs_norm_update=before")
    assert abs(float(m_after["ratio_max"]) - 1) < 1e-5 and abs(float(m_after["ratio_min"]) - 1) < 1e-5
    assert float(m_before["ratio_max"]) - float(m_before["ratio_min"]) > 1e-2
    assert_trees_close(after.obs_stats, before.obs_stats)


def test_lecun_uniform_init_every_layer():
    """network.init=lecun_uniform: every kernel within +-sqrt(3 / fan_in), output layers
    included (orthogonal keeps the policy's output layer at gain 0.01)."""
    for init, small_out in (("lecun_uniform", False), ("orthogonal", True)):
        _, _, state = _init(f"network.init={init}", "network.policy_hidden=[256,256]")
        dense = state.params["actor"]["params"]["MLP_0"]
        for name, layer in dense.items():
            w = np.asarray(layer["kernel"])
            if init == "lecun_uniform":
                limit = np.sqrt(3.0 / w.shape[0])
                assert np.abs(w).max() <= limit and np.abs(w).max() > 0.9 * limit, name
        out = np.asarray(dense["Dense_2"]["kernel"])
        assert (np.abs(out).max() < 0.02) == small_out


def test_conventions_brax_sets_every_option_and_command_line_wins():
    s, h = (lambda c: (c.static, c.hyper))(load("env=humanoid", "conventions=brax"))
    assert (s.unroll_length, s.recompute_adv, s.obs_norm_update, s.init) == (10, True, "before", "lecun_uniform")
    assert h.adam_eps == 1e-8 and s.num_steps == 160  # the env's own keys stay
    default = load("env=humanoid").static  # humanoid's YAML takes brax's segment GAE only
    assert (default.unroll_length, default.recompute_adv, default.obs_norm_update, default.init) == (
        10, True, "after", "orthogonal")
    ant = load("env=ant").static
    assert (ant.unroll_length, ant.recompute_adv, ant.obs_norm_update, ant.init) == (0, False, "after", "orthogonal")
    assert load("env=humanoid", "conventions=brax", "unroll_length=20").static.unroll_length == 20


# ---- PureJaxRL's conventions, as options (truncation, vf_clip) --------------------------------


def test_truncation_terminate_ends_the_return_at_a_time_limit():
    """truncation=terminate: a truncated step's advantage is r - V(s), as at a termination (the
    final observation's value is not read); the default bootstraps it from V(final obs). Both
    equal GAE by hand from the same rollout (CartPole with a 5-step time limit)."""
    from overlap_jax.core import gae

    for mode in ("bootstrap", "terminate"):
        tr, hyper, state = _init("env.episode_length=5", f"truncation={mode}")
        _, traj, batch, nxt, _ = tr.collect(state.params, state.obs_stats, state.env_state, state.key, hyper)
        assert bool(traj.truncated.any())
        ends = traj.terminated | traj.truncated
        term = ends if mode == "terminate" else traj.terminated
        want, _ = gae.gae(traj.reward * hyper.reward_scale, traj.value, nxt, term, ends,
                          hyper.gamma, hyper.gae_lambda)
        adv = np.asarray(batch.adv).reshape(traj.reward.shape)
        np.testing.assert_allclose(adv, want, rtol=1e-5, atol=1e-6)
        at = np.asarray(traj.truncated)
        r_minus_v = np.asarray(traj.reward * hyper.reward_scale - traj.value)[at]
        if mode == "terminate":
            np.testing.assert_allclose(adv[at], r_minus_v, rtol=1e-5, atol=1e-6)
        else:
            assert np.all(np.abs(adv[at] - r_minus_v) > 1e-3)  # V(final obs) enters


def test_value_clipping_against_hand_computed():
    """vf_clip > 0: per sample the larger of (V - target)^2 and (V_old + clip(V - V_old, +-c) -
    target)^2, halved and averaged; vf_clip = 0 is the plain squared error; a sample whose V moved
    past the clip towards its target gets no gradient (its clipped error is the larger)."""
    from overlap_jax.core.rules.losses import value_loss

    v, t, old = np.array([1.0, 0.1, 2.0, -1.0]), np.array([3.0, 0.5, 0.0, -1.2]), np.array([0.5, 0.2, 2.1, -0.4])
    c = 0.2
    clipped = old + np.clip(v - old, -c, c)
    want = 0.5 * np.mean(np.maximum((v - t) ** 2, (clipped - t) ** 2))
    got = value_loss(jnp.asarray(v), jnp.asarray(t), jnp.asarray(old), c)
    np.testing.assert_allclose(float(got), want, rtol=1e-6)
    plain = value_loss(jnp.asarray(v), jnp.asarray(t), jnp.asarray(old), 0.0)
    np.testing.assert_allclose(float(plain), 0.5 * np.mean((v - t) ** 2), rtol=1e-6)
    g = np.asarray(jax.grad(lambda x: value_loss(x, jnp.asarray(t), jnp.asarray(old), c))(jnp.asarray(v)))
    # sample 0 moved +0.5 (> c) towards its target 3: the clipped error 2.3^2 is the larger, no gradient;
    # sample 3 moved -0.6 (> c) towards its target -1.2, to -1.0: unclipped error 0.04 < clipped 0.36, no gradient;
    # samples 1 and 2 (moved -0.1, within c) have the plain gradient (v - t) / n
    assert g[0] == 0.0 and g[3] == 0.0
    np.testing.assert_allclose(g[1:3], (v[1:3] - t[1:3]) / 4, rtol=1e-6)
