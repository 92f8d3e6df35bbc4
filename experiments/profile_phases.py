"""Where does an update's time go? Per-phase timing of the training program on one accelerator.

    python experiments/profile_phases.py --env humanoid --seeds 1,9 [--out phases.json]

For each seed count S (vmapped, as the CLI runs them) it compiles and times:

* ``ceiling``  -- VecEnv + the initial policy under ``lax.scan`` (``bench.ceiling``), S=1 only;
* ``collect``  -- the trainer's rollout + GAE + batch flattening (``Trainer.collect``);
* ``sgd``      -- the epochs x minibatches of SGD on that batch (``Trainer._sgd``);
* ``update``   -- one whole update (``update_chunk`` of 1, evaluation compiled in, not due);
* ``flat``     -- ``collect`` for ONE seed with S x num_envs envs (is a nested seed x env vmap
  of the env step slower than one flat batch of the same size?).
* ``update_noeval`` -- compile time of ``update`` without the evaluation branch (S=1).

All programs are lowered first and compiled concurrently in threads (XLA compiles release the
GIL), then each is timed: 1 warm-up call, then ``--repeats`` calls, each ending in
``block_until_ready``. The remainder update - collect - sgd is the diagnostics, the normaliser
update and the host round trip.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import dataclasses
import json
import os
import sys
import time

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from overlap_jax import bench, config  # noqa: E402
from overlap_jax.trainer import Trainer, seed_keys  # noqa: E402


def _programs(cfg: config.Config, seeds: list[int]) -> tuple[dict, dict]:
    """Lowered (not yet compiled) programs on abstract inputs: ``inits[(tag, S)]`` and
    ``progs[name] = (lowered, tag, S, kind)``."""
    s = cfg.static
    hyper = cfg.hyper.as_arrays()
    statics = {"base": s, "noeval": dataclasses.replace(s, eval_every=0)}
    for S in seeds:
        if S > 1:
            statics[f"flat{S}"] = dataclasses.replace(s, num_envs=S * s.num_envs)
    trainers = {tag: Trainer(st) for tag, st in statics.items()}
    inits, progs, abstract = {}, {}, {}

    def state_of(tag, S):
        if (tag, S) not in inits:
            init = jax.jit(jax.vmap(trainers[tag].init, in_axes=(0, None)))
            inits[(tag, S)] = init.lower(seed_keys(0, S), hyper)
            abstract[(tag, S)] = jax.eval_shape(init, seed_keys(0, S), hyper)
        return abstract[(tag, S)]

    def add(name, tag, S, kind):
        tr, st = trainers[tag], state_of(tag, S)
        collect = jax.vmap(lambda st, h: tr.collect(st.params, st.obs_stats, st.env_state, st.key, h)[2],
                           in_axes=(0, None))
        if kind == "collect":
            low = jax.jit(collect).lower(st, hyper)
        elif kind == "sgd":
            batch = jax.eval_shape(collect, st, hyper)
            low = jax.jit(jax.vmap(lambda st, b, h: tr._sgd(st.params, st.opt_state, b, h, st.beta,
                                                            h.lr, st.key)[:2],
                                   in_axes=(0, 0, None))).lower(st, batch, hyper)
        else:
            low = jax.jit(jax.vmap(lambda st, h, u: tr.update_chunk(st, h, 1, u),
                                   in_axes=(0, None, None))).lower(st, hyper, jnp.zeros((), jnp.int32))
        progs[name] = (low, tag, S, kind)

    for S in seeds:
        for kind in ("collect", "sgd", "update"):
            add(f"{kind}/{S}", "base", S, kind)
        if S > 1:
            add(f"flat/{S}", f"flat{S}", 1, "collect")
    add("update_noeval/1", "noeval", 1, "update")
    return inits, progs


def _time(compiled, args, repeats: int) -> float:
    out = compiled(*args)
    jax.block_until_ready(out)
    t = time.perf_counter()
    for _ in range(repeats):
        out = compiled(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - t) / repeats


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--env", default="humanoid")
    p.add_argument("--algo", default="ppo")
    p.add_argument("--seeds", default="1,9")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=8)
    p.add_argument("--override", action="append", default=[])
    p.add_argument("--out", default="phases.json")
    a = p.parse_args()
    cfg = config.load([f"env={a.env}", f"algo={a.algo}", *a.override])
    s = cfg.static
    seeds = [int(x) for x in a.seeds.split(",")]
    print(f"device {jax.devices()[0]} env={s.env} batch {s.num_envs}x{s.num_steps} "
          f"epochs {s.epochs} minibatches {s.minibatches}", flush=True)

    t0 = time.perf_counter()
    ceil = bench.ceiling(cfg, repeats=a.repeats)
    print(f"ceiling: {ceil['env_steps_per_sec']:,.0f} steps/s, compile {ceil['compile_time_s']:.1f}s", flush=True)

    t_lower = time.perf_counter()
    inits, progs = _programs(cfg, seeds)
    t_lower = time.perf_counter() - t_lower
    jobs = {**{("init",) + k: low for k, low in inits.items()},
            **{(name,): v[0] for name, v in progs.items()}}

    def comp(job):
        t = time.perf_counter()
        c = jobs[job].compile()
        return job, c, time.perf_counter() - t

    t_comp = time.perf_counter()
    compiled, compile_s = {}, {}
    with cf.ThreadPoolExecutor(a.threads) as ex:
        for job, c, dt in ex.map(comp, list(jobs)):
            compiled[job], compile_s["/".join(map(str, job))] = c, dt
            print(f"compiled {job} in {dt:.1f}s", flush=True)
    t_comp = time.perf_counter() - t_comp
    print(f"lowering {t_lower:.1f}s; {len(jobs)} programs compiled concurrently in "
          f"{t_comp:.1f}s wall (sum of per-program times {sum(compile_s.values()):.1f}s)", flush=True)

    hyper = cfg.hyper.as_arrays()
    rows, states = {}, {}
    for name, (_, tag, S, kind) in progs.items():
        if tag == "noeval":
            continue
        if (tag, S) not in states:
            states[(tag, S)] = compiled[("init", tag, S)](seed_keys(0, S), hyper)
        st = states[(tag, S)]
        if kind == "collect":
            args = (st, hyper)
        elif kind == "sgd":
            args = (st, compiled[(f"collect/{S}",)](st, hyper), hyper)
        else:
            args = (st, hyper, jnp.zeros((), jnp.int32))
        dt = _time(compiled[(name,)], args, a.repeats)
        steps = (S if tag == "base" else int(tag[4:])) * s.batch_size
        rows[name] = {"time_s": dt, "env_steps_per_sec": steps / dt, "compile_s": compile_s[name]}
        print(f"{name:>14}: {dt * 1e3:9.1f} ms  {steps / dt:>12,.0f} steps/s", flush=True)
        del args

    result = {"device": str(jax.devices()[0]), "versions": bench.runs.versions(), "env": s.env,
              "algo": s.algo, "ceiling": ceil, "phases": rows, "compile_s": compile_s,
              "compile_wall_s": t_comp, "total_s": time.perf_counter() - t0}
    with open(a.out, "w") as f:
        json.dump(result, f, indent=2, default=str)
    print("\n| phase | " + " | ".join(f"S={S}" for S in seeds) + " |")
    print("|---|" + "---|" * len(seeds))
    for ph in ("collect", "sgd", "update", "flat"):
        cells = [f"{rows[f'{ph}/{S}']['time_s'] * 1e3:.0f} ms" if f"{ph}/{S}" in rows else "–" for S in seeds]
        print(f"| {ph} | " + " | ".join(cells) + " |")
    other = [rows[f"update/{S}"]["time_s"] - rows[f"collect/{S}"]["time_s"] - rows[f"sgd/{S}"]["time_s"]
             for S in seeds]
    print("| update - collect - sgd | " + " | ".join(f"{x * 1e3:.0f} ms" for x in other) + " |")
    print(f"compile: update/1 {compile_s.get('update/1', 0):.1f}s, without eval "
          f"{compile_s.get('update_noeval/1', 0):.1f}s, ceiling {ceil['compile_time_s']:.1f}s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
