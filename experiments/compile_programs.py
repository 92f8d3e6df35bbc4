"""Compile time of each program the CLI builds, one at a time (no contention between them).

    python experiments/compile_programs.py --env humanoid [--out compile.json]

Programs (1 seed, ``num_envs=16 num_steps=20``, 1 update per chunk, ``eval_every=4
eval_episodes=4`` unless overridden with ``--set``): ``init``; ``chunk_with_eval`` (the chunk
with the evaluation episodes inside, as ``make_train`` and the CLI before 2026-12-14 built it);
``chunk_snapshots`` (the CLI's chunk now, returning evaluation snapshots); ``eval_program`` (the
CLI's separate evaluation of those snapshots). Prints one line per program and a JSON summary.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

DEFAULTS = ["num_envs=16", "num_steps=20", "total_steps=4096", "eval_every=4", "eval_episodes=4", "seeds=1"]


def compile_times(env: str, overrides: list[str] = ()) -> dict[str, float]:
    """Seconds to compile each of the four programs, compiled one after another."""
    import jax
    import jax.numpy as jnp

    from overlap_jax.run import config, devices, program
    from overlap_jax.core.trainer import seed_keys

    cfg = config.load([f"env={env}", *DEFAULTS, *overrides])
    cli = program.Program(cfg.static, 1, devices.row_mesh())  # the CLI's init, chunk (snapshots), evaluation
    mesh = cli.mesh
    if cli.evaluate is None:
        raise ValueError("no update of this run is evaluated: pass --set eval_every=N")
    tr, keys = cli.trainer, seed_keys(0, 1)
    hyper = jax.tree.map(lambda x: jnp.asarray(x)[None], cfg.hyper.as_arrays())
    # the alternative layout being compared (not a program the CLI runs): evaluation inside the chunk
    with_eval = devices.sharded(lambda st, h, u: tr.update_chunk(st, h, 1, u), mesh, (0, 0, None), donate=(0,))
    state, first = jax.eval_shape(cli.init, keys, hyper), jnp.zeros((), jnp.int32)
    snaps = jax.eval_shape(cli.step, state, hyper, first)[2]
    out = {}
    for name, lower in (("init", lambda: cli.init.lower(keys, hyper)),
                        ("chunk_with_eval", lambda: with_eval.lower(state, hyper, first)),
                        ("chunk_snapshots", lambda: cli.step.lower(state, hyper, first)),
                        ("eval_program", lambda: cli.evaluate.lower(snaps))):
        t = time.perf_counter()
        lower().compile()
        out[name] = time.perf_counter() - t
        print(f"{env} {name}: {out[name]:.1f} s", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="humanoid")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--out", default=None, help="also write the JSON here")
    a = p.parse_args(argv)
    from overlap_jax.run import runs

    try:
        times = compile_times(a.env, a.set)
    except ValueError as e:  # ConfigError is one too
        print(f"compile_programs: error: {e}", file=sys.stderr)
        return 2
    res = {"env": a.env, "overrides": DEFAULTS + a.set, "compile_s": times, "versions": runs.versions()}
    print(json.dumps(res["compile_s"]))
    if a.out:
        runs.write_json(a.out, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
