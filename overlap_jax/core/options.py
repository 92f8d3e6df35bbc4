"""Options: how one is declared, checked and read, and the training program's own.

Every option is declared once, as a dataclass field made by ``opt``: its type (the annotation),
default, allowed values (a choice set, a ``Range`` or a check function), YAML key, whether it is
sweepable, the value an older config.yaml without the key gets, and a one-line help.
``options(cls, owner)`` reads the declarations of a class; ``check_option``, ``convert_option``
and ``read_options`` check and read values by them.

The training program's options are two classes declared here:

* ``Static`` (frozen, hashable) decides code and shapes: env, algo, batch layout, networks,
  number of updates. Changing it means a new compiled program.
* ``Hyper`` (a pytree of float scalars) holds everything that does not change shapes: lr,
  clip_eps, beta, entropy/value coefficients, gamma, lambda, ... It is an argument of the
  compiled program, so seeds and hyperparameter grids can be vmapped over it.

An update rule declares its own options the same way, in its module (``overlap_jax.core.rules``);
they ride in ``Static.rule`` and ``Hyper.rule`` (an instance of the rule's option classes), so a
program carries only its own rule's. An env source declares its own in its module
(``overlap_jax.envs.source.option``; Procgen's ``env.num_levels``, ...): ``options`` reads those
declarations too (``source_options``), and they ride in ``Static.env_options``. The run's host
options, composition and validation are ``overlap_jax.run``'s (``schema``, ``compose``, ``checks``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import jax.numpy as jnp
from flax import struct

from overlap_jax.core import surrogates
from overlap_jax.core.cores import CORES
from overlap_jax.envs import SOURCES, check_available, env_info, resolve
from overlap_jax.envs.source import Bounds, Source
from overlap_jax.core.networks import ACTIVATIONS, ENTROPY_ESTIMATES, INITS, TORSOS

class ConfigError(ValueError):
    """A user-caused configuration error; its message is one line."""


def require(cond: bool, msg: str) -> None:
    """``ConfigError(msg)`` unless ``cond``."""
    if not cond:
        raise ConfigError(msg)


def first_line(e: BaseException) -> str:
    """An exception's message as one line (its first), or its type's name where it has none."""
    msg = str(e).strip() or type(e).__name__
    return msg.splitlines()[0]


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
TYPE_NAMES = {"int": "int", "float": "float", "bool": "bool", "str": "str", "ints": "list[int]",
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
    rule: str = ""  # the update rule that declares it (``Rule.name``); "" for the program's and host's
    source: str = ""  # the env source that declares it (``Source.name``); "" for the others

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


def options(cls: type, owner: str, rule: str = "", source: str = "") -> tuple[Option, ...]:
    """The options ``cls`` declares (fields made by ``opt``, or by ``envs.source.option`` for an
    env source's), in declaration order; ``rule`` / ``source``: the update rule or env source
    whose option class it is."""
    out = []
    for f in dataclasses.fields(cls):
        o = f.metadata.get("option")
        if o is None and "source_option" in f.metadata:  # an env source's (envs/source.py)
            declared = dict(f.metadata["source_option"])
            a = declared["allowed"]
            declared["allowed"] = Range(*a) if isinstance(a, Bounds) else a
            o = Option(**declared)
        if o is None:
            continue
        t = str(f.type)
        base = t[:-len(" | None")] if t.endswith(" | None") else t
        if base not in _KINDS:
            raise TypeError(f"{cls.__name__}.{f.name}: an option's type is one of {', '.join(_KINDS)}")
        out.append(dataclasses.replace(o, name=f.name, kind=_KINDS[base], nullable=base != t,
                                       default=f.default, owner=owner, rule=rule, source=source))
    return tuple(out)


@functools.lru_cache(maxsize=None)
def source_options(source: Source) -> tuple[Option, ...]:
    """The options env source ``source`` declares (``Source.options``; static: each value its
    own program), in declaration order."""
    return () if source.options is None else options(source.options, "static", source=source.name)


def all_source_options() -> tuple[Option, ...]:
    """Every registered env source's options, in registration order."""
    return tuple(o for src in SOURCES.values() for o in source_options(src))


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
            require(isinstance(v, (list, tuple)), "not a list")
            v = tuple(int(x) for x in v)
        except (ConfigError, TypeError, ValueError):
            raise ConfigError(f"{key} must be a list of positive integers, got {v!r}") from None
    if k == "names":
        require(isinstance(v, (str, list, tuple)) and not isinstance(v, bool),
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
    checked_env_info(name)
    try:
        check_available(name)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def checked_env_info(name: str):
    """``envs.env_info`` with its errors (a missing optional package, an unsupported space) as
    one-line ``ConfigError``s."""
    try:
        return env_info(name)
    except ValueError as e:
        raise ConfigError(str(e)) from None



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
    env_workers: int = opt(0, "host envs: gymnasium/procgen worker processes that step them, envpool its C++ "
                           "threads; 0: this process (envpool: its default, a thread per core)",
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
    torso: str | None = opt(None, "observations -> features before the hidden layers: mlp (none) | impala "
                            "(Espeholt et al. 2018's CNN) | nature (the DQN CNN) | small (MinAtar's CNN); "
                            "actor and critic each have their own; null: mlp for vectors, small for frames "
                            "under 32 pixels a side, impala for larger ones",
                            key="network.torso", sweep=True, allowed=TORSOS)
    frame_pool: int = opt(1, "image frames: the mean of each k x k block (stride k), in the network before "
                          "the CNN, so 64x64 frames reach it as 64/k a side (1: as the env gives them)",
                          key="network.frame_pool", sweep=True, allowed=AT_LEAST_1)
    core: str = opt("none", "recurrent core between the torso and the heads: none (feed-forward) | gru | "
                    "lstm (a dense layer of core_size units, then the cell); actor and critic each have "
                    "their own; the update re-runs it over whole sequences (docs/recurrent.md)",
                    key="network.core", sweep=True, allowed=CORES)
    core_size: int = opt(128, "recurrent core: units of its dense layer and of its state",
                         key="network.core_size", sweep=True, allowed=AT_LEAST_1)
    sequence_length: int = opt(0, "recurrent core: steps per training sequence (divides num_steps), each "
                               "re-run from the core's state stored at its start; minibatches are whole "
                               "sequences", sweep=True, allowed=Range(0), hint="0: the whole rollout")
    update_rows: str = opt("auto", "how the SGD update's gradients run over the program's vmapped rows: "
                           "vmap (one batched computation) | map (one row after another: per-row CNN "
                           "kernels stay ordinary convolutions, not grouped ones) | auto (map for the "
                           "impala torso on a GPU, else vmap; BENCHMARKS.md has the times)",
                           allowed=("auto", "vmap", "map"))
    normalize_obs: bool = opt(True, "running mean/std normalisation of vector observations (image "
                              "frames never: they are scaled in the network)", sweep=True, compat=REQUIRED)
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
    eval_every: int | None = opt(None, "updates between evaluations; null: about 10 per run; 0: none",
                                 allowed=Range(0), hint="0: no evaluation")
    eval_episodes: int = opt(10, "evaluation episodes per seed and policy mode (deterministic, "
                             "stochastic)", allowed=AT_LEAST_1, compat=REQUIRED)
    # the update rule's static options (an instance of its ``static_options`` class), set from
    # the algo's rule by ``config.from_dict``; None: the rule's declared defaults. Not an option.
    rule: Any = None
    # the env source's own options (an instance of its ``Source.options`` class, e.g. Procgen's
    # distribution_mode, num_levels, start_level), set from the env's source by
    # ``config.from_dict``; None: the source declares none (or its defaults). Not an option.
    env_options: Any = None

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
    def sequence_steps(self) -> int:
        """Steps per training sequence of a recurrent core (``sequence_length``, or the rollout)."""
        return self.sequence_length or self.num_steps

    @property
    def num_sequences(self) -> int:
        return self.batch_size // self.sequence_steps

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
    # the update rule's traced options (an instance of its ``traced_options`` class, a pytree),
    # set like Static.rule; None: the rule's declared defaults. Not an option.
    rule: Any = None

    def as_arrays(self) -> "Hyper":
        """The same values as float32 arrays (``algo_index`` int32): the form the compiled
        program takes."""
        rule = None if self.rule is None else self.rule.replace(**{
            f.name: jnp.asarray(getattr(self.rule, f.name), jnp.float32) for f in dataclasses.fields(self.rule)})
        return Hyper(**{k: jnp.asarray(getattr(self, k), jnp.float32) for k in HYPER_FIELDS},
                     algo_index=jnp.asarray(self.algo_index, jnp.int32), rule=rule)

    def values(self) -> dict[str, Any]:
        """Every traced option by name: Hyper's (``HYPER_FIELDS``), then the rule's."""
        rule = {} if self.rule is None else {f.name: getattr(self.rule, f.name)
                                              for f in dataclasses.fields(self.rule)}
        return {**{k: getattr(self, k) for k in HYPER_FIELDS}, **rule}

    def with_values(self, **values: Any) -> "Hyper":
        """A copy with traced options set by name, Hyper's or the rule's (``KeyError`` for a
        name that is neither)."""
        core = {k: v for k, v in values.items() if k in HYPER_FIELDS}
        rest = {k: v for k, v in values.items() if k not in HYPER_FIELDS}
        names = set() if self.rule is None else {f.name for f in dataclasses.fields(self.rule)}
        if set(rest) - names:
            raise KeyError(sorted(set(rest) - names)[0])
        return self.replace(**core, **({"rule": self.rule.replace(**rest)} if rest else {}))


STATIC_OPTIONS = options(Static, "static")
HYPER_OPTIONS = options(Hyper, "traced")
HYPER_FIELDS = tuple(o.name for o in HYPER_OPTIONS)
"""The training program's own traced hyperparameters (float32), in declaration order (a rule's
follow them in ``Hyper.values``)."""


def lookup(d: dict, key: str) -> tuple[bool, Any]:
    """(found, value) of a dotted YAML key in ``d``."""
    *path, last = key.split(".")
    for part in path:
        d = d.get(part)
        if not isinstance(d, dict):
            return False, None
    return (last in d), d.get(last)


def put(d: dict, key: str, value: Any) -> None:
    """Set the dotted YAML key ``key`` of ``d`` (making the mappings on its path)."""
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
        found, v = lookup(d, o.yaml_key)
        if found:
            out[o.name] = convert_option(o, v)
        elif o.compat is REQUIRED:
            raise KeyError(o.yaml_key)
        else:
            out[o.name] = o.default if o.compat is DEFAULT else o.compat
    return out

