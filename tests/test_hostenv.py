"""The host-env bridge (envs/host.py) and the open env registry: the VecEnv contract on Gymnasium
envs, rows of one program equal to the rows alone, resume, learning, and one-line errors."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from overlap_jax.run import config, resume, runs, train
from overlap_jax.core import networks
from overlap_jax.run.config import ConfigError
from overlap_jax.envs import env_info, gymnasium as gym_source, host, make_vec_env, resolve
from overlap_jax.core.trainer import make_train

import learning
from conftest import TINY_NET, load
from helpers import SHARDED_TOL, assert_close

BRIDGED = ["lunar_lander", "lunar_lander_continuous", "bipedal_walker", "gymnasium:Hopper-v5"]


def _actions(env, rows: tuple, key) -> jax.Array:
    shape = rows + (env.num_envs,)
    if env.spec.discrete:
        return jax.random.randint(key, shape, 0, env.spec.action_dim)
    return jax.random.uniform(key, shape + (env.spec.action_dim,), minval=-1.0, maxval=1.0)


def _reference(env_id: str, seed: int, actions: np.ndarray, limit: int, low, high):
    """One Gymnasium env driven by hand with the bridge's conventions: (obs after each step, the
    reached obs, reward, terminated, truncated), auto-reset in the same step."""
    e = gym.make(env_id, max_episode_steps=limit, disable_env_checker=True)
    gym_source._fresh_world(e)
    e.reset(seed=seed)
    out = []
    for a in actions:
        a = host.rescale(a, low, high) if low is not None else int(a)
        o, r, term, trunc, _ = e.step(a)
        nxt = e.reset()[0] if term or trunc else o
        out.append((np.asarray(nxt, np.float32), np.asarray(o, np.float32), np.float32(r), term, trunc))
    return out


@pytest.mark.parametrize("name", BRIDGED)
def test_bridged_env_follows_the_vecenv_contract(name):
    """Two rows x 3 envs with a 6-step limit, vmapped in one program: every step equals a
    Gymnasium env driven by hand from the same seed (obs, reward, flags, the reached obs before
    the auto-reset); truncation at the limit is not termination, and the episode counters
    restart."""
    limit, steps = 6, 13
    env = make_vec_env(name, 3, episode_length=limit)
    keys = jax.random.split(jax.random.PRNGKey(3), 2)

    def roll(key):
        vs = env.reset(key)

        def step(vs, k):
            a = _actions(env, (), k)
            vs, out = env.step(vs, a)
            return vs, (a, out)

        return jax.lax.scan(step, vs, jax.random.split(key, steps))

    vs, (acts, out) = jax.jit(jax.vmap(roll))(keys)
    info = env_info(name)
    _, low, high = gym_source.probe(info.env_id)
    k_reset = jax.vmap(lambda k: jax.random.split(k)[1])(keys)
    seeds = host.env_seeds(np.asarray(k_reset), 3)
    for r in range(2):
        for i in range(3):
            ref = _reference(info.env_id, int(seeds[r, i]), np.asarray(acts)[r, :, i], limit, low, high)
            for t, (nxt, reached, rew, term, trunc) in enumerate(ref):
                where = f"{name} row {r} env {i} step {t}"
                np.testing.assert_allclose(out.obs[r, t, i], nxt, rtol=1e-6, atol=1e-6, err_msg=where)
                np.testing.assert_allclose(out.final_obs[r, t, i], reached, rtol=1e-6, atol=1e-6, err_msg=where)
                assert float(out.reward[r, t, i]) == pytest.approx(float(rew), rel=1e-6, abs=1e-6), where
                assert bool(out.terminated[r, t, i]) == term, where
                assert bool(out.truncated[r, t, i]) == (trunc and not term), where
    done = np.asarray(out.terminated | out.truncated)
    assert np.asarray(out.truncated).any(), "no episode reached the 6-step limit"
    length = np.asarray(out.ep_length)
    assert np.all(length[np.asarray(out.truncated)] == limit)
    assert np.all(length[done] <= limit)
    # the counters restart after every episode end: the state's t is the steps since the last end
    last_end = np.where(done, np.arange(steps)[None, :, None], -1).max(axis=1)
    np.testing.assert_array_equal(np.asarray(vs.t), steps - 1 - last_end)


def test_lunar_lander_terminates_without_truncation():
    """Random LunarLander landers crash well before the 1000-step limit: terminated, reward -100
    at the crash, not truncated."""
    env = make_vec_env("lunar_lander", 4)
    vs = env.reset(jax.random.PRNGKey(0))

    def step(carry, k):
        vs, out = env.step(carry, _actions(env, (), k))
        return vs, out

    _, out = jax.jit(lambda vs, k: jax.lax.scan(step, vs, jax.random.split(k, 300)))(vs, jax.random.PRNGKey(1))
    term, trunc = np.asarray(out.terminated), np.asarray(out.truncated)
    assert term.any() and not trunc.any()
    assert np.all(np.asarray(out.reward)[term] == -100.0)


def _run(*extra: str, steps: int = 1024, seeds: int = 2):
    cfg = load("env=lunar_lander", "algo=bppo", f"total_steps={steps}", "num_envs=4", "num_steps=64",
               "epochs=2", "minibatches=2", *TINY_NET, f"seeds={seeds}", "eval_every=2",
               "eval_episodes=1", "env.episode_length=200", "progress=false", *extra)
    return cfg


def test_rows_of_one_program_equal_the_rows_alone():
    """Two seeds as rows of one program train as each seed alone (the host batch is 2 x 4 envs,
    each row's envs seeded from its own key): metrics float32-close, discrete actions equal."""
    cfg = _run()
    train_fn = make_train(cfg)
    keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)])
    _, both = jax.jit(jax.vmap(train_fn))(keys)
    for r in range(2):
        _, alone = jax.jit(train_fn)(keys[r])
        for name in ("episode_return", "value_loss", "entropy", "kl", "ratio_max"):
            assert_close(np.asarray(both[name][r]), np.asarray(alone[name]), err_msg=f"row {r} {name}")


def test_stop_and_resume_resets_the_host_envs(tmp_path):
    """A stopped lunar_lander run resumes from its checkpoint: the envs are reset (said in one
    line), every update is trained once, and the run finishes."""
    d = str(tmp_path / "run")
    cfg = _run(f"run_dir={d}", "checkpoint_every=2", "updates_per_chunk=2")
    s = train.run(cfg, runs.prepare(cfg), log=lambda *_: None, stop_after=2)
    assert s["interrupted"] and s["updates_done"] == 2
    lines = []
    cfg2 = resume.resume_config(d)
    s2 = train.run(cfg2, d, log=lines.append, resume=True)
    assert not s2["interrupted"] and s2["updates_done"] == cfg.static.num_updates
    assert any("cannot be checkpointed: they were reset" in ln for ln in lines)
    metrics = runs.read_metrics(d)
    assert sorted(metrics["update"].unique().tolist()) == list(range(1, cfg.static.num_updates + 1))


@pytest.mark.slow
def test_lunar_lander_learns_beyond_a_random_policy():
    """ppo on LunarLander-v3 through the CLI's program and the host-env bridge
    (lunar_lander.yaml's layout, 30,720 env steps = 15 updates): at least 1 of 3 seeds scores
    >= -100, where a random policy scores -190 (conf/reference_scores.yaml, 100 episodes)
    (``learning.LUNAR_LANDER``).

    Measured (2-core AMD EPYC, results/learning_tests/rates.csv): 64 of 64 seeds in [-85.1,
    -33.5], median -50.9; 0 below -100 (95% upper bound of p 0.046): the test fails with
    probability 9.7e-5 per run at that bound (with 4 seeds needing 2, as before, 3.7e-4). With
    the advantages' sign flipped 4 seeds scored -448 to -470 (the lander crashes faster than at
    random): the test fails."""
    learning.LUNAR_LANDER.assert_passes()


# ---- the open registry and its errors ----------------------------------------------------


def test_unnamed_envs_resolve_with_their_source_layout():
    """<source>:<id> names any env a source offers, with conf/env/source/<source>.yaml's layout;
    a named env's YAML refines its source's."""
    c = load("env=gymnax:Pendulum-v1")
    assert (c.static.env, c.static.num_envs, c.static.num_steps) == ("gymnax:Pendulum-v1", 16, 128)
    assert load("env=gymnasium:LunarLander-v3").static.num_steps == 256
    assert load("env=cartpole").static.num_envs == 8  # cartpole.yaml over gymnax's 16
    assert env_info("gymnax:Breakout-MinAtar").discrete and not env_info("gymnax:Pendulum-v1").discrete
    assert resolve("gymnasium:BipedalWalker-v3") == "gymnasium:BipedalWalker-v3"


@pytest.mark.parametrize("name, steps", [("gymnax:Pendulum-v1", 64), ("gymnasium:Acrobot-v1", 64)])
def test_unnamed_env_trains(name, steps, tmp_path):
    """A tiny run of an unnamed env of a JAX source and of the bridged source."""
    cfg = load(f"env={name}", "algo=ppo", f"total_steps={steps}", "num_envs=2", "num_steps=16",
               "minibatches=2", "epochs=1", *TINY_NET, "seeds=2", "eval_every=0", "progress=false")
    s = train.run(cfg, None, log=lambda *_: None)
    assert s["updates_done"] == cfg.static.num_updates and np.all(np.isfinite(s["final_return"]))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["brax:fast", "playground:PendulumSwingup"])
def test_unnamed_mjx_env_builds(name):
    """An unnamed Brax env (``fast``, brax's own test env) and Playground env (PendulumSwingup)
    build from their names into the trainer's VecEnv with the env's own sizes; the step of each
    source is tested on named envs (test_envs, test_paper), and the training program around an env
    does not depend on its source (test_unnamed_env_trains). Slow: Brax and Playground import in
    seconds."""
    env = make_vec_env(resolve(name), 2, episode_length=3)
    obs = jax.eval_shape(env.reset, jax.random.PRNGKey(0)).obs
    assert obs.shape == (2, env.spec.obs_dim) and env.spec.action_dim > 0 and env.max_episode_steps == 3
    assert env_info(name).source == name.partition(":")[0] and not env_info(name).discrete


@pytest.mark.parametrize("name, msg", [
    ("gymnax:Nope-v0", "unknown gymnax env 'Nope-v0'; gymnax offers: CartPole-v1, Pendulum-v1"),
    ("gymnasium:Nope-v9", "unknown gymnasium env 'Nope-v9'; gymnasium offers: "),
    ("nosuch:Thing", "unknown env source 'nosuch' in 'nosuch:Thing'; sources: gymnax, brax, playground, gymnasium"),
    ("lunar", "unknown env 'lunar'; allowed: ant, ant_v5, bipedal_walker"),
])
def test_bad_env_names_are_one_line(name, msg, capsys):
    assert train.main([f"env={name}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and msg in err, err


@pytest.mark.parametrize("env, raised, extra", [
    ("bipedal_walker", gym.error.DependencyNotInstalled('pygame is not installed, run `pip install "gymnasium[box2d]"`'),
     "pip install 'overlap_jax[box2d]'"),
    ("gymnasium:Hopper-v5", ModuleNotFoundError("No module named 'imageio'"), "pip install 'overlap_jax[mujoco]'"),
])
def test_missing_optional_package_is_one_line_with_the_extra(env, raised, extra, monkeypatch, capsys):
    """Without Box2D / pygame (Box2D envs) or imageio (MuJoCo -v5) the env's error names the
    extra to install, in one line, before anything compiles."""
    def missing(*_, **__):
        raise raised

    gym_source.probe.cache_clear()
    env_info.cache_clear()
    monkeypatch.setattr(gym, "make", missing)
    try:
        assert train.main([f"env={env}"]) == 2
    finally:
        gym_source.probe.cache_clear()
        env_info.cache_clear()
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err] and extra in err, err


def test_host_env_options_that_do_not_apply_are_refused():
    with pytest.raises(ConfigError, match="env.backend does not apply to gymnasium envs"):
        load("env=lunar_lander", "env.backend=mjx")
    with pytest.raises(ConfigError, match="reset_mode=cached needs envs whose states"):
        load("env=lunar_lander", "env.reset_mode=cached")
    with pytest.raises(ConfigError, match="algo=wpo needs continuous actions"):
        load("env=lunar_lander", "algo=wpo")


def test_worker_processes_step_the_same_envs():
    """env.workers=2 steps the host batch (2 rows x 3 envs) in two spawned processes: every output
    of 150 steps equals the in-process batch's exactly (the same envs, seeds and actions)."""
    outs = []
    for workers in (0, 2):
        env = make_vec_env("lunar_lander", 3, workers=workers)

        def roll(key, env=env):
            def step(vs, k):
                vs, out = env.step(vs, _actions(env, (), k))
                return vs, out

            return jax.lax.scan(step, env.reset(key), jax.random.split(key, 150))[1]

        outs.append(jax.device_get(jax.jit(jax.vmap(roll))(jax.random.split(jax.random.PRNGKey(5), 2))))
    for name, a, b in zip(outs[0]._fields, outs[0], outs[1]):
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert outs[0].terminated.any()  # auto-resets happened inside the workers too
    assert load("env=lunar_lander", "env.workers=2").static.env_workers == 2
    with pytest.raises(ConfigError, match="env.workers applies to host"):
        load("env=cartpole", "env.workers=2")


@pytest.mark.slow  # a 2-device subprocess compiles its own program
def test_sharded_program_gives_each_device_its_own_envs(tmp_path):
    """On two XLA:CPU devices each device's shard calls the bridge with its own rows and gets its
    own envs (a pool per device shard): the first update of 4 seeds equals the one-device run's
    (float32 rounding; helpers.SHARDED_TOL)."""
    over = ["env=lunar_lander", "algo=ppo", "seeds=4", "total_steps=256", "num_envs=4", "num_steps=64",
            *TINY_NET, "epochs=1", "minibatches=1", "eval_every=0", "progress=false"]
    env = dict(os.environ, PYTHONPATH=os.getcwd() + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip()
    d2, d1 = str(tmp_path / "two"), str(tmp_path / "one")
    p = subprocess.run([sys.executable, "-m", "overlap_jax.train", *over, f"run_dir={d2}"], env=env,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "device=cpu x2" in p.stdout
    assert train.main([*over, f"run_dir={d1}"]) == 0
    a, b = runs.read_metrics(d2), runs.read_metrics(d1)
    np.testing.assert_array_equal(a["episodes"], b["episodes"])
    for name in ("episode_return", "value_loss", "kl"):
        assert_close(a[name].to_numpy(), b[name].to_numpy(), err_msg=name, tol=SHARDED_TOL)


def test_a_dead_env_worker_is_one_line(tmp_path, monkeypatch, capsys):
    """env.workers=3 on 1 row x 2 envs says, in one line, that 2 workers step one env each; one
    of them killed by SIGKILL after the first checkpoint ends the run in one stderr line (which
    worker, its pid, the signal, the checkpoint intact, the resume command), JAX's callback
    traceback in RUN_DIR/error.log only; before, 25-30 lines ending in "unexpected
    JaxRuntimeError: INTERNAL: CpuCallback error"."""
    import signal

    from overlap_jax.run import hostloop

    save, killed = hostloop.Job.save, []
    earlier = set(host._POOLS)  # pools of earlier tests in this process (an xdist worker) stay alive

    def save_then_kill(self, *a):
        path = save(self, *a)
        if not killed:
            pool = next(p for i, p in host._POOLS.items()
                        if i not in earlier and isinstance(p, host.ProcessBatch))
            victim = pool._procs[1]
            os.kill(victim.pid, signal.SIGKILL)
            victim.join()
            killed.append(victim.pid)
        return path

    monkeypatch.setattr(hostloop.Job, "save", save_then_kill)
    d = tmp_path / "run"
    rc = train.main(["env=lunar_lander", "env.workers=3", "num_envs=2", "num_steps=16", "epochs=1",
                     "minibatches=1", "total_steps=128", "seeds=1", "updates_per_chunk=2",
                     "checkpoint_every=2", "eval_every=0", "progress=false", *TINY_NET, f"run_dir={d}"])
    out, err = capsys.readouterr()
    assert "env.workers=3 is more than the 2 envs of this batch: 2 workers step one env each" in out
    assert rc == 1 and err.splitlines() == [
        f"overlap_jax: error: env worker 2 of 2 (pid {killed[0]}) died (SIGKILL) while training "
        f"lunar_lander; checkpoint 2 is intact; resume with: python -m overlap_jax.train "
        f"resume={d}; full traceback in {d}/error.log"]
    log = (d / "error.log").read_text()
    assert "jax.pure_callback failed" in log and "WorkerDied" in log
    host.close_all()


@pytest.mark.parametrize("name", ["playground:Go1JoystickFlatTerrain", "playground:PandaPickCube"])
def test_playground_tasks_that_download_are_refused(name, monkeypatch, tmp_path, capsys):
    """Playground's locomotion / manipulation tasks load mujoco_menagerie, which Playground
    fetches with git clone: refused by name in one line with the supported list, exit 2, before
    any run directory or download (here the download would fail the test)."""
    from mujoco_playground._src import mjx_env

    def no_download():
        raise AssertionError("mujoco_menagerie download started")

    monkeypatch.setattr(mjx_env, "ensure_menagerie_exists", no_download)
    d = tmp_path / "run"
    assert train.main([f"env={name}", f"run_dir={d}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err] and f"playground env {name.partition(':')[2]!r} is not supported" in err
    assert "need the mujoco_menagerie robot models" in err
    assert "supported: the DM Control suite: AcrobotSwingup, " in err and "WalkerWalk" in err
    assert not d.exists()


def test_image_observations_are_frames_for_a_cnn():
    """CarRacing-v3's 96x96x3 pixels (once refused: an MLP over them was ~1.86 GiB per row) are
    uint8 frames for a CNN torso (impala by default), scaled in the network, never normalised."""
    spec = gym_source.probe("CarRacing-v3")[0]
    assert spec.shape == (96, 96, 3) and spec.obs_dtype == "uint8" and spec.obs_scale == 1.0 / 255.0
    assert networks.torso_for(load("env=gymnasium:CarRacing-v3").static.torso, spec.shape) == "impala"
    assert not gym_source.is_image(gym.spaces.Box(-1, 1, (8,))) and gym_source.is_image(
        gym.spaces.Box(0, 255, (84, 84), np.uint8))