"""Random-policy returns per env: the ``min`` of ``overlap_jax/conf/reference_scores.yaml``.

    python experiments/random_scores.py cartpole frozen_lake ...   # default: every env

Uniform random actions (discrete: uniform over the actions; continuous: uniform in [-1, 1]^d)
through this package's own adapters and time limits (``envs.make_vec_env``), ``--episodes`` complete
episodes per env (one per vectorised env slot, the first episode of each slot), seed 0.
Prints one ``env: mean (std, n)`` line per env.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import overlap_jax  # noqa: F401  (XLA:CPU flag)
from overlap_jax.envs import ENVS, make_vec_env


def random_returns(name: str, episodes: int, seed: int = 0) -> np.ndarray:
    vec = make_vec_env(name, episodes, reset_mode="fresh")  # the host-env bridge for Gymnasium envs
    spec = vec.spec

    def act(key):
        if spec.discrete:
            return jax.random.randint(key, (episodes,), 0, spec.action_dim)
        return jax.random.uniform(key, (episodes, spec.action_dim), minval=-1.0, maxval=1.0)

    def body(carry, key):
        vs, ret, done = carry
        vs, out = vec.step(vs, act(key))
        finished = (out.terminated | out.truncated) & ~done
        ret = jnp.where(finished, out.ep_return, ret)
        return (vs, ret, done | finished), None

    @jax.jit
    def run(key):
        k0, k1 = jax.random.split(key)
        vs = vec.reset(k0)
        init = (vs, jnp.zeros(episodes), jnp.zeros(episodes, bool))
        keys = jax.random.split(k1, vec.max_episode_steps)
        (_, ret, done), _ = jax.lax.scan(body, init, keys)
        return ret, done

    ret, done = jax.device_get(run(jax.random.PRNGKey(seed)))
    assert done.all(), "every slot finishes within the time limit"
    return np.asarray(ret, np.float64)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("envs", nargs="*", default=list(ENVS))
    p.add_argument("--episodes", type=int, default=100)
    a = p.parse_args()
    for name in a.envs:
        t = time.perf_counter()
        r = random_returns(name, a.episodes)
        print(f"{name}: {r.mean():.4g} (std {r.std():.3g}, n={r.size}) "
              f"[{time.perf_counter() - t:.0f}s, {jax.devices()[0].platform}]", flush=True)


if __name__ == "__main__":
    main()
