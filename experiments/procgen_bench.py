"""Procgen throughput, same process, alternated: our bridged env against a bare gym3 loop.

    python experiments/procgen_bench.py --game coinrun --num-envs 64 --steps 256 --repeats 3

* ``bare``: one ``ProcgenGym3Env(num=N)``, uniform random actions, ``act`` / ``observe`` in a
  Python loop (what gym3 costs by itself);
* ``bridge``: ``make_vec_env("procgen:<game>", N)`` (one row) stepped ``--steps`` times inside one
  jitted ``lax.scan`` with uniform random actions drawn in the program: the host callback, the
  uint8 frames' copies and the episode bookkeeping on top of the same C++ env;
* ``rollout`` (``--policy``): the trainer's own rollout (``Trainer.collect``: the policy's and the
  critic's CNN on every step, then GAE) at the env's YAML network; on CPU the CNN dominates.

Prints env steps/s per repeat and the median of each. Needs procgen (``python -m
overlap_jax.install procgen``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from overlap_jax.run import config  # noqa: E402
from overlap_jax.envs import make_vec_env, procgen  # noqa: E402
from overlap_jax.core.trainer import Trainer  # noqa: E402


def bare(game: str, n: int, steps: int) -> float:
    env = procgen._env_class()(num=n, env_name=game, distribution_mode="easy", num_levels=200,
                               start_level=0, rand_seed=0)
    rng = np.random.default_rng(0)
    env.observe()
    t = time.perf_counter()
    for _ in range(steps):
        env.act(rng.integers(0, 15, n).astype(np.int32))
        env.observe()
    dt = time.perf_counter() - t
    env.close()
    return n * steps / dt


def bridge_program(game: str, n: int, steps: int):
    env = make_vec_env(f"procgen:{game}", n)

    def run(key):
        vs = env.reset(key)

        def step(carry, k):
            vs, out = env.step(carry, jax.random.randint(k, (n,), 0, 15))
            return vs, out.reward.sum()

        return jax.lax.scan(step, vs, jax.random.split(key, steps))[1].sum()

    return jax.jit(run)


def rollout_program(game: str, n: int, steps: int):
    cfg = config.load([f"env=procgen:{game}", f"num_envs={n}", f"num_steps={steps}", "minibatches=1"])
    tr = Trainer(cfg.static)
    state = tr.init(jax.random.PRNGKey(0), cfg.hyper)
    fn = jax.jit(lambda st, k: tr.collect(st.params, st.obs_stats, st.env_state, k, cfg.hyper)[2].adv.sum())
    return lambda key: fn(state, key)


def timed(fn, key) -> float:
    t = time.perf_counter()
    jax.block_until_ready(fn(key))
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--game", default="coinrun")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--policy", action="store_true", help="also time the trainer's rollout (CNN on every step)")
    a = ap.parse_args()
    n, steps = a.num_envs, a.steps
    progs = {"bridge": bridge_program(a.game, n, steps)}
    if a.policy:
        progs["rollout"] = rollout_program(a.game, n, steps)
    for name, fn in progs.items():  # compile and warm up
        timed(fn, jax.random.PRNGKey(99))
    res: dict[str, list[float]] = {"bare": [], **{k: [] for k in progs}}
    for r in range(a.repeats):
        res["bare"].append(bare(a.game, n, steps))
        for name, fn in progs.items():
            res[name].append(n * steps / timed(fn, jax.random.PRNGKey(r)))
        print(f"repeat {r}: " + ", ".join(f"{k} {v[-1]:,.0f}" for k, v in res.items()), flush=True)
    med = {k: float(np.median(v)) for k, v in res.items()}
    print(f"{a.game}, {n} envs x {steps} steps, {jax.devices()[0].platform}, median env steps/s: "
          + ", ".join(f"{k} {v:,.0f}" for k, v in med.items())
          + f"; bridge / bare = {med['bridge'] / med['bare']:.2f}")


if __name__ == "__main__":
    main()
