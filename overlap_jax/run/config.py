"""Configuration: a run's options, Hydra composition, validation and sweeps.

* ``Static`` and ``Hyper`` (``overlap_jax.core.options``) are the training program's options: what
  decides the compiled program, and its traced (vmappable) hyperparameters. The algo's update
  rule adds its own (``overlap_jax.core.rules``: ``Static.rule`` / ``Hyper.rule``).
* ``Config`` adds the seeds and the host-side options (run directory, checkpoints, loggers).

Every option is declared once with ``options.opt``: Static's and Hyper's in ``options``, a
rule's in its module, the host's here. Validation, ``from_dict``, ``to_dict``, the sweepable
keys and ``option_help`` (the CLI's key listing) are derived from those declarations (the
registered rules' read from ``rules.registry``); adding an option is its declaration plus its
line in ``conf/config.yaml``. Checks that relate several options (minibatches divides the
batch, ...) are the short list ``CROSS_CHECKS`` (the env source's ``check_config`` among them),
ending with the rule's own ``checks``. An env source's options (``Static.env_options``) are read
from the source's declarations (``core.options.source_options``) as a rule's are.

``load(["env=humanoid", "algo=bppo", "seeds=9"])`` composes ``conf/`` with Hydra (the same
overrides the CLI takes) and returns a validated ``Config``; every user error raises
``ConfigError`` with one line saying what is wrong and what is allowed.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import glob
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import yaml

from overlap_jax.core import cores, surrogates
from overlap_jax.envs import ALIASES, ENVS, SOURCES
from overlap_jax.core.networks import NATURE_MIN_SIZE, pooled_shape, torso_for
from overlap_jax.core.options import (AT_LEAST_1, HYPER_FIELDS, HYPER_OPTIONS, POSITIVE, REQUIRED,
                                 STATIC_OPTIONS, ConfigError, Hyper, Option, Range, Static, all_source_options,
                                 check_option, checked_env_info, convert_option, lookup, opt, options, put,
                                 read_options, require, source_options, TYPE_NAMES)
from overlap_jax.core.rules import registry


# Hydra is imported inside the functions that compose or parse overrides: it takes about a
# second to import, which every importer of this module (report, checkpoint, the CLI's --help
# and its one-line errors) would pay without composing anything.

# overlap_jax/conf, the package's own (this module is overlap_jax/run/config.py)
CONF_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "conf")
LOGGERS = ("csv", "tensorboard", "wandb")  # csv is always written; the others add to it


def _loggers(names: tuple[str, ...]) -> tuple[str, ...]:
    """csv and the names given, in ``LOGGERS`` order (unknown names last, for the check)."""
    return tuple(n for n in LOGGERS if n == "csv" or n in names) + tuple(n for n in names if n not in LOGGERS)



# ---- the run's options ---------------------------------------------------------------------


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
    overrides: tuple = ()  # the plain (non-sweep) overrides this config was composed from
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


# ---- validation ---------------------------------------------------------------------------


def _check_actions(cfg: Config) -> None:
    s = cfg.static
    require(not (surrogates.get(s.algo).continuous_only and checked_env_info(s.env).discrete),
           f"algo={s.algo} needs continuous actions (closed-form Gaussian W2), but env={s.env} is "
           f"discrete; continuous envs: {', '.join(k for k, v in ENVS.items() if not v.discrete)}")


INT32_MAX = 2**31 - 1  # the compiled program indexes a batch's steps and counts updates in int32


def _check_batch(cfg: Config) -> None:
    s = cfg.static
    require(s.batch_size <= INT32_MAX, f"num_envs*num_steps={s.num_envs}*{s.num_steps}={s.batch_size:,} steps "
           f"per batch is more than the compiled program's int32 indices reach ({INT32_MAX:,}); lower "
           "num_envs or num_steps")
    require(s.num_updates <= INT32_MAX, f"total_steps={s.total_steps} is {s.num_updates:,} updates of "
           f"{s.batch_size} steps, more than the program's int32 update counter reaches ({INT32_MAX:,}); "
           "lower total_steps or raise num_envs*num_steps")
    require(s.batch_size % s.minibatches == 0,
           f"minibatches={s.minibatches} does not divide the batch num_envs*num_steps="
           f"{s.num_envs}*{s.num_steps}={s.batch_size}")
    require(s.total_steps >= s.batch_size,
           f"total_steps={s.total_steps} is smaller than one batch ({s.batch_size} steps)")


def _check_segments(cfg: Config) -> None:
    s = cfg.static
    require(s.unroll_length == 0 or s.num_steps % s.unroll_length == 0,
           f"unroll_length must be 0 (whole rollout) or divide num_steps={s.num_steps}, got {s.unroll_length!r}")
    require(not s.recompute_adv or s.num_segments % s.minibatches == 0,
           f"recompute_adv=true shuffles whole GAE segments: minibatches={s.minibatches} must divide the "
           f"{s.num_segments} segments (num_envs*num_steps/unroll_length)")


def _check_core(cfg: Config) -> None:
    """A recurrent core trains on whole sequences of the rollout (docs/recurrent.md)."""
    s = cfg.static
    if not cores.recurrent(s.core):
        require(s.sequence_length == 0, f"sequence_length applies to recurrent cores (network.core=gru or "
               f"lstm); with network.core=none leave it 0, got {s.sequence_length}")
        return
    require(s.num_steps % s.sequence_steps == 0, f"sequence_length must be 0 (the whole rollout) or divide "
           f"num_steps={s.num_steps}, got {s.sequence_length}")
    require(s.num_sequences % s.minibatches == 0, f"network.core={s.core} trains on whole sequences: "
           f"minibatches={s.minibatches} must divide the {s.num_sequences} sequences "
           f"(num_envs*num_steps/sequence_length)")
    require(not s.recompute_adv, f"recompute_adv=true is not implemented for network.core={s.core} (GAE per "
           "minibatch would need the critic core's state after every segment); use recompute_adv=false")


def _check_entropy(cfg: Config) -> None:
    s = cfg.static
    require(s.entropy != "tanh_sample" or s.squash == "tanh",
           f"entropy=tanh_sample estimates the entropy of tanh-squashed actions: it needs "
           f"network.squash=tanh, got {s.squash!r}")


def _check_backend(cfg: Config) -> None:
    s, source = cfg.static, checked_env_info(cfg.static.env).source
    src = SOURCES[source]
    if src.host:
        require(s.env_backend is None, f"env.backend does not apply to {source} envs (stepped on the "
               f"host), got {s.env_backend!r}; leave it null")
        require(s.reset_mode in (None, "fresh"), f"env.reset_mode=cached needs envs whose states "
               f"the device holds; {source} envs are stepped on the host: use fresh or null")
    else:
        require(s.env_workers == 0, f"env.workers applies to host (gymnasium) envs; {s.env} is a "
               f"{source} env stepped inside XLA: leave it 0")
    if src.backends:
        require(s.env_backend in (None,) + tuple(src.backends),
               f"unknown {src.backend_what or source + ' backend'} {s.env_backend!r}; allowed: "
               f"{', '.join(src.backends)}")


def _check_source(cfg: Config) -> None:
    """Another source's options must be left null (as the YAML holds them: the program keeps only
    its env's source's), then the env's source's own checks (``Source.check_config``)."""
    s, info = cfg.static, checked_env_info(cfg.static.env)
    given = [o.yaml_key for o in all_source_options() if o.source != info.source
             and lookup(cfg.raw, o.yaml_key)[1] not in (None, o.default)]
    require(not given, f"{given[0] if given else ''} applies to "
           f"{next((o.source for o in all_source_options() if given and o.yaml_key == given[0]), '')} "
           f"envs; {s.env} is a {info.source} env: leave it null")
    try:
        SOURCES[info.source].check_config(info.env_id, s.env_options, workers=s.env_workers,
                                          episode_length=s.episode_length, backend=s.env_backend,
                                          reset_mode=s.reset_mode)
    except ValueError as e:
        raise ConfigError(first_line(e)) from None


def _check_observations(cfg: Config) -> None:
    """Image observations: a CNN torso that fits the frame; vector observations: no CNN. (Frames
    are never normalised: ``normalize_obs`` is about vectors, the trainer leaves frames alone.)"""
    s, info = cfg.static, checked_env_info(cfg.static.env)
    if not info.pixels:
        require(s.torso in (None, "mlp"), f"network.torso={s.torso} is a CNN for image observations; "
               f"{s.env} has vector observations: use mlp or null")
        require(s.frame_pool == 1, f"network.frame_pool pools image frames; {s.env} has vector "
               f"observations: leave it 1, got {s.frame_pool}")
        return
    side = "x".join(map(str, info.obs_shape[:2]))
    require(all(n % s.frame_pool == 0 for n in info.obs_shape[:2]),
           f"network.frame_pool must divide the frame's sides ({s.env}'s are {side}), got {s.frame_pool}")
    frame = pooled_shape(info.obs_shape, s.frame_pool)
    (h, w, _), torso = frame, torso_for(s.torso, frame)
    shown = side if s.frame_pool == 1 else f"{h}x{w} after network.frame_pool={s.frame_pool}"
    require(torso != "nature" or min(h, w) >= NATURE_MIN_SIZE,
           f"network.torso=nature needs frames of at least {NATURE_MIN_SIZE}x{NATURE_MIN_SIZE} (its 8x8/4, "
           f"4x4/2, 3x3/1 VALID convs); {s.env}'s are {shown}: use impala or small")
    require(torso != "small" or min(h, w) >= 3,
           f"network.torso=small needs frames of at least 3x3 (its 3x3 VALID conv); {s.env}'s are {shown}")
    require(torso != "impala" or min(h, w) >= 3,  # smaller, its first 3x3 conv sees padding around a pixel
           f"network.torso=impala needs frames of at least 3x3 (its 3x3 convs); {s.env}'s are {shown}: "
           "use a smaller network.frame_pool")


def _check_clip(cfg: Config) -> None:
    s, h = cfg.static, cfg.hyper
    require(surrogates.get(s.algo).base != "sqrt_clip" or h.clip_eps < 1,
           f"clip_eps must be < 1 for {s.algo} (it clips q = sqrt(r) to [1-eps, 1+eps]), got {h.clip_eps}")


def _check_beta(cfg: Config) -> None:
    require(cfg.hyper.beta_min <= cfg.hyper.beta_max,
            f"beta_min={cfg.hyper.beta_min} is larger than beta_max={cfg.hyper.beta_max}")


def _check_rule(cfg: Config) -> None:
    """What the algo's update rule implies (``registry.check_program``), then its own checks."""
    for check in registry.check_program(cfg.static).checks:
        check(cfg.static, cfg.hyper)


CROSS_CHECKS: tuple[Callable[[Config], None], ...] = (
    _check_actions, _check_batch, _check_segments, _check_core, _check_entropy, _check_backend, _check_source,
    _check_observations, _check_clip, _check_beta, _check_rule)
"""The checks that relate several options, run in this order after every option's own."""


def _known_algo(algo: str) -> bool:
    """Whether every id of ``algo`` is a table row (else the algo option's check says why)."""
    try:
        surrogates.algo_ids(algo)
    except ValueError:
        return False
    return True


def validate(cfg: Config) -> Config:
    """Raise ``ConfigError`` (one line) for any value a user can get wrong: each option's own
    declaration (Static's, Hyper's, the rule's, Config's), then ``CROSS_CHECKS`` (the rule's
    own checks last)."""
    s = cfg.static
    if len(s.algo_ids) > 1:  # a multi-algo program: valid when each algo's run would be
        hypers = dict(cfg.algo_hyper)
        require(len(set(s.algo_ids)) == len(s.algo_ids), f"algo={s.algo} repeats an algo")
        registry.rule_of(s.algo)  # one rule for every row
        require(set(hypers) == set(s.algo_ids),
               f"algo={s.algo} holds several algos, but algo_hyper gives values for {sorted(hypers)}")
        for a in s.algo_ids:
            validate(dataclasses.replace(cfg, static=dataclasses.replace(s, algo=a), hyper=hypers[a],
                                         algo_hyper=()))
        return cfg
    rule = registry.rule_of(s.algo) if _known_algo(s.algo) else None
    own = [(STATIC_OPTIONS, s), (HYPER_OPTIONS, cfg.hyper)]
    if s.env_options is not None:  # the env source's options (its env is valid: from_dict read them)
        own.append((source_options(SOURCES[checked_env_info(s.env).source]), s.env_options))
    if rule is not None:  # the rule's options as the config holds them (None: its defaults)
        own += [(registry.rule_options(rule, "static"), s.rule),
                (registry.rule_options(rule, "traced"), cfg.hyper.rule)]
    for opts, obj in own + [(HOST_OPTIONS, cfg)]:
        for o in opts if obj is not None else ():
            check_option(o, getattr(obj, o.name))
    for rule in CROSS_CHECKS:
        rule(cfg)
    return cfg


# ---- from a (Hydra) mapping ---------------------------------------------------------------


def _from_json_form(d: dict) -> dict:
    """``to_dict``'s form (config.json: ``static`` / ``hyper`` split by field name) as the YAML
    mapping ``from_dict`` reads."""
    flat: dict = {}
    for o in STATIC_OPTIONS + all_source_options() + registry.all_options("static"):
        if o.name in d["static"]:
            put(flat, o.yaml_key, d["static"][o.name])
    flat.update(d.get("hyper") or {})
    flat.update({o.name: d[o.name] for o in HOST_OPTIONS if o.name in d})
    flat["algo_hyper"] = d.get("algo_hyper") or {}
    return flat


def _rule_or_none(algo: str):
    """The rule of ``algo``, or None when the algo or its rule is not valid (``validate`` then
    says why, in one line)."""
    try:
        return registry.rule_of(algo)
    except ValueError:
        return None


def _rule_options(rule, owner: str, d: dict) -> Any:
    """An instance of ``rule``'s ``owner`` option class with its values in ``d`` (None for a
    rule without such options)."""
    cls = None if rule is None else (rule.static_options if owner == "static" else rule.traced_options)
    return None if cls is None else cls(**read_options(registry.rule_options(rule, owner), d))


def _check_other_rules(d: dict, rule) -> None:
    """The values ``d`` holds for the other rules' options must be allowed too (config.yaml sets
    them all; a program reads only its rule's)."""
    for o in registry.all_options("static") + registry.all_options("traced"):
        found, v = lookup(d, o.yaml_key)
        if found and (rule is None or o.rule != rule.name):
            check_option(o, convert_option(o, v))


def _check_other_sources(d: dict, env: str) -> None:
    """The values ``d`` holds for the other env sources' options must be allowed too (config.yaml
    sets them all; a program reads only its env's source's; ``_check_source`` then asks for null)."""
    source = checked_env_info(env).source
    for o in all_source_options():
        found, v = lookup(d, o.yaml_key)
        if found and o.source != source:
            check_option(o, convert_option(o, v))


def _env_options(env: str, d: dict) -> Any:
    """An instance of the options class of ``env``'s source with its values in ``d`` (None for a
    source without options)."""
    src = SOURCES[checked_env_info(env).source]
    return None if src.options is None else src.options(**read_options(source_options(src), d))


def from_dict(d: dict) -> Config:
    """Build and validate a Config from the resolved YAML mapping (see ``conf/config.yaml``),
    or from ``to_dict``'s form (config.json). The algo's update rule's options fill
    ``Static.rule`` and ``Hyper.rule``, the env's source's ``Static.env_options``."""
    d = _from_json_form(d) if isinstance(d.get("static"), dict) else dict(d)
    core = read_options(STATIC_OPTIONS, d)
    rule = _rule_or_none(core["algo"])
    static = Static(**core, rule=_rule_options(rule, "static", d), env_options=_env_options(core["env"], d))
    hyper = Hyper(**read_options(HYPER_OPTIONS, d), rule=_rule_options(rule, "traced", d))
    names = set(hyper.values())
    per_algo = d.get("algo_hyper") or {}
    require(isinstance(per_algo, dict), f"algo_hyper must be a mapping of algo: {{key: value}}, got {per_algo!r}")
    algo_hyper = tuple((str(a), hyper.with_values(**{k: float(v) for k, v in (vals or {}).items() if k in names}))
                       for a, vals in per_algo.items())
    cfg = Config(static=static, hyper=hyper, algo_hyper=algo_hyper, raw=d, **read_options(HOST_OPTIONS, d))
    _check_other_rules(d, rule)
    _check_other_sources(d, static.env)
    return validate(cfg)


# ---- sweeps -------------------------------------------------------------------------------


def hydra_value(v: Any) -> str:
    """``v`` written as a Hydra override value (``[64,64]``, ``true``, ``null``, ``3e-4``)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return "null"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(hydra_value(x) for x in v) + "]"
    return str(v)


def _parse_sweeps(items: Sequence[str]) -> tuple[tuple, tuple]:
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
    if value in surrogates.NOT_IMPLEMENTED:
        raise ConfigError(f"algo={value}: {surrogates.NOT_IMPLEMENTED[value]}")
    require(value in available("algo"), f"unknown algo {value!r}; allowed: {', '.join(available('algo'))}")


def _check_traced_sweep(cfg: Config) -> None:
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


def static_values(static: Static) -> dict[str, Any]:
    """Every static option by name: Static's fields, then its env source's (``Static.env_options``),
    then its rule's (``Static.rule``)."""
    rule = {} if static.rule is None else dataclasses.asdict(static.rule)
    source = {} if static.env_options is None else dataclasses.asdict(static.env_options)
    return {**{f.name: getattr(static, f.name) for f in dataclasses.fields(Static)
               if f.name not in ("rule", "env_options")}, **source, **rule}


def _static_differences(a: Static, b: Static) -> list[str]:
    """The static options (other than the algo) in which ``a`` and ``b`` differ."""
    va, vb = static_values(a), static_values(b)
    return [k for k in dict.fromkeys([*va, *vb]) if k != "algo" and va.get(k) != vb.get(k)]


def _algo_rows(per_algo: dict[str, dict], ids: Sequence[str]) -> dict:
    """The resolved mapping of a multi-algo program: ``d`` (composed with the first algo) with
    ``algo`` = the ids joined by ``+`` and ``algo_hyper`` = each algo's traced values, as
    ``per_algo[id]`` (composed with ``algo=<id>``) holds them. ``ConfigError`` (one line) if
    two algos' compositions differ in a static key: they cannot share a program."""
    registry.rule_of(ids)  # rows of one program share one rule (else the rules' options differ too)
    base = from_dict(per_algo[ids[0]])
    for a in ids[1:]:
        diff = _static_differences(base.static, from_dict(per_algo[a]).static)
        require(not diff, f"sweep.algo: algo={ids[0]} and algo={a} set different static keys "
               f"({', '.join(diff)}), so they cannot be rows of one program; train them as separate runs")
    out = dict(per_algo[ids[0]])
    out["algo"] = "+".join(ids)
    out["algo_hyper"] = {a: {k: per_algo[a][k] for k in TRACED_NAMES if k in per_algo[a]} for a in ids}
    return out


def unknown_saved_keys(d: dict) -> list[str]:
    """The keys of a run's config.yaml ``d`` that are no option (added by hand?): every leaf
    must be a key an override may set, a recorded sweep (``sweep.<key>``, checked by its
    parser), a static sweep's ``overrides`` list or ``algo_hyper.<algo>.<traced key>``."""
    known = set(known_keys()) | {"overrides"}
    traced = set(TRACED_NAMES)

    def allowed(k: str) -> bool:
        parts = k.split(".")
        return (k in known or parts[0] == "sweep"
                or (parts[0] == "algo_hyper" and len(parts) == 3 and parts[2] in traced))

    return [k for k in _leaves(d) if not allowed(k)]


def from_saved(d: dict, program: dict | None = None) -> Config:
    """The ``Config`` of a run directory's config.yaml ``d`` (``from_dict`` plus the sweeps it
    recorded under ``sweep``, the plain ``overrides`` of a static sweep, and ``program``: the
    static-sweep values this program stands for, from config.json). ``ConfigError`` if invalid."""
    saved = d.get("sweep") or {}
    require(isinstance(saved, dict), f"sweep must be a mapping of key: [values], got {saved!r}")
    traced, static = _parse_sweeps([f"sweep.{k}={hydra_value(v)}" for k, v in saved.items()])
    prog = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in (program or {}).items())
    overrides = tuple(str(o) for o in d.get("overrides") or ())
    cfg = dataclasses.replace(from_dict(d), sweep=traced, static_sweep=static, program=prog,
                              overrides=overrides)
    _check_traced_sweep(cfg)
    return cfg


def available(group: str) -> list[str]:
    """YAML options of a config group (``env`` or ``algo``)."""
    path = os.path.join(CONF_DIR, group)
    return sorted(f[:-5] for f in os.listdir(path) if f.endswith(".yaml"))


def first_line(e: BaseException) -> str:
    """An exception's message as one line (its first), or its type's name where it has none."""
    msg = str(e).strip() or type(e).__name__
    return msg.splitlines()[0]


# ---- command-line overrides, checked before Hydra sees them ------------------------------

GROUPS = ("env", "algo", "conventions")  # config groups: group=<yaml name>
_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")


def _leaves(d: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in d.items():
        if k != "defaults":
            out += _leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]
    return out


@functools.lru_cache(maxsize=1)
def known_keys() -> tuple[str, ...]:
    """Every key an override may set: the config groups, config.yaml's leaves (nested ones as
    ``network.policy_hidden``) and whatever a group's YAML sets."""
    keys = dict.fromkeys(GROUPS)
    for path in [os.path.join(CONF_DIR, "config.yaml")] + sorted(
            glob.glob(os.path.join(CONF_DIR, "*", "*.yaml"))):
        with open(path) as f:
            keys.update(dict.fromkeys(_leaves(yaml.safe_load(f) or {})))
    return tuple(keys)


def close_keys(key: str, keys: Sequence[str]) -> list[str]:
    """Up to three of ``keys`` that ``key`` was probably meant to be: close spellings of the
    whole key or of its last part (``policy_hidden`` -> ``network.policy_hidden``), or the key
    its words abbreviate (``learning_rate`` -> ``lr``)."""
    last: dict[str, str] = {}
    for k in keys:
        last.setdefault(k.rsplit(".", 1)[-1], k)
    out = difflib.get_close_matches(key, keys, n=3, cutoff=0.6)
    out += [last[m] for m in difflib.get_close_matches(key.rsplit(".", 1)[-1], list(last), n=3, cutoff=0.6)]
    initials = "".join(w[0] for w in re.split(r"[._]+", key) if w)
    out += [k for k in keys if len(initials) > 1 and k.rsplit(".", 1)[-1] == initials]
    return list(dict.fromkeys(out))[:3]


def check_override(o: str, previous: str | None = None) -> None:
    """``ConfigError`` (one line: what is wrong, what is allowed) for an override Hydra would
    answer with its own messages: no ``=``, no key, dashes, ``+``/``~``, an unknown key (with
    the closest valid keys), a mapping instead of a leaf, or a value it cannot parse. A word
    without ``=`` after ``previous`` (``run_dir=my run`` unquoted in the shell) or a value with
    spaces Hydra cannot parse gets the hint to quote it."""
    key, sep, value = o.partition("=")
    if o.startswith("-"):
        bare = o.lstrip("-")
        raise ConfigError(f"{o!r}: options are key=value without dashes, e.g. "
                          f"{bare if sep else bare + '=VALUE'}")
    glued = f"{previous} {o}" if previous and "=" in previous and not sep else None
    require(bool(sep), f"override {o!r} is not of the form key=value" + (
        f"; if it is part of the value before it, quote the whole override for the shell: "
        f"{_shell_quote(glued)}" if glued else ""))
    require(bool(key), f"override {o!r} has no key before '='; give key=value, e.g. lr=3e-4")
    require(key[0] not in "+~", f"{o!r}: '+' / '~' (add or delete a config key) are not supported; "
                               f"every option exists already, give it as {key.lstrip('+~')}=VALUE")
    if key.startswith(("sweep.", "algo_hyper.")):
        return  # _parse_sweeps / _apply_algo_hyper check the key and the value
    keys = known_keys()
    if key not in keys:
        inner = sorted(k for k in keys if k.startswith(key + "."))
        require(not inner, f"{key} is a group of keys ({', '.join(inner)}); set one of them, "
                          f"e.g. {inner[0] if inner else key}=VALUE")
        syntax = "" if _KEY.fullmatch(key) else " (keys are ASCII letters, digits, '_' and '.')"
        near = close_keys(key, keys) if not syntax else []
        hint = f" (did you mean {' or '.join(near)}?)" if near else ""
        raise ConfigError(f"unknown key {key!r}{syntax}{hint}; allowed keys: {', '.join(keys)}; "
                          "and sweep.<key>=[values]")
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        OverridesParser.create().parse_override(o)
    except Exception as e:  # Hydra's lexer/parser messages name no key and span lines
        spaced = " " in value.strip() and not any(q in value for q in "'\"")
        quote = (f"; a value with spaces or ( ) [ ] = , characters is quoted for Hydra too: "
                 f"{_shell_quote(key + '=' + _hydra_quote(value))}" if spaced else "")
        raise ConfigError(f"cannot parse the value of {o!r} ({first_line(e)}); a value is a number, "
                          f"true/false, null, a string or a list such as [64,64]{quote}") from None


def override_value(o: str) -> Any:
    """The value of override ``o`` as Hydra reads it (quotes removed: ``resume='my run (2)'``
    -> ``my run (2)``; ``null`` -> None), after ``check_override``'s checks (one-line
    ``ConfigError``): the rule every value follows, also those read outside Hydra's composition."""
    check_override(o)
    from hydra.core.override_parser.overrides_parser import OverridesParser

    return OverridesParser.create().parse_override(o).value()


def override_text(key: str, value: str) -> str:
    """``key=value`` as one shell word that ``override_value`` reads back as ``value``: quoted
    for Hydra where its grammar needs it (spaces, parentheses, ...), then for the shell where
    the shell would split or expand it (what a printed hint such as "resume with: ..." gives)."""
    o = f"{key}={value}"
    try:
        plain = override_value(o) == value
    except ConfigError:
        plain = False
    o = o if plain else f"{key}={_hydra_quote(value)}"
    return o if re.fullmatch(r"[A-Za-z0-9_./:=+,@%-]+", o) else _shell_quote(o)


def _hydra_quote(value: str) -> str:
    """``value`` as one quoted Hydra string."""
    return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"


def _shell_quote(text: str) -> str:
    """``text`` as one shell word (double quotes unless it holds one)."""
    import shlex

    return f'"{text}"' if '"' not in text and "$" not in text and "`" not in text else shlex.quote(text)


def check_unique(overrides: Sequence[str]) -> None:
    """``ConfigError`` if a key is given twice (Hydra would silently take the last one)."""
    seen: dict[str, str] = {}
    for o in overrides:
        key = o.partition("=")[0]
        require(key not in seen, f"{key} is given twice ({seen.get(key)!r} and {o!r}); give each key once")
        seen[key] = o


def load(overrides: Sequence[str] = ()) -> Config:
    """Compose ``conf/`` with Hydra-style ``key=value`` overrides and validate the result.
    ``sweep.algo=[a,b,...]`` composes each algo as ``algo=<id>`` would and makes them rows of
    one program (``Static.algo`` = ``a+b+...``, their traced values in ``Config.algo_hyper``)."""
    checked, sweeps, per_algo = [], [], []
    for i, o in enumerate(overrides):
        check_override(o, overrides[i - 1] if i else None)
        key, _, value = o.partition("=")
        if key.startswith("sweep."):
            sweeps.append(o)
            continue
        if key.startswith("algo_hyper."):
            per_algo.append(o)
            continue
        group = key
        if (group == "env" and value.startswith("source/")
                and value[len("source/"):] in tuple(SOURCES) + (NO_LAYOUT,) and any(x.partition("=")[0] == "env.name" for x in overrides)):
            # <source>:<id> as load() records it (Config.overrides): composed again by a static
            # sweep's programs (sweep.programs), so it is taken as it is
            checked.append(o)
            continue
        if group == "env" and ":" in value:
            # <source>:<id>: the source's default layout, with the id as env.name
            source = value.partition(":")[0]
            require(source in SOURCES, f"unknown env source {source!r} in {value!r}; sources: "
                                      f"{', '.join(SOURCES)}")
            require(not any(x.partition("=")[0] == "env.name" for x in overrides),
                   f"env={value} names the env; env.name cannot be given too")
            checked += [f"env=source/{_layout(source)}", f"env.name={value}"]
            continue
        if group in GROUPS and value not in available(group):
            if group == "env" and value in ALIASES:
                # a source or paper id (CartPole-v1, CheetahRun, ...) -> its YAML's short name
                o = f"{key}={ALIASES[value]}"
            elif group == "algo" and value in surrogates.NOT_IMPLEMENTED:
                raise ConfigError(f"algo={value}: {surrogates.NOT_IMPLEMENTED[value]}")
            elif group == "env":
                raise ConfigError(f"unknown env {value!r}; allowed: {', '.join(available(group))}, or "
                                  f"<source>:<id> with source one of {', '.join(SOURCES)} (e.g. gymnax:Pendulum-v1)")
            else:
                raise ConfigError(f"unknown {group} {value!r}; allowed: {', '.join(available(group))}")
        checked.append(o)
    overrides = plain = tuple(checked)
    traced, static = _parse_sweeps(sweeps)
    algos = dict(traced).get(SWEEP_ALGO)
    if algos is None:
        d = _compose(overrides)
    else:  # each algo composed as `algo=<id>` with the same overrides would be
        plain_algo = [o for o in overrides if o.partition("=")[0] == "algo"]
        if plain_algo:
            raise ConfigError(f"algo is given plainly ({plain_algo[0]}) and as sweep.algo; give one")
        d = _algo_rows({a: _compose(overrides + (f"algo={a}",)) for a in algos}, algos)
    _apply_algo_hyper(d, per_algo, algos or ())
    if traced or static:  # recorded in config.yaml as they were given
        d["sweep"] = {k: [list(x) if isinstance(x, tuple) else x for x in v] for k, v in traced + static}
    cfg = dataclasses.replace(from_dict(d), sweep=traced, static_sweep=static, overrides=plain)
    _check_traced_sweep(cfg)
    return cfg


NO_LAYOUT = "_default"  # conf/env/source/_default.yaml: config.yaml's defaults, unchanged


def _layout(source: str) -> str:
    """The YAML of ``source``'s default layout under conf/env/source/: its own, or ``NO_LAYOUT`` for
    a registered source without one (a plug-in source need not add a YAML)."""
    return source if os.path.exists(os.path.join(CONF_DIR, "env", "source", f"{source}.yaml")) else NO_LAYOUT


def _apply_algo_hyper(d: dict, items: Sequence[str], algos: Sequence[str]) -> None:
    """``algo_hyper.<id>.<key>=<number>`` overrides: one algo's traced value in a multi-algo
    program (``sweep.algo=[...]``), e.g. ``algo_hyper.btrpo.beta=2.0``; set in ``d``."""
    for o in items:
        key, _, value = o.partition("=")
        parts = key.split(".")
        names = [o.name for o in all_options() if o.owner == "traced"]
        require(len(parts) == 3 and parts[2] in names,
                f"{key}: expected algo_hyper.<algo>.<key> with key one of {', '.join(names)}")
        require(parts[1] in algos, f"{key}: algo {parts[1]!r} is not one of sweep.algo "
               f"({', '.join(algos) if algos else 'none given'})")
        try:
            v = float(value)
        except ValueError:
            raise ConfigError(f"{key} must be a number, got {value!r}") from None
        require(math.isfinite(v), f"{key} must be a finite number, got {value!r}")
        d["algo_hyper"][parts[1]][parts[2]] = v


def _compose(overrides: Sequence[str]) -> dict:
    """``conf/config.yaml`` composed with Hydra ``overrides``, resolved to a plain mapping (a
    fresh copy: callers edit it). Hydra's composition took 0.3-0.9 s a call on the 2-core
    machine, and a plan, a static sweep or a report composes the same overrides many times, so
    the results are kept per process, keyed by the overrides and by the YAML files' sizes and
    modification times (a YAML edited or added since is composed again)."""
    return copy.deepcopy(_composed(tuple(overrides), _conf_stamp()))


def _conf_stamp() -> tuple:
    """What identifies ``conf/``'s YAML files as they are now (names, sizes, mtimes)."""
    out = []
    for root, _, files in os.walk(CONF_DIR):
        for f in files:
            if f.endswith(".yaml"):
                st = os.stat(os.path.join(root, f))
                out.append((root, f, st.st_size, st.st_mtime_ns))
    return tuple(sorted(out))


@functools.lru_cache(maxsize=512)
def _composed(overrides: tuple[str, ...], stamp: tuple) -> dict:
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=CONF_DIR, version_base=None):
            dc = compose(config_name="config", overrides=list(overrides))
        return OmegaConf.to_container(dc, resolve=True)
    except Exception as e:  # Hydra/OmegaConf errors are multi-line; keep the first line
        raise ConfigError(first_line(e)) from None
    finally:
        GlobalHydra.instance().clear()




def _jsonable(v: Any) -> Any:
    return [_jsonable(x) for x in v] if isinstance(v, (tuple, list)) else v


def to_dict(cfg: Config) -> dict:
    """A JSON-able view of the resolved configuration (the run directory's config.json):
    ``static`` and ``hyper`` by field name, every host option, the sweeps and the YAML."""
    return {
        "static": {k: _jsonable(v) for k, v in static_values(cfg.static).items()},
        "hyper": {k: float(v) for k, v in cfg.hyper.values().items()},
        **{o.name: _jsonable(getattr(cfg, o.name)) for o in HOST_OPTIONS},
        "sweep": {k: list(v) for k, v in cfg.sweep},
        "static_sweep": {k: [_jsonable(x) for x in v] for k, v in cfg.static_sweep},
        "program": {k: _jsonable(v) for k, v in cfg.program},
        "algo_hyper": {a: {k: float(v) for k, v in h.values().items()} for a, h in cfg.algo_hyper},
        "yaml": cfg.raw,
    }


def _role(o: Option) -> str:
    return (o.owner + (f" ({o.rule} rule)" if o.rule else "") + (f" ({o.source} source)" if o.source else "")
            + (", sweepable" if o.sweep else ""))


def option_help(opts: Sequence[Option] | None = None) -> str:
    """One line per option (after a header): key, type, default, static / traced / host (and
    sweepable), allowed values, help; what ``python -m overlap_jax.train --help`` lists."""
    opts = all_options() if opts is None else opts
    rows = [("key", "type", "default", "kind", "allowed", "help")]
    # a key with its own sweep name is given by it (env=ant: the group, which brings env/ant.yaml)
    rows += [(o.sweep if isinstance(o.sweep, str) else o.yaml_key, TYPE_NAMES[o.kind] + (" | null" if o.nullable else ""), hydra_value(o.default),
              _role(o), o.allowed_text(), o.help) for o in opts]
    widths = [max(len(r[i]) for r in rows) for i in range(4)] + [min(40, max(len(r[4]) for r in rows))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[5] for r in rows)