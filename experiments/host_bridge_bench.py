"""The host-env bridge's throughput against Gymnasium's own vector env, in one process.

    python experiments/host_bridge_bench.py [--env lunar_lander] [--rows 8] [--envs 4]
                                            [--steps 256] [--repeats 3] [--workers W] [--out FILE.json]

Three measurements of the same rows x envs Gymnasium envs with random actions, alternated
``--repeats`` times (medians reported):

* ``gymnasium``: ``gymnasium.vector.SyncVectorEnv`` of rows x envs envs (same-step auto-reset),
  numpy random actions: Gymnasium stepping its envs and nothing else;
* ``bridge``: the trainer's env (``envs.make_vec_env``, one ``HostVecEnv`` per row, rows vmapped),
  ``lax.scan`` of ``--steps`` steps with ``jax.random`` actions inside ``jax.jit``: what the rollout
  pays for the envs (callback, copies, the JAX-side counters), compile and reset excluded;
* ``trainer``: ``train.run`` on the CLI's program (``env=<env> seeds=<rows> num_envs=<envs>``,
  no evaluation), its env steps/s (compile excluded): rollout, GAE and the update together.

With ``--workers W`` (> 0) the bridge and the trainer are measured a second time with the envs
in W worker processes (``env.workers=W``): ``bridge_workers``, ``trainer_workers``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import gymnasium as gym
import jax
import numpy as np

from overlap_jax.run import config, train
from overlap_jax.envs import env_info, gymnasium as gym_source, make_vec_env


def gymnasium_rate(env_id: str, n: int, steps: int) -> float:
    vec = gym.vector.SyncVectorEnv([lambda: gym.make(env_id, disable_env_checker=True)] * n,
                                   autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [_np_actions(vec, rng) for _ in range(steps)]
    t = time.perf_counter()
    for a in acts:
        vec.step(a)
    dt = time.perf_counter() - t
    vec.close()
    return n * steps / dt


def _np_actions(vec, rng) -> np.ndarray:
    space = vec.single_action_space
    if isinstance(space, gym.spaces.Discrete):
        return rng.integers(0, space.n, vec.num_envs)
    return rng.uniform(space.low, space.high, (vec.num_envs,) + space.shape).astype(np.float32)


def bridge_program(name: str, rows: int, n: int, steps: int, workers: int = 0):
    env = make_vec_env(name, n, workers=workers)

    def roll(vs, key):
        def step(vs, k):
            if env.spec.discrete:
                a = jax.random.randint(k, (n,), 0, env.spec.action_dim)
            else:
                a = jax.random.uniform(k, (n, env.spec.action_dim), minval=-1.0, maxval=1.0)
            vs, out = env.step(vs, a)
            return vs, out.reward.sum()

        return jax.lax.scan(step, vs, jax.random.split(key, steps))

    keys = jax.random.split(jax.random.PRNGKey(0), rows)
    vs = jax.jit(jax.vmap(env.reset))(keys)
    run = jax.jit(jax.vmap(roll))
    jax.block_until_ready(run(vs, keys))  # compile

    def rate() -> float:
        t = time.perf_counter()
        jax.block_until_ready(run(vs, keys))
        return rows * n * steps / (time.perf_counter() - t)

    return rate


def trainer_rate(name: str, rows: int, n: int, steps: int, workers: int = 0, updates: int = 4) -> float:
    cfg = config.load([f"env={name}", "algo=ppo", f"seeds={rows}", f"num_envs={n}", f"num_steps={steps}",
                       f"total_steps={updates * n * steps}", "eval_every=0", "progress=false",
                       f"env.workers={workers}"])
    return float(train.run(cfg, None, log=lambda *_: None)["env_steps_per_sec"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="lunar_lander")
    p.add_argument("--rows", type=int, default=8)
    p.add_argument("--envs", type=int, default=4)
    p.add_argument("--steps", type=int, default=256)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--workers", type=int, default=0)
    p.add_argument("--out")
    a = p.parse_args()
    env_id = env_info(a.env).env_id
    gym_source.probe(env_id)
    bridge = bridge_program(a.env, a.rows, a.envs, a.steps)
    got: dict[str, list[float]] = {"gymnasium": [], "bridge": [], "trainer": []}
    if a.workers:
        bridge_w = bridge_program(a.env, a.rows, a.envs, a.steps, a.workers)
        got.update(bridge_workers=[], trainer_workers=[])
    for _ in range(a.repeats):
        got["gymnasium"].append(gymnasium_rate(env_id, a.rows * a.envs, a.steps))
        got["bridge"].append(bridge())
        got["trainer"].append(trainer_rate(a.env, a.rows, a.envs, a.steps))
        if a.workers:
            got["bridge_workers"].append(bridge_w())
            got["trainer_workers"].append(trainer_rate(a.env, a.rows, a.envs, a.steps, a.workers))
    med = {k: statistics.median(v) for k, v in got.items()}
    out = {"env": a.env, "rows": a.rows, "envs_per_row": a.envs, "steps": a.steps, "repeats": a.repeats,
           "workers": a.workers,
           "env_steps_per_s": got, "median": med,
           "bridge_over_gymnasium": med["bridge"] / med["gymnasium"],
           "trainer_over_gymnasium": med["trainer"] / med["gymnasium"],
           **({"bridge_workers_over_gymnasium": med["bridge_workers"] / med["gymnasium"]} if a.workers else {}),
           "versions": {"python": platform.python_version(), "jax": jax.__version__,
                        "gymnasium": gym.__version__}, "cpu": platform.processor() or platform.machine()}
    for k in got:
        print(f"{k:10s} median {med[k]:10,.0f} env steps/s  ({', '.join(f'{x:,.0f}' for x in got[k])})")
    print(f"bridge / gymnasium {out['bridge_over_gymnasium']:.2f}; trainer / gymnasium {out['trainer_over_gymnasium']:.2f}"
          + (f"; bridge with {a.workers} workers / gymnasium {out['bridge_workers_over_gymnasium']:.2f}" if a.workers else ""))
    if a.out:
        with open(a.out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
