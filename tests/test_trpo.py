"""Beyond the paper's baselines: real TRPO and the overlap-constrained natural step
(``rules.natural.NaturalStep``), and the adaptive-beta algos."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from overlap_jax.run import config, rows
from overlap_jax.core import divergences, surrogates
from overlap_jax.core.rules.losses import policy_terms
from overlap_jax.core.trainer import Trainer, make_train, seed_keys

import learning
from conftest import TINY_NET, load

CARTPOLE = ("env=cartpole", "num_envs=4", "num_steps=32", "total_steps=4096", *TINY_NET)
MOUNTAIN = ("env=mountain_car_continuous", "num_envs=4", "num_steps=32", "minibatches=2",
            "total_steps=4096", *TINY_NET)


def fixed_batch(cfg: config.Config):
    """The trainer, its initial state and one prepared batch of the initial policy."""
    tr = Trainer(cfg.static)
    hyper = cfg.hyper.as_arrays()
    state = jax.jit(tr.init)(jax.random.PRNGKey(1), hyper)

    @jax.jit
    def batch_of(state):
        env_state, traj, batch, next_values, _ = tr.collect(state.params, state.obs_stats, state.env_state,
                                                            jax.random.PRNGKey(2), hyper)
        return tr.prepare(state.obs_stats, env_state, traj, batch, next_values, hyper)[0]
    return tr, hyper, state, batch_of(state)


@pytest.mark.parametrize("env", [CARTPOLE, MOUNTAIN], ids=["categorical", "gaussian"])
@pytest.mark.parametrize("algo", ["trpo", "btrpo_natural"])
def test_one_natural_step_keeps_its_trust_region_and_improves_the_surrogate(algo, env):
    """On a fixed batch: the accepted step's closed-form KL (trpo) or H^2 = 1 - BC
    (btrpo_natural) against the policy before it is within the bound, the objective (surrogate +
    entropy bonus) increases, and the reported numbers are those of the returned parameters."""
    cfg = load(*env, f"algo={algo}")
    tr, hyper, state, batch = fixed_batch(cfg)
    actor0 = state.params["actor"]
    new, (pl, ent, gnorm, extra) = jax.jit(lambda a, b: tr.rule.policy_step(a, b, hyper, state.beta))(actor0, batch)
    old_d, new_d = tr.actor.apply(actor0, batch.obs), tr.actor.apply(new, batch.obs)
    kl = float(jnp.mean(divergences.policy_kl(tr.spec.discrete, old_d, new_d)))
    h2 = 1.0 - float(jnp.mean(divergences.policy_bc(tr.spec.discrete, old_d, new_d)))
    measured, bound = (kl, cfg.hyper.rule.max_kl) if algo == "trpo" else (h2, cfg.hyper.rule.max_h2)
    assert bool(extra["step_accepted"]) and 0 < measured <= bound * (1 + 1e-4), (measured, bound)
    assert float(extra["constraint_after"]) == pytest.approx(measured, rel=1e-3, abs=1e-7)
    def objective(a):  # maximised: the surrogate plus the entropy bonus
        pl, ent = policy_terms(tr.model, tr.actor.apply(a, batch.obs), batch.action, batch.logp,
                               batch.dist_params, batch.adv, hyper, state.beta)
        return -pl + hyper.ent_coef * ent
    gain = float(objective(new) - objective(actor0))
    assert gain > 0 and gain == pytest.approx(float(extra["surrogate_gain"]), rel=1e-3, abs=1e-6)
    assert float(extra["cg_residual"]) < float(gnorm)  # CG made progress on F x = g
    assert 0.5 * measured / bound > 0.05  # the step uses its trust region (not a vanishing step)


def test_natural_step_keeps_the_old_policy_when_nothing_improves():
    """Zero advantages and no entropy bonus: no step improves the surrogate, so the line search
    accepts none and the actor is returned bit for bit."""
    cfg = load(*CARTPOLE, "algo=trpo", "ent_coef=0", "line_search_steps=3")
    tr, hyper, state, batch = fixed_batch(cfg)
    batch = batch._replace(adv=jnp.zeros_like(batch.adv))
    new, (_, _, _, extra) = jax.jit(lambda a: tr.rule.policy_step(a, batch, hyper, state.beta))(
        state.params["actor"])
    assert not bool(extra["step_accepted"]) and float(extra["backtracks"]) == 3
    assert float(extra["surrogate_gain"]) == 0.0 and float(extra["step_size"]) == 0.0
    for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(state.params["actor"])):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_trpo_seed_of_a_vmapped_run_equals_that_seed_alone():
    """Seed 1 of a 2-seed vmapped trpo run against the same seed trained alone (float32-aware:
    the CG reductions are batched differently)."""
    cfg = load(*CARTPOLE, "algo=trpo", "total_steps=1024", "eval_every=0")
    train = make_train(cfg)
    keys = seed_keys(0, 2)
    _, both = jax.jit(jax.vmap(train))(keys)
    _, alone = jax.jit(train)(keys[1])
    for name in ("episode_return", "policy_loss", "kl_exact", "step_size", "constraint_after"):
        np.testing.assert_allclose(np.asarray(both[name])[1], np.asarray(alone[name]), rtol=2e-4, atol=1e-6,
                                   err_msg=name)


def test_adaptive_beta_moves_the_right_way():
    """Doubled above 1.5 x target, halved below target / 1.5, unchanged between, kept in
    [beta_min, beta_max]; never for a surrogate without a penalty."""
    cfg = load(*CARTPOLE, "algo=btrpo_adaptive", "beta_target=0.01", "beta_min=0.1", "beta_max=4")
    tr = Trainer(cfg.static)
    h = cfg.hyper.as_arrays()
    step = lambda beta, penalty: float(tr.rule.next_beta(jnp.float32(beta), jnp.float32(penalty), h))  # noqa: E731
    assert step(1.0, 0.02) == 2.0 and step(1.0, 0.005) == 0.5 and step(1.0, 0.01) == 1.0
    assert step(3.0, 0.5) == 4.0 and step(0.15, 0.0) == pytest.approx(0.1)  # clipped to the range
    beta = 1.0
    for p in [0.1] * 5 + [0.0] * 10:  # a synthetic run: too far, then too close
        beta = step(beta, p)
    assert beta == pytest.approx(0.1)
    plain = Trainer(load(*CARTPOLE, "algo=trpo", "adaptive_beta=true").static)
    assert float(plain.rule.next_beta(jnp.float32(1.0), jnp.float32(1.0), h)) == 1.0


@pytest.mark.parametrize("algo,penalty", [("btrpo_adaptive", "bc"), ("ppo_kl_adaptive", "kl")])
def test_adaptive_algos_adapt_on_their_own_divergence(algo, penalty):
    """The named adaptive algos turn adaptive_beta on, and the penalty next_beta reads (the
    trainer's ``penalty`` diagnostic) is their own divergence's estimate of the batch."""
    cfg = load(*CARTPOLE, f"algo={algo}")
    assert cfg.static.adaptive_beta and surrogates.get(algo).penalty == penalty
    log_r = jnp.asarray([0.3, -0.2, 0.05, 0.0])
    got = surrogates.penalty_value(algo, surrogates.ratios(log_r, jnp.zeros(4)), None, None)
    np.testing.assert_allclose(float(got), float(jnp.mean(divergences.ESTIMATORS[penalty](log_r))), rtol=1e-6)


def test_natural_algos_refuse_what_they_cannot_do():
    with pytest.raises(config.ConfigError, match="recompute_adv=true .* does not apply"):
        load(*CARTPOLE, "algo=trpo", "recompute_adv=true", "unroll_length=8")
    with pytest.raises(config.ConfigError, match="different update rules"):
        load(*CARTPOLE, "sweep.algo=[ppo,trpo]")


@pytest.mark.slow
def test_trpo_and_btrpo_natural_learn_cartpole():
    """trpo and btrpo_natural as rows of one program (cartpole.yaml's options at 4 envs x 16
    steps per update, 75k env steps: 1171 updates of 64 steps; no evaluation): at least 1 of the
    3 seeds of each scores >= 475 (``learning.CARTPOLE_NATURAL``).

    Measured (2-core AMD EPYC, results/learning_tests/rates.csv), seeds 32-127: below 475, trpo
    1 of 96 (p = 0.010, 95% upper bound 0.048), btrpo_natural 4 of 96 (p = 0.042, upper 0.093);
    the test fails with probability 7.4e-5 per run (9.1e-4 at the upper bounds). With the
    32-seed probe that chose the layout (seeds 0-31: 1 and 0 below) trpo 2 of 128, btrpo_natural
    4 of 128: 3.4e-5 (4.6e-4). With the advantages' sign flipped every seed scores 8.7-9.4, with
    max_kl = max_h2 = lr = 1e-9 (no step) 19-28 (4 seeds each): the test fails. The natural
    steps' progress is per update: the same 300k steps in 293 updates of 32 envs stalled 7 and
    10 of 32 seeds, 60k steps of cartpole.yaml's 8 x 32 (234 updates) 14 and 12 of 32. At this
    layout a seed's last 10 updates end about 1-2 episodes of 500 steps, so its score is often
    the last finished episode's return. The layout before, cartpole.yaml's 8 envs x 32 steps at
    300k (1171 updates of 256 steps, 4x the training), had trpo 3 of 96 and btrpo_natural 0 of
    96 below 475, 3e-5 per run (5.2e-4 at the upper bounds)."""
    learning.CARTPOLE_NATURAL.assert_passes()


def test_trpo_resume_is_exact(tmp_path):
    """A trpo run stopped after a checkpoint and resumed writes the same metrics.csv, byte for
    byte, as the run without the stop (the natural rule's state is the critic's Adam: it is in
    the checkpoint like every rule's ``opt_state``; same compiled program, same inputs)."""
    from overlap_jax.run import resume, runs, train

    ov = [*CARTPOLE, "algo=trpo", "total_steps=2048", "seeds=2", "updates_per_chunk=4",
          "checkpoint_every=8", "eval_every=8", "eval_episodes=2", "progress=false"]
    whole, stopped = str(tmp_path / "whole"), str(tmp_path / "stopped")
    quiet = lambda *a: None  # noqa: E731
    for d in (whole, stopped):
        os.makedirs(d)
    train.run(load(*ov, f"run_dir={whole}"), whole, log=quiet)
    train.run(load(*ov, f"run_dir={stopped}"), stopped, log=quiet, stop_after=8)
    train.run(resume.resume_config(stopped), stopped, log=quiet, resume=True)
    for name in ("metrics.csv", "eval.csv"):
        with open(os.path.join(whole, name)) as a, open(os.path.join(stopped, name)) as b:
            assert a.read() == b.read(), name
    assert runs.read_summary(stopped)["resumed_from"] == 8
