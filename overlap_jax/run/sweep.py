"""Static sweeps: an outer loop of compiled programs, composed and trained here.

Shape-changing keys (``schema.SWEEP_STATIC``: env, num_envs, network sizes, ...) cannot share a
program: each combination is composed as if given on the command line (``programs``) and trained
as its own program by the host loop (``hostloop.train_program``), in its own sub-directory
``RUN_DIR/p<i>-<key=value...>/`` (a complete run directory), listed in ``RUN_DIR/sweep.json``
(``run``). Traced sweeps (``sweep.lr=[...]``) are rows of one program (``overlap_jax.run.rows``).
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import re
import time
from typing import Any, Sequence

import jax

from overlap_jax.run import checkpoint, runs
from overlap_jax.run import config as config_lib
from overlap_jax.run.overrides import hydra_value
from overlap_jax.run.schema import Config
from overlap_jax.run.hostloop import StopRequest, train_program
from overlap_jax.run.rows import hp_text, jsonable


def programs(cfg: Config) -> list[Config]:
    """One validated ``Config`` per combination of the static sweep (just ``[cfg]`` without
    one), composed as if the values were given on the command line (so ``algo=`` / ``env=``
    bring their YAML defaults). Raises ``ConfigError`` for any invalid combination, before
    anything compiles."""
    if not cfg.static_sweep:
        return [cfg]
    keys = [k for k, _ in cfg.static_sweep]
    traced = [f"sweep.{k}=" + hydra_value(list(v)) for k, v in cfg.sweep]
    # a swept key also given plainly (num_steps=16 sweep.num_steps=[16,8]): the sweep decides
    base = [o for o in cfg.overrides if o.partition("=")[0].lstrip("+~") not in keys]
    out = []
    for combo in itertools.product(*(v for _, v in cfg.static_sweep)):
        extra = [f"{k}={hydra_value(v)}" for k, v in zip(keys, combo)]
        c = config_lib.load(base + extra + traced)
        out.append(dataclasses.replace(c, program=tuple(zip(keys, combo)), overrides=cfg.overrides))
    return out


def program_dirname(index: int, program: Sequence[tuple[str, Any]]) -> str:
    parts = [f"{k.split('.')[-1]}={hp_text(v)}" for k, v in program]
    return re.sub(r"[^A-Za-z0-9._=,-]", "_", f"p{index:02d}-" + ",".join(parts))


def run(cfg: Config, run_dir: str | None, log, resume: bool, stop: StopRequest,
        stop_after: int | None = None, progs: Sequence[Config] | None = None) -> dict[str, Any]:
    """Train the programs of ``cfg``'s static sweep (``progs``: ``programs(cfg)``, composed here
    if not given) in turn, each in ``run_dir/p<i>-.../``; ``run_dir/sweep.json`` lists them and
    ``run_dir/config.yaml`` records the whole sweep. With ``resume`` a finished program is
    skipped, an unfinished one resumed from its checkpoint and a missing one trained. A stop
    request (or ``stop_after`` updates of one program, for tests) ends the sweep after that
    program's checkpoint."""
    progs = programs(cfg) if progs is None else progs
    if run_dir and not resume:
        runs.write_config(run_dir, dataclasses.replace(cfg, raw={**cfg.raw, "overrides": list(cfg.overrides)}))
    log(f"overlap_jax: static sweep over {', '.join(k for k, _ in cfg.static_sweep)}: "
        f"{len(progs)} compiled programs, one after another")
    t0 = time.perf_counter()
    entries, summaries = [], []
    for i, p in enumerate(progs):
        sub = os.path.join(run_dir, program_dirname(i, p.program)) if run_dir else None
        if sub:
            os.makedirs(sub, exist_ok=True)
            p = dataclasses.replace(p, run_dir=sub)
        log(f"--- program {i + 1}/{len(progs)}: " + " ".join(f"{k}={hp_text(v)}" for k, v in p.program))
        if stop.signal:  # stopped in an earlier program: leave the rest for the resume
            continue
        s = _program(p, sub, log, resume, stop, stop_after)
        s.pop("_state", None)
        summaries.append(s)
        entries.append({"index": i, "dir": os.path.basename(sub) if sub else None,
                        "program": jsonable(dict(p.program)), "final_return_mean": s.get("final_return_mean"),
                        "compile_time_s": s.get("compile_time_s"), "train_time_s": s.get("train_time_s"),
                        "interrupted": bool(s.get("interrupted"))})
    out = {"static_sweep": {k: [list(x) if isinstance(x, tuple) else x for x in v] for k, v in cfg.static_sweep},
           "sweep": {k: list(v) for k, v in cfg.sweep},
           "programs": entries, "wall_time_s": time.perf_counter() - t0,
           "interrupted": len(entries) < len(progs) or any(e["interrupted"] for e in entries),
           "command": runs.command_line(), "device": str(jax.devices()[0]),
           "devices": jax.local_device_count()}
    if run_dir:
        runs.write_json(os.path.join(run_dir, "sweep.json"), out)
    out["summaries"] = summaries
    if stop.signal and run_dir:
        log(f"stopped by {stop.signal}; resume with: {runs.resume_command(run_dir)}")
    return out


def _program(p: Config, sub: str | None, log, resume: bool, stop: StopRequest,
             stop_after: int | None) -> dict[str, Any]:
    """One program of the sweep: skipped when it finished earlier (a resume), resumed from its
    checkpoint, or trained from the start (files of an attempt without a checkpoint removed)."""
    if resume and sub and runs.finished(sub):
        log(f"{sub}: finished earlier, skipped")
        return runs.read_summary(sub)
    if resume and sub and checkpoint.latest(sub) is not None:
        return train_program(p, sub, log, True, stop_after, stop)
    if sub:  # never started, or stopped before its first checkpoint: train it from the start
        for f in runs.RUN_FILES:
            path = os.path.join(sub, f)
            if os.path.isfile(path):
                os.remove(path)
    return train_program(p, sub, log, False, stop_after, stop)
