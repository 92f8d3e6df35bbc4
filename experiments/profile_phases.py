"""Where does an update's time go? Per-phase timing of the training program on one accelerator.

    python experiments/profile_phases.py --env humanoid --seeds 1,9 [--out phases.json]

For each seed count S (vmapped, as the CLI runs them) it compiles and times:

* ``ceiling``  -- VecEnv + the initial policy under ``lax.scan`` (``bench.ceiling``), S=1 only;
* ``collect``  -- the trainer's rollout + GAE + batch flattening (``Trainer.collect``) and the
  SGD's input (``Trainer.prepare``: normaliser update, segments when ``recompute_adv``);
* ``sgd``      -- the update rule's step on that batch (``Trainer.rule.step``);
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
from typing import Any

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from overlap_jax.tools import bench  # noqa: E402
from overlap_jax.run import config
from overlap_jax.core.trainer import Trainer, seed_keys  # noqa: E402


def _programs(cfg: config.Config, seeds: list[int], phases: set[str]) -> tuple[dict, dict]:
    """Lowered (not yet compiled) programs on abstract inputs: ``inits[(tag, S)]`` and
    ``progs[name] = (lowered, tag, S, kind)``."""
    s = cfg.static
    hyper = cfg.hyper.as_arrays()
    statics = {"base": s, "noeval": dataclasses.replace(s, eval_every=0)}
    for S in seeds:
        if S > 1:
            statics[f"flat{S}"] = dataclasses.replace(s, num_envs=S * s.num_envs)
    trainers = {tag: Trainer(st) for tag, st in statics.items()}
    inits, progs, abstract, inputs = {}, {}, {}, {}

    def state_of(tag, S):
        if (tag, S) not in inits:
            init = jax.jit(jax.vmap(trainers[tag].init, in_axes=(0, None)))
            inits[(tag, S)] = init.lower(seed_keys(0, S), hyper)
            abstract[(tag, S)] = jax.eval_shape(init, seed_keys(0, S), hyper)
        return abstract[(tag, S)]

    def collect_of(tr):
        # collect, then the SGD's and the diagnostics' inputs as Trainer.update prepares them
        # (Segments when recompute_adv), so "sgd" and "diag" time those phases alone
        def prepared_of(st, h):
            env_state, traj, batch, next_values, _ = tr.collect(st.params, st.obs_stats, st.env_state, st.key, h,
                                                                st.core)
            return tr.prepare(st.obs_stats, env_state, traj, batch, next_values, h)[:2]

        return jax.vmap(prepared_of, in_axes=(0, None))

    def inputs_of(tag, S):  # the abstract (SGD input, diagnostics input), traced once per (tag, S)
        if (tag, S) not in inputs:
            inputs[(tag, S)] = jax.eval_shape(collect_of(trainers[tag]), state_of(tag, S), hyper)
        return inputs[(tag, S)]

    def add(name, tag, S, kind):
        tr, st = trainers[tag], state_of(tag, S)
        if kind == "collect":
            low = jax.jit(collect_of(tr)).lower(st, hyper)
        elif kind.startswith("sgd"):
            batch = inputs_of(tag, S)[0]
            precision = {"sgd": None, "sgd_f32": "float32", "sgd_bf16": "bfloat16"}[kind]
            with jax.default_matmul_precision(precision):
                low = jax.jit(jax.vmap(lambda st, b, h: tr.rule.step(st.params, st.opt_state, b, h, st.beta,
                                                                    h.lr, st.key)[:2],
                                       in_axes=(0, 0, None))).lower(st, batch, hyper)
        elif kind == "diag":
            batch = inputs_of(tag, S)[1]
            low = jax.jit(jax.vmap(lambda st, b, h: tr.diagnose(st.params, b, h),
                                   in_axes=(0, 0, None))).lower(st, batch, hyper)
        else:
            low = jax.jit(jax.vmap(lambda st, h, u: tr.update_chunk(st, h, 1, u),
                                   in_axes=(0, None, None))).lower(st, hyper, jnp.zeros((), jnp.int32))
        progs[name] = (low, tag, S, kind)

    for S in seeds:
        for kind in ("collect", "sgd", "sgd_f32", "sgd_bf16", "diag", "update"):
            needs_batch = kind == "collect" and phases & {"sgd", "sgd_f32", "sgd_bf16", "diag"}
            if kind in phases or needs_batch:
                add(f"{kind}/{S}", "base", S, kind)
        if S > 1 and "flat" in phases:
            add(f"flat/{S}", f"flat{S}", 1, "collect")
    if "update_noeval" in phases:
        add("update_noeval/1", "noeval", 1, "update")
    return inits, progs


def _quantile(seeds: list[int], n: int, repeats: int) -> dict[str, float]:
    """ms of jnp.quantile(x, 0.99) vs jnp.max over [S, n] (the diagnostics' p99 is a sort)."""
    out = {}
    for S in seeds:
        x = jax.random.normal(jax.random.PRNGKey(0), (S, n))
        for name, f in (("quantile", lambda x: jnp.quantile(x, 0.99, axis=-1)),
                        ("max", lambda x: jnp.max(x, axis=-1))):
            c = jax.jit(f).lower(x).compile()
            out[f"{name}/{S}_ms"] = _time(c, (x,), repeats) * 1e3
    return out


def _solver_iterations(cfg: config.Config, sizes: list[int], steps: int = 20) -> dict[str, Any]:
    """Mean and max MJX solver iterations per env step over ``steps`` steps of the initial
    policy, for ``num_envs`` in ``sizes``: a vmapped while loop runs the batch's max."""
    out = {}
    for n in sizes:
        tr = Trainer(dataclasses.replace(cfg.static, num_envs=n))
        st = jax.jit(tr.init)(jax.random.PRNGKey(0), cfg.hyper.as_arrays())

        def run(vs, key):
            def step(c, k):
                vs = c
                vs, _ = tr.env.step(vs, tr.act(st.params, st.obs_stats, vs.obs, k))
                it = getattr(vs.env_state.pipeline_state, "solver_niter", -jnp.ones(n))
                return vs, (jnp.mean(it), jnp.max(it))
            return jax.lax.scan(step, vs, jax.random.split(key, steps))[1]

        try:
            mean, mx = jax.jit(run)(st.env_state, jax.random.PRNGKey(1))
            out[str(n)] = {"mean": float(jnp.mean(mean)), "max_per_step_mean": float(jnp.mean(mx)),
                           "max": float(jnp.max(mx))}
        except Exception as e:  # not an MJX env
            out[str(n)] = f"{type(e).__name__}: {e}"[:200]
    return out


def _time(compiled, args, repeats: int) -> float:
    out = compiled(*args)
    jax.block_until_ready(out)
    t = time.perf_counter()
    for _ in range(repeats):
        out = compiled(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - t) / repeats


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--env", default="humanoid")
    p.add_argument("--algo", default="ppo")
    p.add_argument("--seeds", default="1,9")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=8)
    p.add_argument("--override", action="append", default=[])
    p.add_argument("--out", default="phases.json")
    p.add_argument("--phases", default="ceiling,collect,sgd,diag,update,flat,update_noeval",
                   help="subset of ceiling,collect,sgd,sgd_f32,sgd_bf16,diag,update,flat,"
                        "update_noeval,quantile,niter")
    a = p.parse_args(argv)
    cfg = config.load([f"env={a.env}", f"algo={a.algo}", *a.override])
    s = cfg.static
    seeds = [int(x) for x in a.seeds.split(",")]
    print(f"device {jax.devices()[0]} env={s.env} batch {s.num_envs}x{s.num_steps} "
          f"epochs {s.epochs} minibatches {s.minibatches}", flush=True)

    phases = set(a.phases.split(","))
    t0 = time.perf_counter()
    ceil = {}
    if "ceiling" in phases:
        ceil = bench.ceiling(cfg, repeats=a.repeats)
        print(f"ceiling: {ceil['env_steps_per_sec']:,.0f} steps/s, compile {ceil['compile_time_s']:.1f}s", flush=True)
    extra = {}
    if "quantile" in phases:
        extra["quantile"] = _quantile(seeds, s.batch_size, a.repeats)
    if "niter" in phases:
        extra["niter"] = _solver_iterations(cfg, [S * s.num_envs for S in seeds])

    t_lower = time.perf_counter()
    inits, progs = _programs(cfg, seeds, phases)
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
        if (tag, S) not in states:
            states[(tag, S)] = compiled[("init", tag, S)](seed_keys(0, S), hyper)
        st = states[(tag, S)]
        if kind == "collect":
            args = (st, hyper)
        elif kind.startswith("sgd") or kind == "diag":
            if (S, "batch") not in states:
                states[(S, "batch")] = compiled[(f"collect/{S}",)](st, hyper)
            args = (st, states[(S, "batch")][0 if kind.startswith("sgd") else 1], hyper)
        else:
            args = (st, hyper, jnp.zeros((), jnp.int32))
        dt = _time(compiled[(name,)], args, a.repeats)
        steps = (int(tag[4:]) if tag.startswith("flat") else S) * s.batch_size
        rows[name] = {"time_s": dt, "env_steps_per_sec": steps / dt, "compile_s": compile_s[name]}
        print(f"{name:>14}: {dt * 1e3:9.1f} ms  {steps / dt:>12,.0f} steps/s", flush=True)
        del args

    result = {"device": str(jax.devices()[0]), "versions": bench.runs.versions(), "env": s.env,
              "algo": s.algo, "ceiling": ceil, "phases": rows, "extra": extra, "compile_s": compile_s,
              "compile_wall_s": t_comp, "total_s": time.perf_counter() - t0}
    with open(a.out, "w") as f:
        json.dump(result, f, indent=2, default=str)
    print("\n| phase | " + " | ".join(f"S={S}" for S in seeds) + " |")
    print("|---|" + "---|" * len(seeds))
    for ph in ("collect", "sgd", "sgd_f32", "sgd_bf16", "diag", "update", "update_noeval", "flat"):
        cells = [f"{rows[f'{ph}/{S}']['time_s'] * 1e3:.0f} ms" if f"{ph}/{S}" in rows else "–" for S in seeds]
        if any(c != "–" for c in cells):
            print(f"| {ph} | " + " | ".join(cells) + " |")
    print("compile s: " + ", ".join(f"{k} {v:.1f}" for k, v in compile_s.items()))
    for k, v in extra.items():
        print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
