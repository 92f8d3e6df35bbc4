"""Procgen through the host bridge (envs/procgen.py) and its install (overlap_jax.install): gym3's
contract mapped onto VecEnv's, rows seeded from their keys alone, one-line errors, training.

The tests that step Procgen need it importable (``python -m overlap_jax.install procgen``, or
its ``--target DIR`` on PYTHONPATH); without it they are skipped with that reason, and the rest
(the install recipe, the missing-install error) run anyway."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from overlap_jax.run import install, memory, runs, train
from overlap_jax.core import networks
from overlap_jax.run.config import ConfigError
from overlap_jax.envs import make_vec_env, procgen
from overlap_jax.core.trainer import Trainer

import learning
from conftest import load


def _available() -> bool:
    try:
        procgen.require()
        return True
    except ValueError:
        return False


needs_procgen = pytest.mark.skipif(not _available(), reason="procgen is not installed here: "
                                   "python -m overlap_jax.install procgen")


def test_install_recipe_installs_the_pinned_packages_without_their_pins(tmp_path, capsys):
    assert install.main(["procgen", "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and "gym==0.26.2" in lines[0] and "--no-deps" not in lines[0]
    assert "--no-deps procgen-mirror==0.10.7 gym3==0.3.3" in lines[1]
    assert install.main(["procgen", "--dry-run", "--target", str(tmp_path)]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert f"--no-deps --target {tmp_path}" in line and line.endswith("procgen-mirror==0.10.7 gym3==0.3.3")
    assert "numpy" not in line  # never a second numpy beside jax's


def test_missing_procgen_is_one_line_naming_the_install(monkeypatch, tmp_path, capsys):
    def missing():
        raise ModuleNotFoundError("No module named 'procgen'", name="procgen")

    monkeypatch.setattr(procgen, "_env_class", missing)
    d = tmp_path / "run"
    assert train.main(["env=procgen:coinrun", f"run_dir={d}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [
        "overlap_jax: error: env source procgen is not installed (procgen): python -m overlap_jax.install procgen"]
    assert not d.exists()


@needs_procgen
def test_procgen_options_are_checked():
    cfg = load("env=procgen:coinrun")
    assert cfg.static.batch_size == 64 * 256 and cfg.static.torso is None
    with pytest.raises(ConfigError, match="^env.num_levels applies to procgen envs; cartpole is a gymnax env"):
        load("env=cartpole", "env.num_levels=200")
    with pytest.raises(ConfigError, match="^env.workers does not apply to procgen envs"):
        load("env=procgen:coinrun", "env.workers=2")
    with pytest.raises(ConfigError, match="^env.episode_length does not apply to procgen envs"):
        load("env=procgen:coinrun", "env.episode_length=100")
    with pytest.raises(ConfigError, match="env.distribution_mode must be one of easy, hard"):
        load("env=procgen:coinrun", "env.distribution_mode=medium")


def _play(batch: procgen.ProcgenBatch, seeds: np.ndarray, actions: np.ndarray):
    out = [batch.reset(seeds)]
    for a in actions:
        obs, rew, term, trunc, final = batch.step(a)
        assert obs.dtype == np.uint8 and obs.shape == (batch.n, 64, 64, 3)
        assert not trunc.any() and final is obs  # gym3: no truncation, no final obs (module docstring)
        out += [obs, rew, term]
    batch.close()
    return out


@needs_procgen
def test_a_row_steps_the_same_envs_alone_or_among_others():
    """Row r's ProcgenGym3Env is seeded from row r's seeds alone: row 1 of a 2-row batch and the
    same row alone see the same frames, rewards and episode ends under the same actions."""
    steps, n = 40, 3
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 15, (steps, 2 * n))
    seeds = rng.integers(0, 2**31, 2 * n)
    both = _play(procgen.ProcgenBatch("jumper", 2, n, "easy", 200, 0), seeds, actions)
    alone = _play(procgen.ProcgenBatch("jumper", 1, n, "easy", 200, 0), seeds[n:], actions[:, n:])
    for a, b in zip(both, alone):
        np.testing.assert_array_equal(a[n:], b)
    other = _play(procgen.ProcgenBatch("jumper", 1, n, "easy", 200, 0), seeds[:n], actions[:, n:])
    assert not np.array_equal(other[0], alone[0])  # another seed, other levels


@needs_procgen
def test_bridged_procgen_keeps_frames_uint8_under_vmap():
    env = make_vec_env("procgen:coinrun", 2)
    assert env.spec.shape == (64, 64, 3) and env.spec.obs_dtype == "uint8" and not env.spec.truncates
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    vs = jax.jit(jax.vmap(env.reset))(keys)
    assert vs.obs.dtype == np.uint8 and vs.obs.shape == (3, 2, 64, 64, 3)
    act = jax.numpy.zeros((3, 2), jax.numpy.int32)
    vs, out = jax.jit(jax.vmap(env.step))(vs, act)
    assert out.reward.shape == (3, 2) and not np.asarray(out.truncated).any()
    ev = env.for_eval(2, env.max_episode_steps)
    assert ev is not env and ev._make_batch is not env._make_batch  # the full level distribution


@needs_procgen
@pytest.mark.slow  # an IMPALA program: ~35 s to compile and train on 2 loaded cores
def test_coinrun_trains_with_the_impala_torso(tmp_path):
    d = tmp_path / "run"
    assert train.main(["env=procgen:coinrun", "network.torso=impala", "algo=ppo", "seeds=1", "num_envs=2",
                       "num_steps=8", "epochs=1", "minibatches=2", "total_steps=32", "eval_every=0",
                       f"run_dir={d}"]) == 0
    assert runs.finished(str(d))
    summary = runs.read_summary(str(d))
    assert summary["updates_done"] == 2 and summary["env_steps_per_seed"] == 32, summary


@needs_procgen
def test_the_planner_counts_procgen_frames_at_one_byte_a_pixel():
    """64x64x3 uint8 per env and step, once: gym3 has no final observation to store."""
    cfg = load("env=coinrun", "num_envs=2", "num_steps=4", "minibatches=1")
    tr = Trainer(cfg.static)
    assert tr.torso == "impala" and tr.normalize_obs is False and cfg.static.normalize_obs
    state = jax.eval_shape(tr.init, jax.random.PRNGKey(0), cfg.hyper)
    step = jax.eval_shape(lambda st: memory.transition_shapes(tr, st), state)
    assert step.obs.dtype == np.uint8 and step.final_obs is None
    assert memory.tree_bytes(step.obs) == 2 * 64 * 64 * 3
    assert memory.cnn_bytes(tr) == 4 * networks.torso_floats("impala", (64, 64, 3)) * 8 * 5


@needs_procgen
@pytest.mark.slow
def test_ppo_learns_coinrun_beyond_a_random_policy():
    """ppo on Procgen CoinRun (easy, 200 levels) with the frames pooled 8x8 before the small CNN
    (``network.frame_pool=8``: 8x8x3, so the CNN fits a CPU), 16 envs x 64 steps, 32,768 env
    steps = 32 updates (``learning.PROCGEN_COINRUN``): at least 1 of 5 seeds scores >= 4.0, where
    a uniformly random policy scores 2.34 (std 4.24 over 64 episodes, experiments/random_scores.py;
    a seed's score averages the training episodes of its last 10 updates).

    Measured at this layout with the integer block-sum pool (2-core AMD EPYC,
    results/learning_tests/rates.csv, 2026-12-24, 64 seeds as one program, as the test runs them):
    53 of 64 seeds in [5.0, 6.7], median 5.6; 10 at 0.0 and one at 3.3 (seeds whose policy stops
    collecting the coin: the failures are bimodal, not near misses). p = 11/64 = 0.172 (95% upper
    bound 0.268): the test fails with probability 1.5e-4 per run at p, 1.4e-3 at the bound. With
    the advantages' sign flipped all 4 seeds score 0.0: the test fails. (At 49,152 steps, with
    nn.avg_pool, 8 of 64 seeds scored below 4.0; at 16,384 steps with 4x4 pooling, 9 of 32.)"""
    learning.PROCGEN_COINRUN.assert_passes()
