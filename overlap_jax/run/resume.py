"""Resume: reading a run directory's configuration back, and checking it can continue.

``resume=RUN_DIR`` continues a run with its own config.yaml (only ``RESUME_KEYS`` may change);
everything is checked (the directory is writable, its latest checkpoint matches every static
field and has one row per row of the run) before anything compiles. A finished run is left
untouched (``finished_note``).
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Sequence

import yaml

from overlap_jax.core.options import ConfigError, first_line
from overlap_jax.run import checkpoint, rows as rows_lib, runs, sweep
from overlap_jax.run.config import from_saved
from overlap_jax.run.overrides import close_keys, known_keys, override_text, unknown_saved_keys
from overlap_jax.run.schema import Config


RESUME_KEYS = ("progress", "checkpoint_every", "keep_checkpoints")


def read_run_config(run_dir: str, overrides: Sequence[str] = (), allowed: Sequence[str] = RESUME_KEYS
                    ) -> Config:
    """The configuration of an existing run directory (its config.yaml, with its sweeps and, for
    a program of a static sweep, config.json's ``program``), with the host-side keys ``allowed``
    overridable; ``ConfigError`` (one line) for a missing or unreadable config."""
    path = os.path.join(run_dir, "config.yaml")
    if not os.path.isdir(run_dir):
        raise ConfigError(f"run directory {run_dir!r} does not exist")
    try:
        with open(path) as f:
            d = yaml.safe_load(f)
        if not isinstance(d, dict):
            raise ValueError("not a mapping")
    except FileNotFoundError:
        raise ConfigError(f"{path} is missing; {run_dir!r} is not an overlap_jax run directory") from None
    except (OSError, ValueError, yaml.YAMLError) as e:
        raise ConfigError(f"{path} is not a readable config: {first_line(e)}") from None
    unknown = unknown_saved_keys(d)
    if unknown:  # as a hand-edited value is refused (checkpoint.check_same_inputs): the run as it was
        near = close_keys(unknown[0], known_keys())
        hint = f" (did you mean {' or '.join(near)}?)" if near else ""
        raise ConfigError(f"{path} has the unknown key {unknown[0]!r}{hint}, which no run writes (added by "
                          "hand?); a resume continues the run as it was: remove it, or train a new run_dir "
                          "with the option you meant")
    program = None
    try:
        with open(os.path.join(run_dir, "config.json")) as f:
            program = json.load(f).get("program")
    except (OSError, ValueError, AttributeError):
        pass
    for o in overrides:
        key, sep, value = o.partition("=")
        if key not in allowed or not sep:
            raise ConfigError(f"resume=RUN_DIR continues the run with its own config.yaml; only "
                              f"{', '.join(allowed)} may be given with it, got {o!r}")
        d[key] = yaml.safe_load(value)
    d["run_dir"] = run_dir
    try:
        return from_saved(d, program)
    except (KeyError, TypeError) as e:
        raise ConfigError(f"{path} is not a complete overlap_jax config (missing {e})") from None


def resume_config(run_dir: str, overrides: Sequence[str] = ()) -> Config:
    """The configuration for ``resume=RUN_DIR``: the run's config.yaml with ``RESUME_KEYS``
    overridable; checks the run directory is writable and its latest checkpoint matches (every
    static field, one row per row of the run, the traced values, sweeps and seed), all before
    anything compiles. For a static
    sweep, every program directory that has a checkpoint is checked."""
    cfg = read_run_config(run_dir, overrides)
    runs.check_writable(run_dir)
    if cfg.static_sweep:
        cfg = dataclasses.replace(cfg, overrides=cfg.overrides + tuple(overrides))
        for i, p in enumerate(sweep.programs(cfg)):
            sub = os.path.join(run_dir, sweep.program_dirname(i, p.program))
            if os.path.isdir(sub) and checkpoint.latest(sub) is not None and not runs.finished(sub):
                sub_cfg = read_run_config(sub, overrides)
                _check_checkpoint(sub, sub_cfg)
        return cfg
    _check_checkpoint(run_dir, cfg)
    return cfg


def _check_checkpoint(run_dir: str, cfg: Config) -> None:
    """The latest checkpoint of ``run_dir`` was written by ``cfg``'s program, for its rows, with
    its traced values (``ConfigError``, one line, otherwise; without one: what can be done)."""
    if checkpoint.latest(run_dir) is None:
        again = override_text("run_dir", run_dir)
        raise ConfigError(f"no checkpoint in {checkpoint.directory(run_dir)}: the run stopped before its "
                          f"first checkpoint was complete, so there is nothing to resume; train it again "
                          f"with: python -m overlap_jax.train {again} overwrite=true (and its other options)")
    meta = checkpoint.read_meta(run_dir)
    checkpoint.check_compatible(meta, cfg, len(rows_lib.local_rows(cfg)))
    checkpoint.check_same_inputs(meta, cfg)


def finished_note(run_dir: str, cfg: Config) -> str | None:
    """One line when ``run_dir`` (a run, or every program of a static sweep) finished: a resume
    has nothing to do there and must not touch it. None otherwise."""
    if cfg.static_sweep:
        subs = [os.path.join(run_dir, sweep.program_dirname(i, p.program))
                for i, p in enumerate(sweep.programs(cfg))]
        if not all(runs.finished(d) for d in subs):
            return None
        what = f"all {len(subs)} programs of this static sweep"
    elif runs.finished(run_dir):
        s = runs.read_summary(run_dir)
        what = f"all {s.get('updates_done')} updates"
    else:
        return None
    return (f"overlap_jax: {run_dir} finished {what} earlier; nothing to resume, nothing was "
            f"changed (train longer with a new run_dir)")
