"""The env-source contract and its registry: a source is a plug-in, as an update rule is.

A source module (``envs/gymnax.py``, ``envs/procgen.py``, ...) defines a ``Source`` subclass and
registers one instance of it with one line at its bottom, ``register(MySource())``;
``overlap_jax.envs`` imports the package's source modules. Envs are then named
``<source>:<id>`` (``resolve``, ``env_info``, ``check_available`` and ``make_vec_env`` in
``overlap_jax.envs`` look the source up in ``SOURCES``; none of them names a source).

A source module imports its package (gymnax, brax, procgen, ...) inside the methods that need it,
never at its top: importing ``overlap_jax`` must not import any env package.

A source may declare its own options (``Source.options``: a frozen dataclass whose fields are made
by ``option``), YAML keys such as ``env.num_levels``: the configuration reads them from the YAML
into ``Static.env_options`` (an instance of that class), checks their values, lists them in
``--help`` and refuses them (when set) for another source's env. This module cannot import the
core's ``opt`` (``envs/`` imports nothing above it), so ``option`` records the declaration as
plain metadata and ``Bounds`` stands for the core's ``Range``; ``core/options.py`` reads both.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

from overlap_jax.envs.base import Env, VecEnv


class Bounds(NamedTuple):
    """A numeric option's allowed interval (``core.options.Range``'s fields): [lo, hi], an open end
    excluding it, None unbounded."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False


def option(default: Any, help: str, *, key: str, allowed: Any = None, sweep: bool = True,
           hint: str = "") -> Any:
    """A dataclass field declaring one of a source's options: ``default`` (None: the source's own
    default, what a config without the key gets), one-line ``help``, the YAML ``key``
    (``env.<name>``), the ``allowed`` values (a tuple of choices or ``Bounds``), ``sweep``
    (sweepable, one program per value) and a ``hint`` said after the allowed values."""
    return dataclasses.field(default=default, metadata={"source_option": dict(
        help=help, key=key, allowed=allowed, sweep=sweep, hint=hint)})


class Source:
    """One env source. Subclasses set ``name`` and ``what`` and override what applies."""

    name: str = ""
    what: str = ""  # one line, for --help and errors
    host: bool = False  # stepped on the host through the bridge (envs/host.py), not inside XLA
    port: str = ""  # figures' label for a port of another suite's envs ("Brax MJX"); "": none
    options: type | None = None  # a frozen dataclass of ``option`` fields, or None
    backends: tuple[str, ...] = ()  # the values env.backend allows (); none: it must stay null
    backend_what: str = ""  # what env.backend selects here ("brax backend")

    def ids(self) -> list[str]:
        """Every id this source offers here (imports its package; ImportError if it is missing)."""
        raise NotImplementedError

    def supported(self, env_id: str) -> None:
        """ValueError (one line) for an id the source offers that cannot train; else nothing."""

    def spaces(self, env_id: str) -> tuple[bool, tuple[int, ...]]:
        """(discrete actions, the frame shape (H, W, C), or () for vector observations)."""
        return False, ()

    def check(self, env_id: str) -> None:
        """ValueError (one line) unless ``env_id``'s envs can be made here (a missing optional
        package named)."""

    def check_config(self, env_id: str, options: Any, *, workers: int, episode_length: int | None,
                     backend: str | None, reset_mode: str | None) -> None:
        """ValueError (one line) for env settings that do not apply to ``env_id`` (``options``: an
        instance of ``self.options``, or None)."""

    def label(self, env_id: str) -> str:
        """What ran, for figures and tables."""
        return f"{env_id} ({self.port})" if self.port else env_id

    def make_env(self, env_id: str, *, name: str, backend: str | None,
                 episode_length: int | None) -> Env:
        """The single-env JAX adapter (JAX sources only)."""
        raise ValueError(f"env {name} is a {self.name} env, stepped on the host: use make_vec_env")

    def make_vec(self, env_id: str, num_envs: int, *, name: str, backend: str | None = None,
                 episode_length: int | None = None, reset_mode: str | None = None, workers: int = 0,
                 options: Any = None) -> Any:
        """The batched env of ``num_envs`` envs per row: ``VecEnv`` over ``make_env`` for a JAX
        source; a host source returns its ``HostVecEnv``."""
        env = self.make_env(env_id, name=name, backend=backend, episode_length=episode_length)
        return VecEnv(env, num_envs, reset_mode, episode_length)


SOURCES: dict[str, Source] = {}
"""``Source.name`` -> the registered source, in registration order."""


def register(source: Source) -> Source:
    """Add ``source`` to ``SOURCES`` under its name, after checking it declares a name (no ``:``)
    and a ``what``, and that its options (if any) are ``option`` fields."""
    if not source.name or ":" in source.name or not source.what:
        raise TypeError(f"{type(source).__name__}: a source declares a name (without ':') and a what")
    if source.name in SOURCES and type(SOURCES[source.name]) is not type(source):
        raise TypeError(f"{type(source).__name__}: env source {source.name!r} is registered already")
    if source.options is not None:
        bad = [f.name for f in dataclasses.fields(source.options) if "source_option" not in f.metadata]
        if bad:
            raise TypeError(f"{type(source).__name__}: options {bad} are not declared with option()")
    SOURCES[source.name] = source
    return source


def unregister(name: str) -> None:
    """Remove the source ``name`` (a test's own source, after the test)."""
    SOURCES.pop(name, None)
