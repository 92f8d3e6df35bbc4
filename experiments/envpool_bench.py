"""The envpool path against the Gymnasium bridge, Gymnasium's own vector env and a bare envpool loop,
in one process, at equal envs (issue 46).

    python experiments/envpool_bench.py [--envs hopper_v5 humanoid_v5 lunar_lander] [--rows 4]
                                        [--per-row 8] [--steps 256] [--updates 2] [--repeats 3]
                                        [--out FILE.json]

Per env (a named Gymnasium env; its envpool twin is ``envpool:<its id>``), rows x per-row envs with
random actions, each measurement alternated ``--repeats`` times (medians reported):

* ``bare_envpool``: ``envpool.make(<id>, num_envs=rows*per_row)`` (threads: envpool's default),
  ``env.step`` on numpy actions in a Python loop: envpool stepping and nothing else (its
  next-step auto-reset: about one step per episode ignores its action);
* ``gymnasium``: ``gymnasium.vector.SyncVectorEnv`` of the same number of envs (same-step
  auto-reset), numpy actions;
* ``envpool_rollout`` / ``bridge_rollout``: the trainer's env (``make_vec_env``) of each source,
  rows vmapped, ``lax.scan`` of ``--steps`` steps with ``jax.random`` actions in ``jax.jit``:
  what the rollout pays for its envs (host callback, copies, JAX-side counters);
* ``envpool_train`` / ``bridge_train``: ``train.run`` of ``env=<name> algo=ppo seeds=<rows>
  num_envs=<per_row> num_steps=<steps>`` for ``--updates`` updates without evaluation, its env
  steps/s (compile excluded): rollout, GAE and the env YAML's update (10 epochs x 32
  minibatches) together.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from typing import Callable

import gymnasium as gym
import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from host_bridge_bench import bridge_program, gymnasium_rate, trainer_rate  # noqa: E402

from overlap_jax.envs import env_info  # noqa: E402


def bare_envpool_rate(env_id: str, n: int, steps: int) -> float:
    """envpool's own ``step`` loop over ``n`` envs, numpy actions drawn beforehand."""
    import envpool

    env = envpool.make(env_id, env_type="gymnasium", num_envs=n, batch_size=n, seed=0,
                       thread_affinity_offset=-1)
    env.reset()
    space, rng = env.action_space, np.random.default_rng(0)
    if isinstance(space, gym.spaces.Discrete):
        acts = [rng.integers(0, space.n, n).astype(np.int32) for _ in range(steps)]
    else:
        acts = [rng.uniform(space.low, space.high, (n,) + space.shape) for _ in range(steps)]
    t = time.perf_counter()
    for a in acts:
        env.step(a)
    dt = time.perf_counter() - t
    del env
    return n * steps / dt


def measure_env(name: str, rows: int, per_row: int, steps: int, updates: int,
                repeats: int) -> dict[str, list[float]]:
    """Every measurement of one env, alternated ``repeats`` times."""
    env_id = env_info(name).env_id
    twin = f"envpool:{env_id}"
    n = rows * per_row
    timers: dict[str, Callable[[], float]] = {
        "bare_envpool": lambda: bare_envpool_rate(env_id, n, steps),
        "gymnasium": lambda: gymnasium_rate(env_id, n, steps),
        "envpool_rollout": bridge_program(twin, rows, per_row, steps),
        "bridge_rollout": bridge_program(name, rows, per_row, steps),
        "envpool_train": lambda: trainer_rate(twin, rows, per_row, steps, updates=updates),
        "bridge_train": lambda: trainer_rate(name, rows, per_row, steps, updates=updates),
    }
    got: dict[str, list[float]] = {k: [] for k in timers}
    for _ in range(repeats):
        for k, timer in timers.items():
            got[k].append(timer())
    return got


def ratios(med: dict[str, float]) -> dict[str, float]:
    """The issue's goals and the context ratios, all of the same call."""
    return {"envpool_train/bridge_train": med["envpool_train"] / med["bridge_train"],
            "envpool_rollout/bare_envpool": med["envpool_rollout"] / med["bare_envpool"],
            "envpool_rollout/bridge_rollout": med["envpool_rollout"] / med["bridge_rollout"],
            "bridge_rollout/gymnasium": med["bridge_rollout"] / med["gymnasium"],
            "bare_envpool/gymnasium": med["bare_envpool"] / med["gymnasium"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", nargs="+", default=["hopper_v5", "humanoid_v5", "lunar_lander"])
    p.add_argument("--rows", type=int, default=4)
    p.add_argument("--per-row", type=int, default=8)
    p.add_argument("--steps", type=int, default=256)
    p.add_argument("--updates", type=int, default=2)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out")
    a = p.parse_args()
    import envpool

    results = {}
    for name in a.envs:
        got = measure_env(name, a.rows, a.per_row, a.steps, a.updates, a.repeats)
        med = {k: statistics.median(v) for k, v in got.items()}
        results[name] = {"env_steps_per_s": got, "median": med, "ratios": ratios(med)}
        for k, v in got.items():
            print(f"{name:13s} {k:16s} median {med[k]:9,.0f} env steps/s  ({', '.join(f'{x:,.0f}' for x in v)})")
        print("  " + "; ".join(f"{k} {v:.2f}" for k, v in results[name]["ratios"].items()), flush=True)
    out = {"rows": a.rows, "per_row": a.per_row, "steps": a.steps, "updates": a.updates, "repeats": a.repeats,
           "results": results, "cpu_count": os.cpu_count(), "load_avg": os.getloadavg(),
           "versions": {"python": platform.python_version(), "jax": jax.__version__, "gymnasium": gym.__version__,
                        "envpool": envpool.__version__, "numpy": np.__version__},
           "cpu": platform.processor() or platform.machine()}
    if a.out:
        with open(a.out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
