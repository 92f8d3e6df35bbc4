"""Command-line overrides checked before Hydra sees them, written back as text, and the
``--help`` listing of the options.

``check_override`` answers what Hydra would answer with multi-line messages (no ``=``, an unknown
key, a value it cannot parse, ...) with one ``ConfigError`` line naming the closest valid keys or
the quoting needed; ``override_value`` / ``override_text`` read and write one ``key=value`` word
by Hydra's rules, ``hydra_value`` writes a value as an override's; ``option_help`` lists every
option for ``python -m overlap_jax.train --help``.
"""

from __future__ import annotations

import difflib
import functools
import glob
import os
import re
from typing import Any, Sequence

import yaml

from overlap_jax.core.options import TYPE_NAMES, ConfigError, Option, first_line, require
from overlap_jax.run.schema import CONF_DIR, TRACED_NAMES, all_options

# Hydra is imported inside the functions that parse overrides: it takes about a second to
# import, which every importer of the configuration (report, checkpoint, the CLI's --help and its
# one-line errors) would pay without composing anything.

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
        return  # grid.parse_sweeps / compose.apply_algo_hyper check the key and the value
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


def hydra_value(v: Any) -> str:
    """``v`` written as a Hydra override value (``[64,64]``, ``true``, ``null``, ``3e-4``)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return "null"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(hydra_value(x) for x in v) + "]"
    return str(v)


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
