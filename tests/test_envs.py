"""Environment adapters: auto-reset semantics, and smoke runs of every source."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from overlap_jax.envs import ENVS, VecEnv, make_env, resolve
from overlap_jax.core.trainer import METRIC_NAMES, make_train

from conftest import load


def test_truncation_keeps_final_obs_and_resets():
    """With a 5-step limit, step 5 is truncated (not terminated), final_obs is the reached
    observation, the next obs is a fresh reset, and the episode stats restart."""
    env = VecEnv(make_env("cartpole"), num_envs=3, max_episode_steps=5)
    vs = env.reset(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    act = jnp.array([0, 1, 0])
    outs = []
    for _ in range(5):
        prev = vs
        vs, out = step(vs, act)
        outs.append((prev, out))
    prev, out = outs[-1]
    assert not np.any(out.terminated)
    assert np.all(out.truncated)
    assert np.all(np.asarray(out.ep_length) == 5)
    assert np.all(np.asarray(out.ep_return) == 5.0)  # CartPole: +1 per step
    assert np.all(np.asarray(vs.t) == 0) and np.all(np.asarray(vs.ep_return) == 0)
    # final_obs continues the dynamics; the new obs is a reset state near 0
    assert not np.allclose(out.final_obs, vs.obs)
    assert np.all(np.abs(np.asarray(vs.obs)) <= 0.05)
    for _, o in outs[:-1]:
        assert not np.any(o.truncated)
        np.testing.assert_array_equal(np.asarray(o.final_obs), np.asarray(o.obs))


def test_termination_is_not_truncation():
    """Pushing CartPole one way terminates it before the 500-step limit: terminated, not truncated."""
    env = VecEnv(make_env("cartpole"), num_envs=2)
    vs = env.reset(jax.random.PRNGKey(1))
    step = jax.jit(env.step)
    for t in range(200):
        vs, out = step(vs, jnp.zeros(2, jnp.int32))
        if np.any(out.terminated):
            break
    assert np.any(out.terminated) and not np.any(out.truncated)
    i = int(np.argmax(np.asarray(out.terminated)))
    assert abs(float(out.final_obs[i, 0])) > 2.4 or abs(float(out.final_obs[i, 2])) > 0.2094
    assert int(out.ep_length[i]) == t + 1


def test_env_registry_names():
    assert resolve("CartPole-v1") == "cartpole"
    assert resolve("FrozenLake-v1") == "frozen_lake"
    assert resolve("CheetahRun") == "cheetah_run"
    assert resolve("LunarLander-v3") == "lunar_lander"
    assert resolve("Ant-v5") == "ant_v5"  # the Gymnasium task itself; env=ant is Brax's port
    with pytest.raises(ValueError, match="allowed: cartpole.*or <source>:<id>"):
        resolve("Pong-v5")
    assert resolve("CoinRun") == "coinrun"  # the paper's Procgen name (no import of procgen)
    assert len(ENVS) == 28


def _smoke(env_name: str, algo: str, *extra: str):
    cfg = load(f"env={env_name}", f"algo={algo}", "num_envs=4", "num_steps=8", "epochs=2",
               "minibatches=2", "total_steps=64", "network.policy_hidden=[16]",
               "network.value_hidden=[16]", *extra)
    train = make_train(cfg)
    state, m = jax.jit(jax.vmap(train))(jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)]))
    spec = train.trainer.spec
    assert cfg.static.num_updates == 2
    for name in METRIC_NAMES:
        assert m[name].shape == (2, 2), name
        assert np.all(np.isfinite(np.asarray(m[name]))), name
    assert state.env_state.obs.shape == (2, 4, spec.obs_dim)
    return spec, m


@pytest.mark.slow
def test_smoke_mountain_car_continuous_wpo():
    spec, m = _smoke("mountain_car_continuous", "wpo", "beta=0.1")
    assert spec.obs_dim == 2 and spec.action_dim == 1 and not spec.discrete
    assert np.all(np.asarray(m["penalty"]) >= 0)


@pytest.mark.slow
def test_smoke_frozen_lake():
    spec, _ = _smoke("frozen_lake", "bppo_bc")
    assert spec.obs_dim == 16 and spec.action_dim == 4 and spec.discrete


@pytest.mark.slow  # compiles an MJX reset
def test_brax_adapter_spec_matches_a_real_reset():
    """The Brax adapter reads its sizes from the reset's abstract output (no MJX reset runs);
    they equal a real reset's. Training on MJX: test_checkpoint's Brax CLI test (bppo)."""
    env = make_env("inverted_pendulum", "mjx")
    assert (env.spec.obs_dim, env.spec.action_dim, env.spec.max_episode_steps) == (4, 1, 1000)
    _, obs = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert obs.shape == (env.spec.obs_dim,)


@pytest.mark.slow
def test_playground_cartpole_swingup_spec():
    """The Playground adapter's sizes (read from an abstract reset: nothing compiles). Training on
    Playground, end to end: test_paper's dmc tiny run (cartpole_swingup, ppo and bppo rows)."""
    spec = make_env("cartpole_swingup").spec
    assert spec.obs_dim == 5 and spec.action_dim == 1 and spec.max_episode_steps == 1000 and not spec.discrete


def test_orthogonal_init_is_orthogonal():
    from overlap_jax.core.networks import orthogonal

    for shape, scale in (((4, 256), 1.0), ((256, 256), np.sqrt(2.0)), ((64, 2), 0.01)):
        w = np.asarray(orthogonal(scale)(jax.random.PRNGKey(0), shape), np.float64) / scale
        gram = w.T @ w if shape[0] >= shape[1] else w @ w.T
        np.testing.assert_allclose(gram, np.eye(min(shape)), atol=2e-5)


@pytest.mark.slow  # compiles two deep networks' initialisation
def test_seed_vmapped_init_of_deep_networks_completes():
    """The Brax network layout (4x32 actor, 5x256 critic) initialised for 2 seeds in one vmapped
    program: with LAPACK QR (flax's orthogonal) this hung forever on XLA:CPU."""
    from overlap_jax.core.networks import Actor, Critic

    actor = Actor(8, False, (32,) * 4, "silu", "state", 0.7)
    critic = Critic((256,) * 5, "silu")
    obs = jnp.zeros((1, 27))
    keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)])
    p = jax.jit(jax.vmap(lambda k: (actor.init(k, obs), critic.init(k, obs))))(keys)
    leaves = jax.tree.leaves(p)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in leaves)
    assert not np.array_equal(np.asarray(leaves[-1][0]), np.asarray(leaves[-1][1]))
