"""Recurrent cores (``network.core=gru|lstm``, issue 50): the state restarts exactly where an
episode ends, the update's first forward pass reproduces the rollout's log-probabilities, every
update rule trains through a core, seeds stay rows of one program, a resume is bit-exact with
the cores' state in the checkpoint, evaluation and rendering carry the state, and a GRU learns a
memory task that no feed-forward policy can score on (bsuite's MemoryChain)."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import learning
from conftest import TINY_NET
from helpers import assert_trees_close
from overlap_jax.run import checkpoint, config, resume, runs, train
from overlap_jax.core import cores
from overlap_jax.tools import evaluate
from overlap_jax.core.networks import Core
from overlap_jax.core.trainer import Trainer, make_train

# 8 updates of 4 envs x 16 steps in sequences of 8 (MemoryChain's 6-step episodes end inside
# sequences and across their boundaries), 2 updates per compiled call
GRU_TINY = ["env=memory_chain", "algo=bppo", "network.core=gru", "network.core_size=8", *TINY_NET,
            "num_envs=4", "num_steps=16", "sequence_length=8", "minibatches=2", "epochs=2",
            "total_steps=512", "seeds=2", "updates_per_chunk=2", "checkpoint_every=4", "eval_every=4",
            "eval_episodes=2", "progress=false"]


def _collect(overrides, lr=None):
    """A trainer, its initial state and one ``collect`` of it (jitted)."""
    cfg = config.load(overrides + ([f"lr={lr}"] if lr else []))
    tr, hyper = Trainer(cfg.static), cfg.hyper.as_arrays()
    st = jax.jit(tr.init)(jax.random.PRNGKey(3), hyper)
    out = jax.jit(lambda s: tr.collect(s.params, s.obs_stats, s.env_state, s.key, hyper, s.core))(st)
    return tr, st, out


def test_core_restarts_exactly_after_an_episode_ends():
    """Hand-built, rows of one call: sequence A ends episodes at steps 2 and 5. Its steps 0-2 are
    those of the same sequence without ends (B), which differs from step 3 on; steps 3-5 are a
    fresh sequence's (zero state, C) over the same inputs, and 6-7 too (C after its own end, and D,
    which reaches them from another state through an end); A's final state is D's; a sequence
    ending at its last step (C) leaves the initial state (zeros)."""
    k = jax.random.split(jax.random.PRNGKey(0), 4)
    x0, junk = jax.random.normal(k[0], (8, 3)), jax.random.normal(k[1], (8, 3))
    h0, h1 = jax.random.normal(k[2], (6,)), jax.random.normal(k[3], (6,))
    x = jnp.stack([x0, x0, jnp.concatenate([x0[3:], junk[:3]]), jnp.concatenate([junk[:6], x0[6:]])])
    h = jnp.stack([h0, h0, jnp.zeros(6), h1])
    done = np.zeros((4, 8), bool)
    done[0, [2, 5]] = done[2, [2, 7]] = done[3, 5] = True
    core = Core("gru", 6)
    params = core.init(jax.random.PRNGKey(2), h, x, jnp.asarray(done))
    (hA, hB, hC, hD), (yA, yB, yC, yD) = jax.jit(core.apply)(params, h, x, jnp.asarray(done))
    close = dict(rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(yA[:3], yB[:3], **close)
    np.testing.assert_allclose(yA[3:6], yC[:3], **close)
    np.testing.assert_allclose(yA[6:], yC[3:5], **close)
    np.testing.assert_allclose(yA[6:], yD[6:], **close)
    np.testing.assert_allclose(hA, hD, **close)
    assert np.abs(np.asarray(yA[3] - yB[3])).max() > 1e-3  # the reset matters
    assert not np.any(np.asarray(hC)) and np.any(np.asarray(hB))
    assert cores.initial_state("gru", 6, 2).shape == (2, 6)


def test_rollout_state_is_zero_exactly_after_episode_ends():
    """One-step sequences store the cores' state before every step: it is exactly zero at the
    rollout's first step (fresh envs) and after every step that ended an episode (MemoryChain:
    every 6th), and nowhere else; the state carried into the next rollout follows the same rule."""
    tr, st, (_, traj, batch, _, core) = _collect(GRU_TINY + ["sequence_length=1"])
    n, t = tr.static.num_envs, tr.static.num_steps
    done = np.asarray(traj.terminated | traj.truncated).T  # [N, T]
    assert done.sum() >= 8  # episodes end inside the rollout
    expect_zero = np.concatenate([np.ones((n, 1), bool), done[:, :-1]], axis=1)
    for net in ("actor", "critic"):
        starts = np.asarray(batch.core[net]).reshape(n, t, -1)
        is_zero = ~np.any(starts, axis=-1)
        np.testing.assert_array_equal(is_zero, expect_zero, err_msg=net)
        np.testing.assert_array_equal(~np.any(np.asarray(core[net]), axis=-1), done[:, -1], err_msg=net)
    np.testing.assert_array_equal(np.asarray(batch.done).reshape(n, t), done)


@pytest.mark.parametrize("overrides", [
    GRU_TINY,
    ["env=mountain_car_continuous", "algo=wpo", "network.core=lstm", "network.core_size=8", *TINY_NET,
     "num_envs=4", "num_steps=32", "sequence_length=8", "env.episode_length=20", "minibatches=2"],
], ids=["gru-discrete", "lstm-gaussian"])
def test_first_epoch_recomputes_the_rollouts_log_probs(overrides):
    """The update re-runs the cores over each stored sequence from its stored state: at the
    rollout's parameters, on shuffled sequences as a minibatch draws them, the log-probabilities
    and values are the rollout's (ratio 1) to float32 rounding, episodes ending (MemoryChain) or
    truncated (MountainCar at 20 steps, V(final obs) in the rollout) inside the sequences."""
    tr, st, (_, traj, batch, _, _) = _collect(overrides)
    assert np.any(np.asarray(batch.done)[:, :-1])  # an episode ends inside a sequence
    perm = jax.random.permutation(jax.random.PRNGKey(0), tr.static.num_sequences)
    mb = jax.tree.map(lambda x: x[perm], batch)
    dist, value = jax.jit(tr.model.forward)(st.params, mb)
    steps = mb.steps()
    logp = tr.head.dist(dist).log_prob(steps.action)
    ratio = np.exp(np.asarray(logp - steps.logp))
    assert np.abs(ratio - 1).max() < 2e-5, np.abs(ratio - 1).max()
    np.testing.assert_allclose(np.asarray(value), np.asarray(steps.value), rtol=1e-5, atol=1e-5)


def test_feed_forward_policy_cannot_score_on_memory_chain():
    """Why MemoryChain is a memory task: the bit is in the first two observations (gymnax's step
    returns the observation of the state it started from), the later ones are the same for either
    bit, and the state moves whatever the actions; the 6th step pays +1 for the action equal to
    the bit and -1 for the other. A feed-forward policy's 6th action, taken on the 6th observation,
    has the same distribution under both bits (each drawn with probability 1/2), so its expected
    return is 0. (Measured at the learning test's layout, tests/learning.py's MEMORY_CHAIN_GRU, with
    network.core=none: 128 seeds in [-0.10, 0.15], mean 0.014.)"""
    from overlap_jax.envs import make_env

    env = make_env("memory_chain")
    runs_by_bit = {}
    for seed in range(16):
        state, obs = env.reset(jax.random.PRNGKey(seed))
        bit = int(state.context[0])
        if bit in runs_by_bit:
            continue
        seen, pay = [np.asarray(obs)], {}
        for a in range(2):  # the same steps with either action at every step
            s, o, rewards = state, obs, []
            for t in range(6):
                s, o, r, term = env.step(jax.random.PRNGKey(t), s, jnp.asarray(a))
                rewards.append(float(r))
                if a == 0:
                    seen.append(np.asarray(o))
            assert bool(term)
            pay[a] = rewards
        runs_by_bit[bit] = (seen, pay)
    (seen0, pay0), (seen1, pay1) = runs_by_bit[0], runs_by_bit[1]
    assert not np.array_equal(seen0[1], seen1[1])  # the bit is in the first observations ...
    for a, b in zip(seen0[2:], seen1[2:]):
        np.testing.assert_array_equal(a, b)  # ... and in no later one
    for pay, bit in ((pay0, 0), (pay1, 1)):
        assert pay[bit][:-1] == pay[1 - bit][:-1] == [0.0] * 5
        assert (pay[bit][-1], pay[1 - bit][-1]) == (1.0, -1.0)


@pytest.mark.slow
def test_gru_learns_memory_chain():
    """ppo and bppo with a GRU (core_size 32) as rows of one program on MemoryChain, 8 envs x 32
    steps, 6,144 env steps: at least 2 of 3 seeds per algo score >= 0.8 (the last 10 updates'
    training episodes; +1 is every episode right) (``learning.MEMORY_CHAIN_GRU``).

    Measured on the 2-core AMD EPYC at this layout, compiled as the suite compiles it (runner
    ``jit-suite``; ``XLA_FLAGS`` of conftest.py, ``experiments/learning_rates.py memory-chain-gru
    --seeds 256``, in results/learning_tests/rates.csv; the same with XLA's defaults): every one of
    256 seeds per algo scores in [0.96, 1.0] (p = 0, 95% upper bound 0.0116), so the test fails
    with probability 0 per run at p and 8.1e-4 at the upper bounds. A feed-forward policy at the
    same layout (``--set network.core=none``, 64 seeds per algo) scores in [-0.10, 0.15], as it
    must (``test_feed_forward_policy_cannot_score_on_memory_chain``); with the advantages' sign
    flipped (``--broken sign``, 8 seeds per algo) every seed scores -1.0: the test fails."""
    learning.MEMORY_CHAIN_GRU.assert_passes()


def test_natural_rules_train_through_a_gru():
    """trpo and btrpo_natural (rows of one program): the natural step's Fisher-vector products and
    line search run through the actor's core over the sequences, the critic's Adam through its
    own; steps are accepted and within the trust region, every number finite."""
    cfg = config.load([o for o in GRU_TINY if not o.startswith("algo=")]
                      + ["sweep.algo=[trpo,btrpo_natural]", "total_steps=256", "eval_every=0"])
    from overlap_jax.run import rows as rows_lib

    keys, hyper = rows_lib.row_inputs(cfg, rows_lib.rows(cfg))
    state, m = jax.jit(jax.vmap(make_train(cfg)))(keys, hyper)
    m = jax.device_get(m)
    assert all(np.all(np.isfinite(v[~np.isnan(v)])) for v in m.values())
    assert np.asarray(m["step_accepted"]).mean() > 0.5
    after = np.asarray(m["constraint_after"])  # rows: trpo (KL <= 0.01), btrpo_natural (H^2 <= 0.0025)
    assert np.all(after[:2] <= 0.01) and np.all(after[2:] <= 0.0025)
    assert np.any(np.asarray(state.core["actor"]))


@pytest.fixture(scope="module")
def gru_run(tmp_path_factory):
    """``(run_dir, summary)`` of one ``GRU_TINY`` CLI run (seeds 0 and 1, rows of one program)."""
    d = str(tmp_path_factory.mktemp("gru_run") / "run")
    cfg = config.load(GRU_TINY + [f"run_dir={d}"])
    return d, train.run(cfg, runs.prepare(cfg), log=lambda *_: None)


def test_seed_of_the_vmapped_gru_run_equals_it_alone(gru_run):
    """Seeds stay rows of one program: seed 1 of the CLI's two vmapped rows equals seed 1 trained
    alone by ``make_train`` (the same episodes and counters; parameters, optimiser and the cores'
    state to float32 rounding; the CLI evaluates in a program of its own, training is the same)."""
    cfg = config.load(GRU_TINY + ["eval_every=0"])
    alone, metrics = jax.jit(make_train(cfg))(jax.random.PRNGKey(1))
    assert_trees_close(jax.tree.map(lambda x: x[1], gru_run[1]["_state"]), alone)
    last = np.asarray(gru_run[1]["_state"].last_return)[1]
    np.testing.assert_array_equal(last, np.asarray(metrics["episode_return"])[-1])


def test_resume_with_gru_is_exact(gru_run, tmp_path):
    """Stopped after 4 updates and resumed, the run ends bit-identical to the uninterrupted one:
    metrics, evaluations and the whole state, each env's core state included (checkpointed)."""
    d_full, s_full = gru_run
    d = str(tmp_path / "run")
    cfg = config.load(GRU_TINY + [f"run_dir={d}"])
    train.run(cfg, runs.prepare(cfg), log=lambda *_: None, stop_after=4)
    assert checkpoint.updates(d) == [4]
    part, _ = checkpoint.restore(d, cfg, jax.eval_shape(lambda: s_full["_state"]))
    assert np.any(np.asarray(part.core["critic"])) and np.asarray(part.core["actor"]).shape == (2, 4, 8)
    assert train.main([f"resume={d}"]) == 0
    for f in ("metrics.csv", "eval.csv"):
        with open(f"{d}/{f}") as a, open(f"{d_full}/{f}") as b:
            assert a.read() == b.read(), f
    state, _ = checkpoint.restore(d, resume.resume_config(d), jax.eval_shape(lambda: s_full["_state"]))
    for x, y in zip(jax.tree.leaves(state), jax.tree.leaves(s_full["_state"])):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_evaluate_and_render_carry_the_actor_state(gru_run, tmp_path):
    """``evaluate`` plays each episode with the actor's core from a fresh state, step by step as a
    Python loop does (``act_step``); ``render`` draws one MemoryChain episode (6 steps)."""
    import shutil

    from PIL import Image

    d = str(tmp_path / "copy")
    shutil.copytree(gru_run[0], d)
    out = evaluate.evaluate_run(d, {"checkpoint": None, "episodes": 3, "key": 0, "render": True,
                                    "render_seed": 1}, log=lambda *_: None)
    assert np.array(out["length_det"]).tolist() == [[6.0] * 3] * 2
    assert set(np.ravel(out["return_det"])) <= {-1.0, 1.0}
    with Image.open(out["render"]["path"]) as gif:
        assert gif.n_frames == out["render"]["frames"] == 7
    # row 1's deterministic episodes by hand: its envs stepped in Python, the actor's state carried
    # through act_step (evaluate's key for the row; its first 3 of 6 envs act deterministically)
    _, tr, state, _, _ = evaluate.load(d)
    row = jax.tree.map(lambda x: x[1], state)
    key = jax.random.split(jax.random.PRNGKey(0), 2)[1]
    env = tr.env.for_eval(6, tr.env.max_episode_steps)
    vs = env.reset(jax.random.split(key)[0])
    act = jax.jit(lambda o, c: tr.act_step(row.params, row.obs_stats, o, c))
    core, ret = tr.actor_state(6), np.zeros(6)
    for _ in range(6):
        a, core = act(vs.obs, core)
        vs, o = env.step(vs, a)
        ret += np.asarray(o.reward)
    np.testing.assert_array_equal(np.asarray(out["return_det"])[1], ret[:3])
    assert os.path.exists(os.path.join(d, f"eval_{out['checkpoint']}.json"))
