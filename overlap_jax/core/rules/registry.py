"""The registered update rules, by name, and what is derived from their declarations.

A rule module registers its rule with one line, ``register(MyRule)``; ``overlap_jax.core.rules``
imports the package's rule modules. ``rule_of`` finds the rule of a program's algos (the table
rows' ``Surrogate.rule``), ``check_program`` is the checks that rule's capabilities imply
(``accepts_segments``), ``rule_options`` its declared options, and ``make_rule`` builds it for
the trainer.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Sequence

from overlap_jax.core import surrogates
from overlap_jax.core.options import HYPER_FIELDS, ConfigError, Option, Static, all_source_options, options
from overlap_jax.core.rules.base import Model, Rule

RULES: dict[str, type[Rule]] = {}
"""``Rule.name`` -> the rule class (``overlap_jax.core.rules.base``'s contract)."""


def register(rule: type[Rule]) -> type[Rule]:
    """Add ``rule`` to ``RULES`` under its ``name``, after checking its declarations: a name, a
    title, option classes whose fields are options of known types, and option names that are
    not the program's own, an env source's or another rule's (they share the YAML's top level)."""
    if not rule.name or not rule.title:
        raise TypeError(f"{rule.__name__}: a rule declares a name and a title")
    if rule.name in RULES and RULES[rule.name] is not rule:
        raise TypeError(f"{rule.__name__}: update rule {rule.name!r} is registered already "
                        f"({RULES[rule.name].__name__})")
    taken = set(HYPER_FIELDS) | {f.name for f in dataclasses.fields(Static)}
    taken |= {o.name for o in all_source_options()}  # the env sources' (env.num_levels, ...)
    taken |= {o.name for r in RULES.values() if r.name != rule.name for o in _declared(r)}
    clash = sorted({o.name for o in _declared(rule)} & taken)
    if clash:
        raise TypeError(f"{rule.__name__}: option names {clash} are taken by the program or another rule")
    RULES[rule.name] = rule
    return rule


def _declared(rule: type[Rule]) -> tuple[Option, ...]:
    return rule_options(rule, "static") + rule_options(rule, "traced")


@functools.lru_cache(maxsize=None)
def rule_options(rule: type[Rule], owner: str) -> tuple[Option, ...]:
    """The options ``rule`` declares, ``owner`` "static" (``static_options``) or "traced"
    (``traced_options``), in declaration order."""
    cls = rule.static_options if owner == "static" else rule.traced_options
    return () if cls is None else options(cls, owner, rule.name)


def all_options(owner: str) -> tuple[Option, ...]:
    """Every registered rule's ``owner`` options, in registration order."""
    return tuple(o for r in RULES.values() for o in rule_options(r, owner))


def rule_of(algo: str | Sequence[str]) -> type[Rule]:
    """The rule the table rows of ``algo`` name (one id, or the ids of a multi-algo program,
    which must share it); ``ConfigError`` (one line) for an unknown or mixed rule."""
    ids = surrogates.algo_ids(algo)
    names = sorted({surrogates.get(a).rule for a in ids})
    unknown = [n for n in names if n not in RULES]
    if unknown:
        raise ConfigError(f"algo={'+'.join(ids)}: unknown update rule {unknown[0]!r}; registered: "
                          f"{', '.join(RULES)}")
    if len(names) > 1:
        raise ConfigError(f"algo={'+'.join(ids)}: its algos use different update rules ("
                          + ", ".join(f"{n}: {RULES[n].title}" for n in names)
                          + ") and cannot be rows of one program; sweep them as separate runs")
    return RULES[names[0]]


def check_program(static: Static) -> type[Rule]:
    """``static``'s rule, after the checks its capabilities imply (``ConfigError``, one line)."""
    rule = rule_of(static.algo)
    if static.recompute_adv and not rule.accepts_segments:
        raise ConfigError(f"algo={static.algo}: its update rule, {rule.title}, does not take GAE "
                          "segments: recompute_adv=true (GAE per minibatch) does not apply; use "
                          "recompute_adv=false")
    return rule


def make_rule(model: Model) -> Rule:
    """The update rule of ``model``'s algos (all of a multi-algo program's share one)."""
    return check_program(model.static)(model)
