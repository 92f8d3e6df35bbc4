"""What a run's configuration is: the ``Config`` type and the option tables derived from the
declarations.

* ``Static`` and ``Hyper`` (``overlap_jax.core.options``) are the training program's options: what
  decides the compiled program, and its traced (vmappable) hyperparameters. The algo's update
  rule adds its own (``overlap_jax.core.rules``: ``Static.rule`` / ``Hyper.rule``), the env's
  source its own (``Static.env_options``).
* ``Config`` adds the seeds and the host-side options (run directory, checkpoints, loggers),
  declared here with ``options.opt`` as the others are in their modules.

The tables (``OPTIONS``, ``SWEEP_STATIC``, ``SWEEP_TRACED``, ...) are read from those
declarations, the registered rules' and sources' included. This module imports no other of the
configuration's (``checks``, ``compose``, ``grid``, ``overrides``, ``config``): they all read it.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from typing import Any

from overlap_jax.core.options import (AT_LEAST_1, HYPER_OPTIONS, POSITIVE, REQUIRED, STATIC_OPTIONS, Hyper,
                                      Option, Range, Static, all_source_options, opt, options)
from overlap_jax.core.rules import registry

# overlap_jax/conf, the package's own (this module is overlap_jax/run/schema.py)
CONF_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "conf")
LOGGERS = ("csv", "tensorboard", "wandb")  # csv is always written; the others add to it


def _loggers(names: tuple[str, ...]) -> tuple[str, ...]:
    """csv and the names given, in ``LOGGERS`` order (unknown names last, for the check)."""
    return tuple(n for n in LOGGERS if n == "csv" or n in names) + tuple(n for n in names if n not in LOGGERS)


@dataclass(frozen=True)
class Config:
    """Everything a run needs: the program (static), its traced hyperparameters, the seeds and
    host-side options."""

    static: Static = field(default_factory=Static)
    hyper: Hyper = field(default_factory=Hyper)
    seeds: int = opt(4, "independent seeds, vmapped in one compiled program", allowed=AT_LEAST_1,
                     compat=REQUIRED)
    seed: int = opt(0, "seeds use PRNGKey(seed), ..., PRNGKey(seed + seeds - 1)", allowed=Range(0),
                    compat=REQUIRED)
    run_dir: str | None = opt(None, "the run directory; null: <runs_root>/<env>-<algo>-<timestamp>")
    runs_root: str = opt("runs", "where run directories are made when run_dir is null")
    updates_per_chunk: int | None = opt(None, "updates per compiled call between progress reports; "
                                        "null: about 20 reports", allowed=AT_LEAST_1)
    progress: bool = opt(True, "print a progress line per chunk", compat=REQUIRED)
    checkpoint_every: int | None = opt(None, "updates between checkpoints; null: about 10 per run; "
                                       "always at the end", allowed=AT_LEAST_1)
    keep_checkpoints: int = opt(3, "newest checkpoints kept on disk", allowed=AT_LEAST_1)
    overwrite: bool = opt(False, "replace an existing run directory (after the new config validated)")
    memory_limit_mb: float | None = opt(None, "sweeps: memory to plan rows against; null: the device's "
                                        "(GPU) / available RAM (CPU)", allowed=POSITIVE)
    logger: tuple[str, ...] = opt(("csv",), "metric loggers: csv (always) plus tensorboard (RUN_DIR/tb/) "
                                  "and/or wandb", allowed=LOGGERS, parse=_loggers)
    wandb_project: str | None = opt(None, "logger=wandb: the W&B project; null: W&B's default")
    wandb_group: str | None = opt(None, "logger=wandb: the W&B run group; null: none")
    # Sweeps (see overlap_jax/run/sweep.py): traced keys are vmapped in one program; static keys are
    # an outer loop of programs. Each is ((key, (v1, v2, ...)), ...) in command-line order.
    sweep: tuple = ()
    static_sweep: tuple = ()
    program: tuple = ()  # ((static key, value), ...) this program of a static sweep stands for
    # multi-algo programs (sweep.algo): ((algo id, Hyper), ...), each algo's traced values as
    # `algo=<id>` with the same overrides composes them; a row takes its algo's, then its swept values
    algo_hyper: tuple = ()
    overrides: tuple = ()  # the non-sweep overrides (algo_hyper.* too) this config was composed from
    raw: dict = field(default_factory=dict, compare=False, hash=False)  # the resolved YAML


HOST_OPTIONS = options(Config, "host")


def all_options() -> tuple[Option, ...]:
    """Every option, in declaration order: Static's, the registered env sources' (static), the
    registered rules' static ones, Hyper's, the rules' traced ones, Config's (a rule or source
    registered later is included)."""
    return (STATIC_OPTIONS + all_source_options() + registry.all_options("static") + HYPER_OPTIONS
            + registry.all_options("traced") + HOST_OPTIONS)


def sweep_keys(owner: str) -> tuple[str, ...]:
    """The sweepable keys of the ``owner`` ("static": one program each; "traced": vmapped in one
    program) options, the registered rules' included."""
    return tuple(o.sweep_key for o in all_options() if o.owner == owner and o.sweep)


OPTIONS = all_options()
"""Every option of the package's rules and program, in ``all_options``' order."""
TRACED_NAMES = tuple(o.name for o in OPTIONS if o.owner == "traced")
"""Every traced option's name: Hyper's, then the package's rules' (each program holds its rule's)."""
# Keys that change shapes or code: swept as an outer loop of compiled programs.
SWEEP_STATIC = sweep_keys("static")
SWEEP_TRACED = sweep_keys("traced")  # vmapped inside one program
# The algo: rows of one program too (each row selects its surrogate), its values algo ids.
SWEEP_ALGO = "algo"


def static_values(static: Static) -> dict[str, Any]:
    """Every static option by name: Static's fields, then its env source's (``Static.env_options``),
    then its rule's (``Static.rule``)."""
    rule = {} if static.rule is None else dataclasses.asdict(static.rule)
    source = {} if static.env_options is None else dataclasses.asdict(static.env_options)
    return {**{f.name: getattr(static, f.name) for f in dataclasses.fields(Static)
               if f.name not in ("rule", "env_options")}, **source, **rule}


def available(group: str) -> list[str]:
    """YAML options of a config group (``env`` or ``algo``)."""
    path = os.path.join(CONF_DIR, group)
    return sorted(f[:-5] for f in os.listdir(path) if f.endswith(".yaml"))
