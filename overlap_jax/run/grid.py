"""Sweeps as given: ``sweep.<key>=[v1,...]`` overrides parsed into the grid's axes, and checked.

A sweep's keys are traced (vmapped as rows of one program: ``schema.SWEEP_TRACED`` and
``sweep.algo``) or static (an outer loop of programs: ``schema.SWEEP_STATIC``, trained by
``run/sweep.py``); ``parse_sweeps`` gives each kind as ((key, (v1, v2, ...)), ...) in
command-line order, the form ``Config.sweep`` / ``Config.static_sweep`` hold. ``check_traced_sweep``
checks every traced value against every algo of the program.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

from overlap_jax.core import surrogates
from overlap_jax.core.options import ConfigError, check_option, first_line, require
from overlap_jax.core.rules import registry
from overlap_jax.run.checks import validate
from overlap_jax.run.schema import SWEEP_ALGO, Config, all_options, available, sweep_keys


def parse_sweeps(items: Sequence[str]) -> tuple[tuple, tuple]:
    """``sweep.<key>=[v1,...]`` overrides -> (traced, static) tuples of (key, values)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import ChoiceSweep

    traced_keys, static_keys = sweep_keys("traced"), sweep_keys("static")
    allowed = (f"sweepable: {SWEEP_ALGO}, {', '.join(traced_keys)} (one program); "
               f"{', '.join(static_keys)} (one program each)")
    parser = OverridesParser.create()
    traced, static, seen = [], [], set()
    for o in items:
        key = o.partition("=")[0][len("sweep."):]
        require(key in traced_keys or key in static_keys or key == SWEEP_ALGO,
               f"sweep.{key} cannot be swept; {allowed}")
        require(key not in seen, f"sweep.{key} is given twice")
        seen.add(key)
        try:
            value = parser.parse_override(o).value()
        except Exception as e:
            raise ConfigError(f"cannot parse {o!r}: {first_line(e)}") from None
        if isinstance(value, ChoiceSweep):  # sweep.lr=1e-4,3e-4 (Hydra's multirun form)
            value = list(value.list)
        require(isinstance(value, list), f"sweep.{key} must be a list, e.g. sweep.{key}=[a,b], got {o.partition('=')[2]!r}")
        require(len(value) > 0, f"sweep.{key} is an empty list; give at least one value")
        require(len(set(map(repr, value))) == len(value), f"sweep.{key} repeats a value: {value}")
        if key == SWEEP_ALGO:
            for v in value:
                _check_algo_id(str(v))
            traced.append((key, tuple(str(v) for v in value)))
        elif key in traced_keys:
            for v in value:
                require(isinstance(v, (int, float)) and not isinstance(v, bool),
                       f"sweep.{key} values must be numbers, got {v!r}")
            traced.append((key, tuple(float(v) for v in value)))
        else:
            static.append((key, tuple(tuple(v) if isinstance(v, list) else v for v in value)))
    return tuple(traced), tuple(static)


def _check_algo_id(value: str) -> None:
    """``ConfigError`` unless ``value`` is an algo of ``conf/algo/`` (or, for a known one, why
    it is not implemented)."""
    if value in surrogates.NOT_IMPLEMENTED:
        raise ConfigError(f"algo={value}: {surrogates.NOT_IMPLEMENTED[value]}")
    require(value in available("algo"), f"unknown algo {value!r}; allowed: {', '.join(available('algo'))}")


def check_traced_sweep(cfg: Config) -> None:
    """Every swept value must be allowed, be an option of the program (its rule's included) and
    be valid with every algo of the program (e.g. clip_eps < 1 for bppo)."""
    per_algo = [(dataclasses.replace(cfg.static, algo=a), h) for a, h in cfg.algo_hyper] or [
        (cfg.static, cfg.hyper)]
    declared = {o.name: o for o in all_options() if o.owner == "traced"}
    for key, values in cfg.sweep:
        if key == SWEEP_ALGO:
            continue
        try:
            for v in values:
                check_option(declared[key], v)
            if key not in cfg.hyper.values():  # another rule's option
                rule = registry.RULES[declared[key].rule]
                raise ConfigError(f"{key} is an option of the update rule {rule.name!r} ({rule.title}), "
                                  f"which algo={cfg.static.algo} does not use")
            for static, hyper in per_algo:
                for v in values:
                    validate(dataclasses.replace(cfg, static=static, hyper=hyper.with_values(**{key: v}),
                                                 algo_hyper=()))
        except ConfigError as e:
            raise ConfigError(f"sweep.{key}: {e}") from None
