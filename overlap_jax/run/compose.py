"""Hydra composition of ``overlap_jax/conf``: the plain overrides sorted from the sweeps' and
with their group values resolved (``env=<source>:<id>``, ``env=CartPole-v1``), ``conf/config.yaml``
composed with them into a plain mapping, and the per-algo traced values of a multi-algo program
(``algo_hyper.<id>.<key>``) set in it.
"""

from __future__ import annotations

import copy
import functools
import math
import os
from typing import Sequence

from overlap_jax.core import surrogates
from overlap_jax.core.options import ConfigError, first_line, require
from overlap_jax.envs import ALIASES, SOURCES
from overlap_jax.run.overrides import GROUPS, check_override
from overlap_jax.run.schema import CONF_DIR, all_options, available

# Hydra is imported inside the functions that compose: it takes about a second to import, which
# every importer of the configuration would pay without composing anything.

NO_LAYOUT = "_default"  # conf/env/source/_default.yaml: config.yaml's defaults, unchanged


def _layout(source: str) -> str:
    """The YAML of ``source``'s default layout under conf/env/source/: its own, or ``NO_LAYOUT`` for
    a registered source without one (a plug-in source need not add a YAML)."""
    return source if os.path.exists(os.path.join(CONF_DIR, "env", "source", f"{source}.yaml")) else NO_LAYOUT


def split_overrides(overrides: Sequence[str]) -> tuple[tuple[str, ...], list[str], list[str]]:
    """``overrides`` checked (``check_override``) and sorted, each kind in its given order: the
    plain ones as Hydra composes them (``env=<source>:<id>`` as the source's layout and
    ``env.name``, an env's source or paper id as its YAML's name; an unknown group value is a
    ``ConfigError``), the ``sweep.*`` ones and the ``algo_hyper.*`` ones."""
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
    return tuple(checked), sweeps, per_algo


def apply_algo_hyper(d: dict, items: Sequence[str], algos: Sequence[str]) -> None:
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


def mapping(overrides: Sequence[str]) -> dict:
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
