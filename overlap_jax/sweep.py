"""Static sweeps: an outer loop of compiled programs.

Shape-changing keys (``config.SWEEP_STATIC``: env, num_envs, network sizes, ...) cannot share a
program: each combination is composed as if given on the command line and trained as its own
program, in its own sub-directory ``RUN_DIR/p<i>-<key=value...>/`` (a complete run directory),
listed in ``RUN_DIR/sweep.json``. Traced sweeps (``sweep.lr=[...]``) are rows of one program
(``overlap_jax.rows``), sharded over the devices (``overlap_jax.devices``) and planned into
memory (``overlap_jax.memory``); this module re-exports those names, the sweep API of earlier
versions.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import re
import time
from typing import Any, Callable, Sequence

import jax

from overlap_jax import config as config_lib
from overlap_jax import runs
from overlap_jax.config import Config
from overlap_jax.devices import AXIS, pad_rows, place, row_mesh, sharded, unpad  # noqa: F401
from overlap_jax.memory import (Plan, compiled_bytes, describe, device_budget,  # noqa: F401
                                estimate_row_bytes, plan, replan, transition_shapes, tree_bytes)
from overlap_jax.rows import (Row, as_rows, grid_summary, hp_keys, hp_text, jsonable,  # noqa: F401
                              local_rows, process_share, row_inputs, row_records, rows)


def programs(cfg: Config) -> list[Config]:
    """One validated ``Config`` per combination of the static sweep (just ``[cfg]`` without
    one), composed as if the values were given on the command line (so ``algo=`` / ``env=``
    bring their YAML defaults). Raises ``ConfigError`` for any invalid combination, before
    anything compiles."""
    if not cfg.static_sweep:
        return [cfg]
    keys = [k for k, _ in cfg.static_sweep]
    traced = [f"sweep.{k}=" + config_lib.hydra_value(list(v)) for k, v in cfg.sweep]
    # a swept key also given plainly (num_steps=16 sweep.num_steps=[16,8]): the sweep decides
    base = [o for o in cfg.overrides if o.partition("=")[0].lstrip("+~") not in keys]
    out = []
    for combo in itertools.product(*(v for _, v in cfg.static_sweep)):
        extra = [f"{k}={config_lib.hydra_value(v)}" for k, v in zip(keys, combo)]
        c = config_lib.load(base + extra + traced)
        out.append(dataclasses.replace(c, program=tuple(zip(keys, combo)), overrides=cfg.overrides))
    return out


def program_dirname(index: int, program: Sequence[tuple[str, Any]]) -> str:
    parts = [f"{k.split('.')[-1]}={hp_text(v)}" for k, v in program]
    return re.sub(r"[^A-Za-z0-9._=,-]", "_", f"p{index:02d}-" + ",".join(parts))


def run_programs(cfg: Config, run_dir: str | None, run_fn: Callable[..., dict], log=print
                 ) -> dict[str, Any]:
    """Train every program of ``cfg``'s static sweep in turn with ``run_fn(cfg, run_dir, log)``
    (``train.run``), each in ``run_dir/p<i>-.../``; ``run_dir/sweep.json`` lists them."""
    progs = programs(cfg)
    log(f"overlap_jax: static sweep over {', '.join(k for k, _ in cfg.static_sweep)}: "
        f"{len(progs)} compiled programs, one after another")
    t0 = time.perf_counter()
    entries, summaries = [], []
    for i, p in enumerate(progs):
        sub = None
        if run_dir:
            sub = os.path.join(run_dir, program_dirname(i, p.program))
            os.makedirs(sub, exist_ok=True)
            p = dataclasses.replace(p, run_dir=sub)
        log(f"--- program {i + 1}/{len(progs)}: "
            + " ".join(f"{k}={hp_text(v)}" for k, v in p.program))
        s = run_fn(p, sub, log)
        s.pop("_state", None)
        if s.get("skipped"):  # a stop request came before this program started
            continue
        summaries.append(s)
        entries.append({"index": i, "dir": os.path.basename(sub) if sub else None,
                        "program": jsonable(dict(p.program)),
                        "final_return_mean": s.get("final_return_mean"),
                        "compile_time_s": s.get("compile_time_s"),
                        "train_time_s": s.get("train_time_s"),
                        "interrupted": bool(s.get("interrupted"))})
    out = {"static_sweep": {k: [list(x) if isinstance(x, tuple) else x for x in v]
                            for k, v in cfg.static_sweep},
           "sweep": {k: list(v) for k, v in cfg.sweep},
           "programs": entries, "wall_time_s": time.perf_counter() - t0,
           "interrupted": len(entries) < len(progs) or any(e["interrupted"] for e in entries),
           "command": runs.command_line(), "device": str(jax.devices()[0]),
           "devices": jax.local_device_count()}
    if run_dir:
        runs.write_json(os.path.join(run_dir, "sweep.json"), out)
    out["summaries"] = summaries
    return out
