"""The envpool source (envs/envpool.py): the same transitions as the Gymnasium bridge where the two
RNG schemes allow, the VecEnv contract (terminated, truncated and the reached observation kept
apart, same-step resets), rows seeded from their keys, float64 kept on the host, training.

envpool seeds its C++ envs with its own generator, so a seed gives other initial states than
Gymnasium's. The MuJoCo tasks are compared from a common state instead: both sources built with
``reset_noise_scale=0`` start every episode from the model's initial pose, and the same actions
must then give the same transitions through both bridges. LunarLander has no noise-free reset
(its terrain and first push are random): its transitions are checked against Gymnasium's reward
rules, which tie each reward to the observations before and after it and the action taken."""

from __future__ import annotations

import dataclasses
import sys

import gymnasium as gym
import jax
import numpy as np
import pytest

pytest.importorskip("envpool", reason="envpool is not installed (pip install 'overlap_jax[envpool]'): "
                    "the envpool source's tests need it")

from overlap_jax.run import train  # noqa: E402
from overlap_jax.envs import env_info, envpool as ep, gymnasium as gym_source, host, make_vec_env, resolve, source_ids  # noqa: E402

from conftest import TINY_NET, load  # noqa: E402

NOISE_FREE = {"reset_noise_scale": 0.0}


def _actions(env, key) -> jax.Array:
    n = env.num_envs
    if env.spec.discrete:
        return jax.random.randint(key, (n,), 0, env.spec.action_dim)
    return jax.random.uniform(key, (n, env.spec.action_dim), minval=-1.0, maxval=1.0)


def _roll(env, keys: jax.Array, steps: int):
    """Rows (one per key) of ``steps`` steps with actions drawn from the keys, in one program:
    (first obs [rows, N, ...], actions [rows, T, ...], StepOut [rows, T, ...], final state)."""
    def roll(key):
        vs = env.reset(key)

        def step(vs, k):
            a = _actions(env, k)
            vs, out = env.step(vs, a)
            return vs, (a, out)

        last, (acts, out) = jax.lax.scan(step, vs, jax.random.split(key, steps))
        return vs.obs, acts, out, last

    return jax.device_get(jax.jit(jax.vmap(roll))(keys))


class _NoiseFreeGymnasium(gym_source.GymnasiumBatch):
    """The bridge's own Gymnasium batch with noise-free MuJoCo resets."""

    def __init__(self, env_id: str, n: int, limit: int):
        super().__init__(env_id, n, limit)
        for e in self.envs:
            e.close()
        self.envs = [gym.make(env_id, max_episode_steps=limit, disable_env_checker=True, **NOISE_FREE)
                     for _ in range(n)]


def _noise_free_bridge(env_id: str, num_envs: int, limit: int) -> host.HostVecEnv:
    spec = gym_source.probe(env_id)[0]._replace(max_episode_steps=limit)
    return host.HostVecEnv(spec, num_envs, lambda rows, n, lim: _NoiseFreeGymnasium(env_id, rows * n, lim),
                           "gymnasium")


# Hopper-v5 steps as Gymnasium's to float32 rounding. Humanoid-v5 differs from the first step by
# ~1e-6 of a feature's range, growing to ~3e-5 in 40 steps (its contact forces, up to ~3e3, by
# ~0.1): envpool 1.2.5 bundles MuJoCo 3.6.0, Gymnasium runs the installed mujoco (4.0.1 here)
@pytest.mark.parametrize("env_id, tol", [("Hopper-v5", 1e-5), ("Humanoid-v5", 1e-3)])
def test_mujoco_steps_equal_the_gymnasium_bridge(env_id, tol):
    """2 rows x 3 envs, 40 steps, a 20-step limit, from noise-free resets: every output of the
    envpool path (obs after the auto-reset, the reached obs, reward, terminated, truncated, the
    episode's return and length) equals the Gymnasium bridge's on the same actions, both
    terminations and truncations among them; observations reach the program as float32 with
    x64 off (envpool's are float64)."""
    limit, steps = 20, 40
    keys = jax.random.split(jax.random.PRNGKey(7), 2)
    ours = _roll(ep.make(env_id, 3, limit, options=NOISE_FREE), keys, steps)
    ref = _roll(_noise_free_bridge(env_id, 3, limit), keys, steps)
    np.testing.assert_array_equal(ours[1], ref[1])  # the same actions
    for name, a, b in zip(ref[2]._fields, ours[2], ref[2]):
        if a.dtype == bool:
            np.testing.assert_array_equal(a, b, err_msg=name)
        else:  # each feature within tol of its own range over the rollout (contact forces: ~1e3)
            scale = np.abs(b).reshape(-1, *b.shape[3:]).max(axis=0)
            excess = np.abs(a - b) / (tol * (1 + scale))
            assert excess.max() <= 1, f"{name}: {excess.max():.3g} x the tolerance at {np.argmax(excess)}"
    np.testing.assert_array_equal(ours[3].t, ref[3].t)
    out = ours[2]
    assert out.terminated.any() and out.truncated.any() and not (out.terminated & out.truncated).any()
    assert np.all(out.ep_length[out.truncated] == limit)
    assert out.obs.dtype == np.float32 and not jax.config.jax_enable_x64


def _hopper_reference(actions: np.ndarray, limit: int):
    """Noise-free Gymnasium Hopper-v5 under ``actions``: [(reached obs, reward, terminated,
    truncated)] until its episode ends, and its first observation."""
    e = gym.make("Hopper-v5", max_episode_steps=limit, disable_env_checker=True, **NOISE_FREE)
    first, out = e.reset(seed=0)[0], []
    for a in actions:
        o, r, term, trunc, _ = e.step(host.rescale(a, -np.ones(3), np.ones(3)))
        out.append((o, r, term, trunc))
        if term or trunc:
            return first, out
    raise AssertionError("the reference episode did not end")


def test_an_episode_ending_on_its_limit_is_terminated_and_no_action_is_ignored():
    """envpool says truncated (only) where an episode terminates on its time limit's last step;
    here, as in the bridge, it is terminated. With a limit one step shorter it is truncated, the
    reached obs kept apart from the next episode's first; the step after that end is a real
    transition of its action (envpool's own reset would have ignored it)."""
    actions = np.tile([[1.0, -1.0, 0.5]], (200, 1))
    first, ref = _hopper_reference(actions, 1000)
    k = len(ref)  # the step Hopper falls at
    assert ref[-1][2] and k > 2
    for limit, term, trunc in ((k, True, False), (k - 1, False, True)):
        batch = ep.EnvpoolBatch("Hopper-v5", 1, limit, options=NOISE_FREE)
        np.testing.assert_allclose(batch.reset(np.array([5]))[0], first, atol=1e-6)
        for t in range(limit):
            obs, reward, te, tr, reached = batch.step(actions[t:t + 1])
            np.testing.assert_allclose(reached[0], ref[t][0], rtol=1e-5, atol=1e-5, err_msg=f"step {t}")
            assert reward[0] == pytest.approx(ref[t][1], rel=1e-5, abs=1e-5)
        assert (te[0], tr[0]) == (term, trunc), f"limit {limit}"
        np.testing.assert_allclose(obs[0], first, atol=1e-6)  # the next episode's first obs
        assert not np.allclose(reached[0], first)
        obs, *_ = batch.step(actions[:1])  # the first step of the new episode
        np.testing.assert_allclose(obs[0], ref[0][0], rtol=1e-5, atol=1e-5)


def _shaping(s: np.ndarray) -> np.ndarray:
    """Gymnasium LunarLander-v3's potential: distance, speed and tilt penalties, leg contacts."""
    s = s.astype(np.float64)
    return (-100 * np.hypot(s[..., 0], s[..., 1]) - 100 * np.hypot(s[..., 2], s[..., 3])
            - 100 * np.abs(s[..., 4]) + 10 * s[..., 6] + 10 * s[..., 7])


@pytest.mark.parametrize("source", ["envpool", "gymnasium"])
def test_lunar_lander_transitions_follow_gymnasiums_rules(source):
    """2 rows x 8 LunarLander-v3 envs, 300 random steps (both sources, the bridge's as the
    control): each reward that ends no episode is the potential's change from the obs acted on
    to the reached obs less the engines' fuel (0.3 main, 0.03 side), within float32 rounding;
    each ending is a crash or a landing (reward -100 or +100), terminated, never truncated; the
    obs after an ending is the new episode's first (the next reward starts from it)."""
    env = make_vec_env(f"{source}:LunarLander-v3", 8)
    first, acts, out, _ = _roll(env, jax.random.split(jax.random.PRNGKey(2), 2), 300)
    before = np.concatenate([first[:, None], out.obs[:, :-1]], axis=1)  # the obs each action saw
    fuel = np.where(acts == 2, 0.30, np.where((acts == 1) | (acts == 3), 0.03, 0.0))
    expected = _shaping(out.final_obs) - _shaping(before) - fuel
    live = ~out.terminated
    np.testing.assert_allclose(out.reward[live], expected[live], atol=1e-4)
    assert out.terminated.sum() >= 8 and not out.truncated.any()
    assert set(np.unique(out.reward[out.terminated])) <= {-100.0, 100.0}
    assert np.all(out.obs[out.terminated][:, 6:] == 0)  # new episodes start in the air


def test_rows_of_one_pool_equal_the_rows_alone():
    """All rows' envs are one envpool pool, each env seeded from its row's key: 2 vmapped rows of
    3 LunarLander envs step exactly as each row alone; the rows differ; a second reset with the
    same key starts the same episodes (the pool is made again from the seeds)."""
    env = make_vec_env("envpool:LunarLander-v3", 3)
    keys = jax.random.split(jax.random.PRNGKey(11), 2)
    both = _roll(env, keys, 120)
    for r in range(2):
        alone = _roll(env, keys[r:r + 1], 120)
        for name, a, b in zip(both[2]._fields, both[2], alone[2]):
            np.testing.assert_array_equal(a[r], b[0], err_msg=f"row {r} {name}")
    assert not np.allclose(both[0][0], both[0][1])
    again = jax.device_get(jax.jit(env.reset)(keys[1]))
    np.testing.assert_array_equal(again.obs, both[0][1])
    assert both[2].terminated.any()  # same-step resets happened in both


def test_threads_do_not_change_the_transitions():
    """env.workers is the pool's thread count: 1 and 2 threads give exactly the same 150 steps
    of 2 rows x 4 Hopper envs (resets included)."""
    outs = [_roll(make_vec_env("envpool:Hopper-v5", 4, workers=w), jax.random.split(jax.random.PRNGKey(4), 2),
                  150)[2] for w in (1, 2)]
    for name, a, b in zip(outs[0]._fields, outs[0], outs[1]):
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert outs[0].terminated.any()
    assert load("env=envpool:Hopper-v5", "env.workers=2").static.env_workers == 2


@pytest.mark.parametrize("name", ["envpool:Hopper-v5", "envpool:LunarLander-v3", "walker2d_v5"])
def test_envpool_env_trains(name):
    """A few updates of 2 seeds (continuous Hopper and Walker2d, discrete LunarLander) with an
    evaluation; an envpool env takes the Gymnasium source's layout, and the paper's named -v5
    tasks (``walker2d_v5``) train on this path."""
    assert load(f"env={name}").static.num_steps == load("env=gymnasium:LunarLander-v3").static.num_steps
    cfg = load(f"env={name}", "algo=ppo", "total_steps=192", "num_envs=2", "num_steps=32", "minibatches=2",
               "epochs=1", *TINY_NET, "seeds=2", "eval_every=2", "eval_episodes=1", "env.episode_length=50",
               "progress=false")
    s = train.run(cfg, None, log=lambda *_: None)
    assert s["updates_done"] == cfg.static.num_updates == 3 and np.all(np.isfinite(s["final_return"]))
    assert env_info(name).label.endswith("(envpool)")


def test_the_papers_v5_names_step_envpool_and_gymnasium_stays_one_prefix_away():
    """``env=hopper_v5`` (and the paper's id ``Hopper-v5``) is envpool's port with the Gymnasium
    layout; ``gymnasium:Hopper-v5`` still names Gymnasium's own Python env."""
    for short, gid in (("ant_v5", "Ant-v5"), ("halfcheetah_v5", "HalfCheetah-v5"), ("hopper_v5", "Hopper-v5"),
                       ("humanoid_v5", "Humanoid-v5"), ("inverted_pendulum_v5", "InvertedPendulum-v5"),
                       ("walker2d_v5", "Walker2d-v5")):
        assert env_info(short)[:2] == ("envpool", gid) and env_info(resolve(gid)).source == "envpool"
        assert env_info(f"gymnasium:{gid}").source == "gymnasium"
        a, b = load(f"env={short}"), load(f"env=envpool:{gid}")
        assert dataclasses.replace(b.static, env=short) == a.static and a.hyper == b.hyper


@pytest.mark.parametrize("name, msg", [
    ("envpool:Pong-v5", "envpool:Pong-v5: only vector (1-d Box) observations are supported"),
    ("envpool:Nope-v0", "unknown envpool env 'Nope-v0'; envpool offers: "),
])
def test_envpool_envs_that_cannot_train_are_one_line(name, msg, capsys):
    assert train.main([f"env={name}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err] and msg in err, err


def test_a_missing_envpool_names_its_extra(monkeypatch, capsys):
    """Without envpool, env=envpool:<id> is one line naming the extra to install, before
    anything compiles."""
    monkeypatch.setitem(sys.modules, "envpool", None)  # import envpool raises ImportError
    for cached in (source_ids, env_info, ep.probe):
        cached.cache_clear()
    try:
        assert train.main(["env=envpool:Hopper-v5"]) == 2
    finally:
        for cached in (source_ids, env_info, ep.probe):
            cached.cache_clear()
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err] and "pip install 'overlap_jax[envpool]'" in err, err
