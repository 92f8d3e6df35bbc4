"""A run's configuration: ``load`` (the CLI's overrides composed, parsed and validated), and a
``Config`` to and from its mappings (``from_dict``, ``to_dict``, ``from_saved``).

``load(["env=humanoid", "algo=bppo", "seeds=9"])`` composes ``conf/`` with Hydra (the same
overrides the CLI takes) and returns a validated ``Config``; every user error raises
``ConfigError`` with one line saying what is wrong and what is allowed.

Every option is declared once with ``options.opt``: Static's and Hyper's in ``core.options``, a
rule's in its module, an env source's in its module, the host's in ``schema``. Adding an option is
its declaration plus its line in ``conf/config.yaml``; the rest is derived. The configuration's
other modules, one job each (``docs/layout.md``):

* ``schema``: the ``Config`` type and the option tables (``OPTIONS``, ``SWEEP_STATIC``, ...);
* ``checks``: validation (each option's own declaration, then ``CROSS_CHECKS``);
* ``compose``: Hydra composition of ``conf/`` (group values resolved, ``algo_hyper``);
* ``grid``: sweeps' parsing (``sweep.<key>=[...]`` into traced and static axes);
* ``overrides``: an override checked before Hydra sees it, written back as text, ``option_help``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

from overlap_jax.core.options import (HYPER_OPTIONS, STATIC_OPTIONS, ConfigError, Hyper, Static,
                                      all_source_options, checked_env_info, put, read_options, require,
                                      source_options)
from overlap_jax.core.rules import registry
from overlap_jax.envs import SOURCES
from overlap_jax.run import compose
from overlap_jax.run.checks import check_other_rules, check_other_sources, validate
from overlap_jax.run.grid import check_traced_sweep, parse_sweeps
from overlap_jax.run.overrides import hydra_value
from overlap_jax.run.schema import HOST_OPTIONS, SWEEP_ALGO, TRACED_NAMES, Config, static_values

# the public API (README, docs, notebooks); Config and ConfigError are schema's and core.options'
__all__ = ["Config", "ConfigError", "from_dict", "from_saved", "load", "to_dict"]


def load(overrides: Sequence[str] = ()) -> Config:
    """Compose ``conf/`` with Hydra-style ``key=value`` overrides and validate the result.
    ``sweep.algo=[a,b,...]`` composes each algo as ``algo=<id>`` would and makes them rows of
    one program (``Static.algo`` = ``a+b+...``, their traced values in ``Config.algo_hyper``)."""
    plain, sweeps, per_algo = compose.split_overrides(overrides)
    traced, static = parse_sweeps(sweeps)
    algos = dict(traced).get(SWEEP_ALGO)
    if algos is None:
        d = compose.mapping(plain)
    else:  # each algo composed as `algo=<id>` with the same overrides would be
        plain_algo = [o for o in plain if o.partition("=")[0] == "algo"]
        if plain_algo:
            raise ConfigError(f"algo is given plainly ({plain_algo[0]}) and as sweep.algo; give one")
        d = _algo_rows({a: compose.mapping(plain + (f"algo={a}",)) for a in algos}, algos)
    compose.apply_algo_hyper(d, per_algo, algos or ())
    if traced or static:  # recorded in config.yaml as they were given
        d["sweep"] = {k: [list(x) if isinstance(x, tuple) else x for x in v] for k, v in traced + static}
    # algo_hyper.* overrides are kept with the plain ones: a static sweep composes its programs
    # from them again (sweep.programs)
    cfg = dataclasses.replace(from_dict(d), sweep=traced, static_sweep=static, overrides=plain + tuple(per_algo))
    check_traced_sweep(cfg)
    return cfg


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


# ---- a Config from a (Hydra) mapping, and back ----------------------------------------------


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
    check_other_rules(d, rule)
    check_other_sources(d, static.env)
    return validate(cfg)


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


def from_saved(d: dict, program: dict | None = None) -> Config:
    """The ``Config`` of a run directory's config.yaml ``d`` (``from_dict`` plus the sweeps it
    recorded under ``sweep``, the plain ``overrides`` of a static sweep, and ``program``: the
    static-sweep values this program stands for, from config.json). ``ConfigError`` if invalid."""
    saved = d.get("sweep") or {}
    require(isinstance(saved, dict), f"sweep must be a mapping of key: [values], got {saved!r}")
    traced, static = parse_sweeps([f"sweep.{k}={hydra_value(v)}" for k, v in saved.items()])
    prog = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in (program or {}).items())
    overrides = tuple(str(o) for o in d.get("overrides") or ())
    cfg = dataclasses.replace(from_dict(d), sweep=traced, static_sweep=static, program=prog,
                              overrides=overrides)
    check_traced_sweep(cfg)
    return cfg
