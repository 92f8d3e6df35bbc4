"""Configuration: the static/traced split, Hydra composition and validation.

* ``Static`` (frozen, hashable) decides code and shapes: env, algo, batch layout, networks,
  number of updates. Changing it means a new compiled program.
* ``Hyper`` (a pytree of float scalars) holds everything that does not change shapes: lr,
  clip_eps, beta, entropy/value coefficients, gamma, lambda, ... It is an argument of the
  compiled program, so seeds and hyperparameter grids can be vmapped over it.
* ``Config`` adds the seeds and the host-side options (run directory, checkpoints, loggers).

Every option is declared once, as a field of one of these classes made by ``opt``: its type
(the annotation), default, allowed values (a choice set, a ``Range`` or a check function),
YAML key, whether it is sweepable, the value an older config.yaml without the key gets, and a
one-line help. Validation, ``from_dict``, ``to_dict``, ``SWEEP_STATIC`` / ``SWEEP_TRACED`` and
``option_help`` (the CLI's key listing) are derived from those declarations; adding an option
is its declaration plus its line in ``conf/config.yaml``. Checks that relate several options
(minibatches divides the batch, ...) are the short list ``CROSS_CHECKS``.

``load(["env=humanoid", "algo=bppo", "seeds=9"])`` composes ``conf/`` with Hydra (the same
overrides the CLI takes) and returns a validated ``Config``; every user error raises
``ConfigError`` with one line saying what is wrong and what is allowed.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import glob
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import jax.numpy as jnp
import yaml
from flax import struct

from overlap_jax import surrogates
from overlap_jax.envs import ALIASES, ENVS, SOURCES, check_available, env_info, resolve
from overlap_jax.envs.brax import BACKENDS
from overlap_jax.envs.playground import IMPLS
from overlap_jax.networks import ACTIVATIONS, ENTROPY_ESTIMATES, INITS

# Hydra is imported inside the functions that compose or parse overrides: it takes about a
# second to import, which every importer of this module (report, checkpoint, the CLI's --help
# and its one-line errors) would pay without composing anything.

CONF_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "conf")
LOGGERS = ("csv", "tensorboard", "wandb")  # csv is always written; the others add to it


class ConfigError(ValueError):
    """A user-caused configuration error; its message is one line."""


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


@dataclass(frozen=True)
class Range:
    """The values a numeric option allows: a finite number in [lo, hi] (an open end excludes
    it; None: unbounded). inf and nan are never allowed."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def text(self) -> str:
        if self.lo is not None and self.hi is not None:
            return (f"in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}"
                    f"{')' if self.hi_open else ']'}")
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {self.lo:g}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {self.hi:g}"
        return "of any sign"

    def contains(self, x: float) -> bool:
        return ((self.lo is None or (x > self.lo if self.lo_open else x >= self.lo))
                and (self.hi is None or (x < self.hi if self.hi_open else x <= self.hi)))

    def check(self, name: str, v: Any, alternative: str = "") -> None:
        """``ConfigError`` (one line, with the allowed range, then ``alternative`` such as
        " or null") unless ``v`` is allowed."""
        x = float(v)
        if not math.isfinite(x):
            raise ConfigError(f"{name} must be a finite number {self.text()}{alternative}, got {v}")
        if not self.contains(x):
            raise ConfigError(f"{name} must be {self.text()}{alternative}, got {v}")


POSITIVE, NON_NEGATIVE, AT_LEAST_1 = Range(0, lo_open=True), Range(0), Range(1)

# ---- option declarations ------------------------------------------------------------------


class _Marker:
    def __init__(self, name: str):
        self.name = name

    def __repr__(self) -> str:
        return self.name


REQUIRED = _Marker("REQUIRED")  # compat: a config.yaml without the key is incomplete
DEFAULT = _Marker("DEFAULT")  # compat: a config.yaml without the key gets the default
# the annotation of an option's field -> its kind (Hyper's fields are Any: arrays when vmapped)
_KINDS = {"int": "int", "float": "float", "Any": "float", "bool": "bool", "str": "str",
          "tuple[int, ...]": "ints", "tuple[str, ...]": "names"}
_KIND_TEXT = {"int": "an integer", "float": "a number", "bool": "true or false", "str": "a string",
              "ints": "a list of positive integers", "names": "a name or a list of names"}
_TYPE_NAMES = {"int": "int", "float": "float", "bool": "bool", "str": "str", "ints": "list[int]",
               "names": "list[str]"}


@dataclass(frozen=True)
class Option:
    """One option, declared by ``opt`` as a field's metadata; ``options(cls)`` fills in the
    field's name, kind (from its annotation; ``| None``: null allowed), default and owner."""

    help: str
    allowed: Any = None  # a tuple of choices, a Range or check(key, value) raising ConfigError
    key: str | None = None  # the YAML key (``network.init``); None: the field's name
    sweep: bool | str = False  # sweepable (static: a program each; traced: vmapped); a str: its sweep key
    compat: Any = DEFAULT  # the value of a config.yaml written before the key existed, or REQUIRED
    hint: str = ""  # said in parentheses after the allowed values ("0: no evaluation")
    error: str | None = None  # message for a value not allowed: {key}, {v!r}, {allowed}
    parse: Callable[[Any], Any] | None = None  # from_dict: applied to the converted value
    name: str = ""
    kind: str = ""
    nullable: bool = False
    default: Any = None
    owner: str = ""  # "static" (Static), "traced" (Hyper) or "host" (Config)

    @property
    def yaml_key(self) -> str:
        return self.key or self.name

    @property
    def sweep_key(self) -> str | None:
        return (self.sweep if isinstance(self.sweep, str) else self.yaml_key) if self.sweep else None

    def allowed_text(self) -> str:
        """What the option allows, as errors and ``option_help`` say it."""
        a, null = self.allowed, " or null" if self.nullable else ""
        hint = f" ({self.hint})" if self.hint else ""
        if isinstance(a, Range):
            if self.kind == "int":
                text = "a positive integer" if a == AT_LEAST_1 else f"an integer {a.text()}"
            else:
                text = f"a number {a.text()}"
        elif isinstance(a, tuple) and self.kind == "names":
            text = f"one of {', '.join(a)} or a list of them (e.g. [{a[0]},{a[-1]}])"
        elif isinstance(a, tuple):
            text = f"one of {', '.join(a)}"
        elif callable(a):
            text = (a.__doc__ or a.__name__).strip().splitlines()[0].rstrip(".")
        else:
            text = _KIND_TEXT[self.kind]
        return text + hint + null


def opt(default: Any, help: str, **declared: Any) -> Any:
    """A dataclass field declaring an option: ``default``, one-line ``help`` and the keywords
    of ``Option`` (``allowed``, ``key``, ``sweep``, ``compat``, ``hint``, ``error``, ``parse``)."""
    return field(default=default, metadata={"option": Option(help=help, **declared)})


def options(cls: type, owner: str) -> tuple[Option, ...]:
    """The options ``cls`` declares (fields made by ``opt``), in declaration order."""
    out = []
    for f in dataclasses.fields(cls):
        o = f.metadata.get("option")
        if o is None:
            continue
        t = str(f.type)
        base = t[:-len(" | None")] if t.endswith(" | None") else t
        if base not in _KINDS:
            raise TypeError(f"{cls.__name__}.{f.name}: an option's type is one of {', '.join(_KINDS)}")
        out.append(dataclasses.replace(o, name=f.name, kind=_KINDS[base], nullable=base != t,
                                       default=f.default, owner=owner))
    return tuple(out)


def _not_allowed(o: Option, v: Any) -> ConfigError:
    a = o.allowed
    if o.error:
        allowed = ", ".join(a) if isinstance(a, tuple) else o.allowed_text()
        return ConfigError(o.error.format(key=o.yaml_key, v=v, allowed=allowed))
    return ConfigError(f"{o.yaml_key} must be {o.allowed_text()}, got {v!r}")


def check_option(o: Option, v: Any) -> None:
    """``ConfigError`` (one line: the key, what it allows, the value) unless ``v`` is of the
    option's kind and allowed."""
    if v is None and o.nullable:
        return
    k, a = o.kind, o.allowed
    if k == "float":
        try:
            float(v)
        except (TypeError, ValueError):
            raise ConfigError(f"{o.yaml_key} must be a number, got {v!r}") from None
    ok = {"int": lambda: isinstance(v, int) and not isinstance(v, bool),
          "float": lambda: not isinstance(v, (bool, str)),
          "bool": lambda: isinstance(v, bool), "str": lambda: isinstance(v, str),
          "ints": lambda: isinstance(v, tuple) and all(
              isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in v),
          "names": lambda: isinstance(v, tuple) and all(isinstance(x, str) for x in v)}[k]()
    if not ok:
        raise ConfigError(f"{o.yaml_key} must be {o.allowed_text()}, got {v!r}")
    if isinstance(a, Range) and k == "float":
        a.check(o.yaml_key, v, " or null" if o.nullable else "")
    elif isinstance(a, Range) and not a.contains(v):
        raise _not_allowed(o, v)
    elif isinstance(a, tuple):
        bad = [x for x in (v if k == "names" else (v,)) if x not in a]
        if bad:
            raise _not_allowed(o, bad[0])
    elif callable(a):
        a(o.yaml_key, v)


def convert_option(o: Option, v: Any) -> Any:
    """A value read from YAML as the option's kind (``check_option`` then says if it is
    allowed); ``ConfigError`` (one line) when it is not of that kind at all."""
    key, k = o.yaml_key, o.kind
    if v is None and o.nullable:
        return None
    if k == "int" and not (isinstance(v, (int, float)) and not isinstance(v, bool)
                           and math.isfinite(v) and int(v) == v):
        raise ConfigError(f"{key} must be an integer, got {v!r}")
    if k == "float" and (isinstance(v, bool) or not isinstance(v, (int, float))):
        raise ConfigError(f"{key} must be a number, got {v!r}")
    if k == "bool" and not isinstance(v, bool):
        raise ConfigError(f"{key} must be true or false, got {v!r}")
    if k == "str" and (isinstance(v, bool) or not isinstance(v, (str, int, float))):
        raise ConfigError(f"{key} must be a string, got {v!r}")
    if k == "ints":
        try:
            _check(isinstance(v, (list, tuple)), "not a list")
            v = tuple(int(x) for x in v)
        except (ConfigError, TypeError, ValueError):
            raise ConfigError(f"{key} must be a list of positive integers, got {v!r}") from None
    if k == "names":
        _check(isinstance(v, (str, list, tuple)) and not isinstance(v, bool),
               f"{key} must be {o.allowed_text()}, got {v!r}")
        v = (v,) if isinstance(v, str) else tuple(str(x) for x in v)
    v = {"int": int, "float": float, "str": str}.get(k, lambda x: x)(v)
    return o.parse(v) if o.parse else v


def _check_algo(key: str, value: str) -> None:
    """an algo id of conf/algo/ (ids joined by + in a multi-algo program)."""
    try:
        surrogates.get(value)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _resolve_env(name: str) -> str:
    try:
        return resolve(name)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _check_env(key: str, value: str) -> None:
    """a named env (conf/env/<name>.yaml) or <source>:<id> of an installed source."""
    name = _resolve_env(value)
    _env_info(name)
    try:
        check_available(name)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _env_info(name: str):
    """``envs.env_info`` with its errors (a missing optional package, an unsupported space) as
    one-line ``ConfigError``s."""
    try:
        return env_info(name)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _loggers(names: tuple[str, ...]) -> tuple[str, ...]:
    """csv and the names given, in ``LOGGERS`` order (unknown names last, for the check)."""
    return tuple(n for n in LOGGERS if n == "csv" or n in names) + tuple(n for n in names if n not in LOGGERS)


# ---- the options --------------------------------------------------------------------------


@dataclass(frozen=True)
class Static:
    """Trace-time configuration: decides the compiled program."""

    env: str = opt("cartpole", "environment: a named env (conf/env/<name>.yaml; its source id such as "
                   "CartPole-v1 too) or <source>:<id>, source one of " + ", ".join(SOURCES),
                   key="env.name", sweep="env", allowed=_check_env, parse=_resolve_env)
    # an ALGOS id; ids joined by "+" for a multi-algo program (sweep.algo), whose rows each
    # select theirs by Hyper.algo_index
    algo: str = opt("bppo", "surrogate objective (conf/algo/<name>.yaml); swept by sweep.algo",
                    allowed=_check_algo, compat=REQUIRED)
    env_backend: str | None = opt(None, "brax backend mjx|generalized|positional|spring or playground "
                                  "impl jax|warp; null: the source's default", key="env.backend", sweep=True)
    episode_length: int | None = opt(None, "time limit (truncation); null: the env's own",
                                     key="env.episode_length", sweep=True, allowed=AT_LEAST_1,
                                     hint="steps per episode")
    reset_mode: str | None = opt(None, "fresh|cached episode resets; null: the source's default",
                                 key="env.reset_mode", sweep=True, allowed=("fresh", "cached"))
    env_workers: int = opt(0, "host (gymnasium) envs: worker processes that step them; 0: this process",
                           key="env.workers", allowed=Range(0), hint="0 or more")
    num_envs: int = opt(4, "parallel envs per seed", sweep=True, allowed=AT_LEAST_1, compat=REQUIRED)
    num_steps: int = opt(128, "rollout length T per env per update", sweep=True, allowed=AT_LEAST_1,
                         compat=REQUIRED)
    epochs: int = opt(4, "SGD passes over each batch", sweep=True, allowed=AT_LEAST_1, compat=REQUIRED)
    minibatches: int = opt(4, "minibatches per epoch (divides num_envs*num_steps)", sweep=True,
                           allowed=AT_LEAST_1, compat=REQUIRED)
    total_steps: int = opt(500_000, "env steps per seed (at least one batch)", sweep=True,
                           allowed=AT_LEAST_1, compat=REQUIRED)
    policy_hidden: tuple[int, ...] = opt((64, 64), "policy MLP hidden sizes", key="network.policy_hidden",
                                         sweep=True, compat=REQUIRED)
    value_hidden: tuple[int, ...] = opt((64, 64), "value MLP hidden sizes", key="network.value_hidden",
                                        sweep=True, compat=REQUIRED)
    activation: str = opt("tanh", "hidden-layer activation", key="network.activation", sweep=True,
                          allowed=tuple(ACTIVATIONS), compat=REQUIRED,
                          error="unknown activation {v!r}; allowed: {allowed}")
    std_type: str = opt("param", "param: state-independent log-std; state: softplus head",
                        key="network.std_type", sweep=True, allowed=("param", "state"), compat=REQUIRED)
    init_std: float = opt(1.0, "initial action std (continuous actions)", key="network.init_std",
                          sweep=True, allowed=POSITIVE, compat=REQUIRED)
    squash: str = opt("clip", "continuous actions: tanh (pre-squash sample stored) | clip",
                      key="network.squash", sweep=True, allowed=("tanh", "clip"), compat=REQUIRED)
    init: str = opt("orthogonal", "network weights: orthogonal | lecun_uniform (every layer, as brax)",
                    key="network.init", sweep=True, allowed=INITS)
    normalize_obs: bool = opt(True, "running mean/std observation normalisation", sweep=True,
                              compat=REQUIRED)
    # "after": the update trains on the rollout's normalisation; "before": the statistics
    # absorb the batch first and the update re-normalises it (brax)
    obs_norm_update: str = opt("after", "after: train on the rollout's normalisation | before: absorb "
                               "the batch first (brax)", sweep=True, allowed=("after", "before"),
                               error="{key} must be 'after' or 'before', got {v!r}")
    unroll_length: int = opt(0, "GAE segment length (0: the whole rollout; brax: 10)", sweep=True,
                             allowed=Range(0), hint="0: the whole rollout")
    recompute_adv: bool = opt(False, "GAE again in every minibatch with the current critic over whole "
                              "segments (brax)", sweep=True)
    # "gaussian": exact, of the pre-squash Gaussian; "tanh_sample": of tanh(u), one sample (brax)
    # "bootstrap": a truncated episode's return continues as V(final obs); "terminate": it ends
    # there, as if terminated (what PureJaxRL / gymnax's single done flag does)
    truncation: str = opt("bootstrap", "truncated episodes in GAE: bootstrap from V(final obs) | "
                          "terminate (as a termination: PureJaxRL)", sweep=True,
                          allowed=("bootstrap", "terminate"))
    entropy: str = opt("gaussian", "entropy bonus: gaussian (exact, pre-squash) | tanh_sample (of "
                       "tanh(u), one sample: brax)", sweep=True, allowed=ENTROPY_ESTIMATES)
    anneal_lr: bool = opt(True, "linear decay of lr to 0 over the run", sweep=True, compat=REQUIRED)
    adaptive_beta: bool = opt(False, "double / halve beta when the penalty leaves [target/1.5, "
                              "1.5 target]", sweep=True, compat=REQUIRED)
    cg_iters: int = opt(10, "trpo / btrpo_natural: conjugate-gradient iterations of the natural step",
                        sweep=True, allowed=AT_LEAST_1)
    line_search_steps: int = opt(10, "trpo / btrpo_natural: step sizes the line search tries (the full "
                                 "step, then halved each time) before it keeps the old policy",
                                 sweep=True, allowed=AT_LEAST_1)
    eval_every: int | None = opt(None, "updates between evaluations; null: about 10 per run; 0: none",
                                 allowed=Range(0), hint="0: no evaluation")
    eval_episodes: int = opt(10, "evaluation episodes per seed and policy mode (deterministic, "
                             "stochastic)", allowed=AT_LEAST_1, compat=REQUIRED)

    @property
    def algo_ids(self) -> tuple[str, ...]:
        """The surrogates of the program: one id, or the rows' ids of a multi-algo program."""
        return tuple(self.algo.split("+"))

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.minibatches

    @property
    def segment_length(self) -> int:
        """Steps per GAE segment (``unroll_length``, or the whole rollout)."""
        return self.unroll_length or self.num_steps

    @property
    def num_segments(self) -> int:
        return self.batch_size // self.segment_length

    @property
    def num_updates(self) -> int:
        return max(1, self.total_steps // self.batch_size)

    @property
    def eval_interval(self) -> int:
        """Updates between evaluations (0: never). The last update is always evaluated."""
        if self.eval_every is None:
            return max(1, self.num_updates // 10)
        return self.eval_every


@struct.dataclass
class Hyper:
    """Traced hyperparameters (float32 scalars, or a leading axis when vmapped)."""

    lr: Any = opt(2.5e-4, "Adam learning rate (annealed to 0 with anneal_lr)", sweep=True, allowed=POSITIVE)
    clip_eps: Any = opt(0.2, "clip range eps (ratio, or q = sqrt(r) for bppo: then < 1)", sweep=True,
                        allowed=POSITIVE)
    beta: Any = opt(0.0, "penalty / trust-region coefficient", sweep=True, allowed=NON_NEGATIVE)
    beta_target: Any = opt(0.01, "target penalty value for adaptive_beta", sweep=True, allowed=POSITIVE)
    beta_min: Any = opt(1e-6, "adaptive_beta: the smallest beta", sweep=True, allowed=POSITIVE)
    beta_max: Any = opt(1e6, "adaptive_beta: the largest beta", sweep=True, allowed=POSITIVE)
    max_kl: Any = opt(0.01, "trpo: trust region, mean KL(old || new) after the step", sweep=True,
                      allowed=POSITIVE)
    max_h2: Any = opt(0.0025, "btrpo_natural: trust region, squared Hellinger distance H^2 = 1 - BC "
                      "after the step (H^2 ~ KL / 4 locally; H^2 < 1 always)", sweep=True,
                      allowed=Range(0, 1, lo_open=True, hi_open=True))
    cg_damping: Any = opt(0.1, "trpo / btrpo_natural: damping added to the Fisher in conjugate gradient",
                          sweep=True, allowed=NON_NEGATIVE)
    ent_coef: Any = opt(0.0, "entropy bonus coefficient", sweep=True, allowed=NON_NEGATIVE)
    vf_coef: Any = opt(0.5, "value loss coefficient", sweep=True, allowed=NON_NEGATIVE)
    vf_clip: Any = opt(0.0, "value clipping: the larger of the squared errors of V and of the rollout's "
                       "value moved by at most vf_clip (PureJaxRL, CleanRL); 0: off", sweep=True,
                       allowed=NON_NEGATIVE)
    gamma: Any = opt(0.99, "discount", sweep=True, allowed=Range(0, 1, lo_open=True))
    gae_lambda: Any = opt(0.95, "GAE lambda", sweep=True, allowed=Range(0, 1))
    max_grad_norm: Any = opt(0.5, "global gradient-norm clip", sweep=True, allowed=POSITIVE)
    reward_scale: Any = opt(1.0, "rewards are multiplied by this", sweep=True, allowed=POSITIVE)
    adam_eps: Any = opt(1e-5, "Adam epsilon", sweep=True, allowed=POSITIVE)
    # which of Static.algo_ids the row trains (int32): set per row by sweep.algo, 0 otherwise;
    # not an option (not in HYPER_FIELDS, not sweepable by name)
    algo_index: Any = 0

    def as_arrays(self) -> "Hyper":
        """The same values as float32 arrays (``algo_index`` int32): the form the compiled
        program takes."""
        return Hyper(**{k: jnp.asarray(getattr(self, k), jnp.float32) for k in HYPER_FIELDS},
                     algo_index=jnp.asarray(self.algo_index, jnp.int32))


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
    # Sweeps (see overlap_jax/sweep.py): traced keys are vmapped in one program; static keys are
    # an outer loop of programs. Each is ((key, (v1, v2, ...)), ...) in command-line order.
    sweep: tuple = ()
    static_sweep: tuple = ()
    program: tuple = ()  # ((static key, value), ...) this program of a static sweep stands for
    # multi-algo programs (sweep.algo): ((algo id, Hyper), ...), each algo's traced values as
    # `algo=<id>` with the same overrides composes them; a row takes its algo's, then its swept values
    algo_hyper: tuple = ()
    overrides: tuple = ()  # the plain (non-sweep) overrides this config was composed from
    raw: dict = field(default_factory=dict, compare=False, hash=False)  # the resolved YAML


STATIC_OPTIONS = options(Static, "static")
HYPER_OPTIONS = options(Hyper, "traced")
HOST_OPTIONS = options(Config, "host")
OPTIONS = STATIC_OPTIONS + HYPER_OPTIONS + HOST_OPTIONS
"""Every option, in declaration order: Static's, Hyper's, Config's."""
HYPER_FIELDS = tuple(o.name for o in HYPER_OPTIONS)
"""The traced hyperparameters (float32), in declaration order."""
# The allowed values of every traced hyperparameter (checked by ``validate``, sweeps included).
HYPER_RANGES: dict[str, Range] = {o.name: o.allowed for o in HYPER_OPTIONS}
# Keys that change shapes or code: swept as an outer loop of compiled programs.
SWEEP_STATIC = tuple(o.sweep_key for o in STATIC_OPTIONS if o.sweep)
SWEEP_TRACED = tuple(o.sweep_key for o in HYPER_OPTIONS if o.sweep)  # vmapped inside one program
# The algo: rows of one program too (each row selects its surrogate), its values algo ids.
SWEEP_ALGO = "algo"


# ---- validation ---------------------------------------------------------------------------


def _check_actions(cfg: Config) -> None:
    s = cfg.static
    _check(not (surrogates.get(s.algo).continuous_only and _env_info(s.env).discrete),
           f"algo={s.algo} needs continuous actions (closed-form Gaussian W2), but env={s.env} is "
           f"discrete; continuous envs: {', '.join(k for k, v in ENVS.items() if not v.discrete)}")


def _check_batch(cfg: Config) -> None:
    s = cfg.static
    _check(s.batch_size % s.minibatches == 0,
           f"minibatches={s.minibatches} does not divide the batch num_envs*num_steps="
           f"{s.num_envs}*{s.num_steps}={s.batch_size}")
    _check(s.total_steps >= s.batch_size,
           f"total_steps={s.total_steps} is smaller than one batch ({s.batch_size} steps)")


def _check_segments(cfg: Config) -> None:
    s = cfg.static
    _check(s.unroll_length == 0 or s.num_steps % s.unroll_length == 0,
           f"unroll_length must be 0 (whole rollout) or divide num_steps={s.num_steps}, got {s.unroll_length!r}")
    _check(not s.recompute_adv or s.num_segments % s.minibatches == 0,
           f"recompute_adv=true shuffles whole GAE segments: minibatches={s.minibatches} must divide the "
           f"{s.num_segments} segments (num_envs*num_steps/unroll_length)")


def _check_entropy(cfg: Config) -> None:
    s = cfg.static
    _check(s.entropy != "tanh_sample" or s.squash == "tanh",
           f"entropy=tanh_sample estimates the entropy of tanh-squashed actions: it needs "
           f"network.squash=tanh, got {s.squash!r}")


def _check_backend(cfg: Config) -> None:
    s, source = cfg.static, _env_info(cfg.static.env).source
    names = {"brax": ("brax backend", BACKENDS), "playground": ("playground impl", IMPLS)}
    if SOURCES[source].host:
        _check(s.env_backend is None, f"env.backend does not apply to {source} envs (stepped on the "
               f"host), got {s.env_backend!r}; leave it null")
        _check(s.reset_mode in (None, "fresh"), f"env.reset_mode=cached needs envs whose states "
               f"the device holds; {source} envs are stepped on the host: use fresh or null")
    else:
        _check(s.env_workers == 0, f"env.workers applies to host (gymnasium) envs; {s.env} is a "
               f"{source} env stepped inside XLA: leave it 0")
    if source in names:
        what, allowed = names[source]
        _check(s.env_backend in (None,) + allowed,
               f"unknown {what} {s.env_backend!r}; allowed: {', '.join(allowed)}")


def _check_clip(cfg: Config) -> None:
    s, h = cfg.static, cfg.hyper
    _check(surrogates.get(s.algo).base != "sqrt_clip" or h.clip_eps < 1,
           f"clip_eps must be < 1 for {s.algo} (it clips q = sqrt(r) to [1-eps, 1+eps]), got {h.clip_eps}")


def _check_rule(cfg: Config) -> None:
    s = cfg.static
    _check(not (s.recompute_adv and surrogates.get(s.algo).rule == "natural"),
           f"algo={s.algo} takes a natural step on the whole batch: recompute_adv=true (GAE per "
           f"minibatch) does not apply; use recompute_adv=false")
    _check(cfg.hyper.beta_min <= cfg.hyper.beta_max,
           f"beta_min={cfg.hyper.beta_min} is larger than beta_max={cfg.hyper.beta_max}")


CROSS_CHECKS: tuple[Callable[[Config], None], ...] = (
    _check_actions, _check_batch, _check_segments, _check_entropy, _check_backend, _check_clip,
    _check_rule)
"""The checks that relate several options, run in this order after every option's own."""


def validate(cfg: Config) -> Config:
    """Raise ``ConfigError`` (one line) for any value a user can get wrong: each option's own
    declaration (Static's, Hyper's, Config's in declaration order), then ``CROSS_CHECKS``."""
    s = cfg.static
    if len(s.algo_ids) > 1:  # a multi-algo program: valid when each algo's run would be
        hypers = dict(cfg.algo_hyper)
        _check(len(set(s.algo_ids)) == len(s.algo_ids), f"algo={s.algo} repeats an algo")
        rules = sorted({surrogates.get(a).rule for a in s.algo_ids})
        _check(len(rules) == 1, f"algo={s.algo}: its algos use different update rules ({', '.join(rules)}: "
               f"minibatch SGD and the natural step) and cannot be rows of one program; sweep them as "
               f"separate runs")
        _check(set(hypers) == set(s.algo_ids),
               f"algo={s.algo} holds several algos, but algo_hyper gives values for {sorted(hypers)}")
        for a in s.algo_ids:
            validate(dataclasses.replace(cfg, static=dataclasses.replace(s, algo=a), hyper=hypers[a],
                                         algo_hyper=()))
        return cfg
    for opts, obj in ((STATIC_OPTIONS, s), (HYPER_OPTIONS, cfg.hyper), (HOST_OPTIONS, cfg)):
        for o in opts:
            check_option(o, getattr(obj, o.name))
    for rule in CROSS_CHECKS:
        rule(cfg)
    return cfg


# ---- from a (Hydra) mapping ---------------------------------------------------------------


def _lookup(d: dict, key: str) -> tuple[bool, Any]:
    """(found, value) of a dotted YAML key in ``d``."""
    *path, last = key.split(".")
    for part in path:
        d = d.get(part)
        if not isinstance(d, dict):
            return False, None
    return (last in d), d.get(last)


def _put(d: dict, key: str, value: Any) -> None:
    *path, last = key.split(".")
    for part in path:
        d = d.setdefault(part, {})
    d[last] = value


def read_options(opts: Sequence[Option], d: dict) -> dict[str, Any]:
    """Each option's value in the YAML mapping ``d`` by field name, converted to its kind; a
    key ``d`` lacks (a config.yaml written before it existed) takes the option's ``compat``
    value, or raises ``KeyError`` when that is ``REQUIRED``."""
    out = {}
    for o in opts:
        found, v = _lookup(d, o.yaml_key)
        if found:
            out[o.name] = convert_option(o, v)
        elif o.compat is REQUIRED:
            raise KeyError(o.yaml_key)
        else:
            out[o.name] = o.default if o.compat is DEFAULT else o.compat
    return out


def _from_json_form(d: dict) -> dict:
    """``to_dict``'s form (config.json: ``static`` / ``hyper`` split by field name) as the YAML
    mapping ``from_dict`` reads."""
    flat: dict = {}
    for o in STATIC_OPTIONS:
        if o.name in d["static"]:
            _put(flat, o.yaml_key, d["static"][o.name])
    flat.update(d.get("hyper") or {})
    flat.update({o.name: d[o.name] for o in HOST_OPTIONS if o.name in d})
    flat["algo_hyper"] = d.get("algo_hyper") or {}
    return flat


def from_dict(d: dict) -> Config:
    """Build and validate a Config from the resolved YAML mapping (see ``conf/config.yaml``),
    or from ``to_dict``'s form (config.json)."""
    d = _from_json_form(d) if isinstance(d.get("static"), dict) else dict(d)
    static = Static(**read_options(STATIC_OPTIONS, d))
    hyper = Hyper(**read_options(HYPER_OPTIONS, d))
    per_algo = d.get("algo_hyper") or {}
    _check(isinstance(per_algo, dict), f"algo_hyper must be a mapping of algo: {{key: value}}, got {per_algo!r}")
    algo_hyper = tuple((str(a), hyper.replace(**{k: float(v) for k, v in (vals or {}).items()
                                                  if k in HYPER_FIELDS}))
                       for a, vals in per_algo.items())
    cfg = Config(static=static, hyper=hyper, algo_hyper=algo_hyper, raw=d, **read_options(HOST_OPTIONS, d))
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

    allowed = (f"sweepable: {SWEEP_ALGO}, {', '.join(SWEEP_TRACED)} (one program); "
               f"{', '.join(SWEEP_STATIC)} (one program each)")
    parser = OverridesParser.create()
    traced, static, seen = [], [], set()
    for o in items:
        key = o.partition("=")[0][len("sweep."):]
        _check(key in SWEEP_TRACED or key in SWEEP_STATIC or key == SWEEP_ALGO,
               f"sweep.{key} cannot be swept; {allowed}")
        _check(key not in seen, f"sweep.{key} is given twice")
        seen.add(key)
        try:
            value = parser.parse_override(o).value()
        except Exception as e:
            raise ConfigError(f"cannot parse {o!r}: {_first_line(e)}") from None
        if isinstance(value, ChoiceSweep):  # sweep.lr=1e-4,3e-4 (Hydra's multirun form)
            value = list(value.list)
        _check(isinstance(value, list), f"sweep.{key} must be a list, e.g. sweep.{key}=[a,b], got {o.partition('=')[2]!r}")
        _check(len(value) > 0, f"sweep.{key} is an empty list; give at least one value")
        _check(len(set(map(repr, value))) == len(value), f"sweep.{key} repeats a value: {value}")
        if key == SWEEP_ALGO:
            for v in value:
                _check_algo_id(str(v))
            traced.append((key, tuple(str(v) for v in value)))
        elif key in SWEEP_TRACED:
            for v in value:
                _check(isinstance(v, (int, float)) and not isinstance(v, bool),
                       f"sweep.{key} values must be numbers, got {v!r}")
            traced.append((key, tuple(float(v) for v in value)))
        else:
            static.append((key, tuple(tuple(v) if isinstance(v, list) else v for v in value)))
    return tuple(traced), tuple(static)


def _check_algo_id(value: str) -> None:
    if value in surrogates.NOT_IMPLEMENTED:
        raise ConfigError(f"algo={value}: {surrogates.NOT_IMPLEMENTED[value]}")
    _check(value in available("algo"), f"unknown algo {value!r}; allowed: {', '.join(available('algo'))}")


def _check_traced_sweep(cfg: Config) -> None:
    """Every swept value must be valid on its own, with every algo of the program (e.g.
    clip_eps < 1 for bppo)."""
    per_algo = [(dataclasses.replace(cfg.static, algo=a), h) for a, h in cfg.algo_hyper] or [
        (cfg.static, cfg.hyper)]
    for key, values in cfg.sweep:
        if key == SWEEP_ALGO:
            continue
        for static, hyper in per_algo:
            for v in values:
                try:
                    validate(dataclasses.replace(cfg, static=static, hyper=hyper.replace(**{key: v}),
                                                 algo_hyper=()))
                except ConfigError as e:
                    raise ConfigError(f"sweep.{key}: {e}") from None


def _static_differences(a: Static, b: Static) -> list[str]:
    """The Static fields (other than the algo) in which ``a`` and ``b`` differ."""
    return [f.name for f in dataclasses.fields(Static)
            if f.name != "algo" and getattr(a, f.name) != getattr(b, f.name)]


def _algo_rows(per_algo: dict[str, dict], ids: Sequence[str]) -> dict:
    """The resolved mapping of a multi-algo program: ``d`` (composed with the first algo) with
    ``algo`` = the ids joined by ``+`` and ``algo_hyper`` = each algo's traced values, as
    ``per_algo[id]`` (composed with ``algo=<id>``) holds them. ``ConfigError`` (one line) if
    two algos' compositions differ in a static key: they cannot share a program."""
    base = from_dict(per_algo[ids[0]])
    for a in ids[1:]:
        diff = _static_differences(base.static, from_dict(per_algo[a]).static)
        _check(not diff, f"sweep.algo: algo={ids[0]} and algo={a} set different static keys "
               f"({', '.join(diff)}), so they cannot be rows of one program; train them as separate runs")
    out = dict(per_algo[ids[0]])
    out["algo"] = "+".join(ids)
    out["algo_hyper"] = {a: {k: per_algo[a][k] for k in HYPER_FIELDS if k in per_algo[a]} for a in ids}
    return out


def from_saved(d: dict, program: dict | None = None) -> Config:
    """The ``Config`` of a run directory's config.yaml ``d`` (``from_dict`` plus the sweeps it
    recorded under ``sweep``, the plain ``overrides`` of a static sweep, and ``program``: the
    static-sweep values this program stands for, from config.json). ``ConfigError`` if invalid."""
    saved = d.get("sweep") or {}
    _check(isinstance(saved, dict), f"sweep must be a mapping of key: [values], got {saved!r}")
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


def _first_line(e: BaseException) -> str:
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
    _check(bool(sep), f"override {o!r} is not of the form key=value" + (
        f"; if it is part of the value before it, quote the whole override for the shell: "
        f"{_shell_quote(glued)}" if glued else ""))
    _check(bool(key), f"override {o!r} has no key before '='; give key=value, e.g. lr=3e-4")
    _check(key[0] not in "+~", f"{o!r}: '+' / '~' (add or delete a config key) are not supported; "
                               f"every option exists already, give it as {key.lstrip('+~')}=VALUE")
    if key.startswith(("sweep.", "algo_hyper.")):
        return  # _parse_sweeps / _apply_algo_hyper check the key and the value
    keys = known_keys()
    if key not in keys:
        inner = sorted(k for k in keys if k.startswith(key + "."))
        _check(not inner, f"{key} is a group of keys ({', '.join(inner)}); set one of them, "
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
        raise ConfigError(f"cannot parse the value of {o!r} ({_first_line(e)}); a value is a number, "
                          f"true/false, null, a string or a list such as [64,64]{quote}") from None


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
        _check(key not in seen, f"{key} is given twice ({seen.get(key)!r} and {o!r}); give each key once")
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
        if group == "env" and ":" in value:
            # <source>:<id>: the source's default layout, with the id as env.name
            source = value.partition(":")[0]
            _check(source in SOURCES, f"unknown env source {source!r} in {value!r}; sources: "
                                      f"{', '.join(SOURCES)}")
            _check(not any(x.partition("=")[0] == "env.name" for x in overrides),
                   f"env={value} names the env; env.name cannot be given too")
            checked += [f"env=source/{source}", f"env.name={value}"]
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


def _apply_algo_hyper(d: dict, items: Sequence[str], algos: Sequence[str]) -> None:
    """``algo_hyper.<id>.<key>=<number>`` overrides: one algo's traced value in a multi-algo
    program (``sweep.algo=[...]``), e.g. ``algo_hyper.btrpo.beta=2.0``; set in ``d``."""
    for o in items:
        key, _, value = o.partition("=")
        parts = key.split(".")
        _check(len(parts) == 3 and parts[2] in HYPER_FIELDS,
               f"{key}: expected algo_hyper.<algo>.<key> with key one of {', '.join(HYPER_FIELDS)}")
        _check(parts[1] in algos, f"{key}: algo {parts[1]!r} is not one of sweep.algo "
               f"({', '.join(algos) if algos else 'none given'})")
        try:
            v = float(value)
        except ValueError:
            raise ConfigError(f"{key} must be a number, got {value!r}") from None
        _check(math.isfinite(v), f"{key} must be a finite number, got {value!r}")
        d["algo_hyper"][parts[1]][parts[2]] = v


def _compose(overrides: Sequence[str]) -> dict:
    """``conf/config.yaml`` composed with Hydra ``overrides``, resolved to a plain mapping."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=CONF_DIR, version_base=None):
            dc = compose(config_name="config", overrides=list(overrides))
        return OmegaConf.to_container(dc, resolve=True)
    except Exception as e:  # Hydra/OmegaConf errors are multi-line; keep the first line
        raise ConfigError(_first_line(e)) from None
    finally:
        GlobalHydra.instance().clear()




def _jsonable(v: Any) -> Any:
    return [_jsonable(x) for x in v] if isinstance(v, (tuple, list)) else v


def to_dict(cfg: Config) -> dict:
    """A JSON-able view of the resolved configuration (the run directory's config.json):
    ``static`` and ``hyper`` by field name, every host option, the sweeps and the YAML."""
    return {
        "static": {k: _jsonable(v) for k, v in dataclasses.asdict(cfg.static).items()},
        "hyper": {k: float(getattr(cfg.hyper, k)) for k in HYPER_FIELDS},
        **{o.name: _jsonable(getattr(cfg, o.name)) for o in HOST_OPTIONS},
        "sweep": {k: list(v) for k, v in cfg.sweep},
        "static_sweep": {k: [_jsonable(x) for x in v] for k, v in cfg.static_sweep},
        "program": {k: _jsonable(v) for k, v in cfg.program},
        "algo_hyper": {a: {k: float(getattr(h, k)) for k in HYPER_FIELDS} for a, h in cfg.algo_hyper},
        "yaml": cfg.raw,
    }


def _role(o: Option) -> str:
    return o.owner + (", sweepable" if o.sweep else "")


def option_help(opts: Sequence[Option] = OPTIONS) -> str:
    """One line per option (after a header): key, type, default, static / traced / host (and
    sweepable), allowed values, help; what ``python -m overlap_jax.train --help`` lists."""
    rows = [("key", "type", "default", "kind", "allowed", "help")]
    # a key with its own sweep name is given by it (env=ant: the group, which brings env/ant.yaml)
    rows += [(o.sweep if isinstance(o.sweep, str) else o.yaml_key, _TYPE_NAMES[o.kind] + (" | null" if o.nullable else ""), hydra_value(o.default),
              _role(o), o.allowed_text(), o.help) for o in opts]
    widths = [max(len(r[i]) for r in rows) for i in range(4)] + [min(40, max(len(r[4]) for r in rows))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[5] for r in rows)
