"""Configuration: the static/traced split, Hydra composition and validation.

* ``Static`` (frozen, hashable) decides code and shapes: env, algo, batch layout, networks,
  number of updates. Changing it means a new compiled program.
* ``Hyper`` (a pytree of float scalars) holds everything that does not change shapes: lr,
  clip_eps, beta, entropy/value coefficients, gamma, lambda, ... It is an argument of the
  compiled program, so seeds and hyperparameter grids can be vmapped over it.

``load(["env=humanoid", "algo=bppo", "seeds=9"])`` composes ``conf/`` with Hydra (the same
overrides the CLI takes) and returns a validated ``Config``; every user error raises
``ConfigError`` with one line saying what is wrong and what is allowed.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Sequence

import jax.numpy as jnp
from flax import struct

from overlap_jax import surrogates
from overlap_jax.envs import ALIASES, ENVS, resolve
from overlap_jax.networks import ACTIVATIONS, ENTROPY_ESTIMATES, INITS

CONF_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "conf")


class ConfigError(ValueError):
    """A user-caused configuration error; its message is one line."""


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

    def check(self, name: str, v: Any, alternative: str = "") -> None:
        """``ConfigError`` (one line, with the allowed range, then ``alternative`` such as
        " or null") unless ``v`` is allowed."""
        x = float(v)
        if not math.isfinite(x):
            raise ConfigError(f"{name} must be a finite number {self.text()}{alternative}, got {v}")
        ok = ((self.lo is None or (x > self.lo if self.lo_open else x >= self.lo))
              and (self.hi is None or (x < self.hi if self.hi_open else x <= self.hi)))
        if not ok:
            raise ConfigError(f"{name} must be {self.text()}{alternative}, got {v}")


POSITIVE, NON_NEGATIVE = Range(0, lo_open=True), Range(0)


@dataclass(frozen=True)
class Static:
    """Trace-time configuration: decides the compiled program."""

    env: str = "cartpole"
    algo: str = "bppo"  # an ALGOS id; ids joined by "+" for a multi-algo program (sweep.algo),
    # whose rows each select theirs by Hyper.algo_index
    env_backend: str | None = None  # Brax backend / Playground impl; None = source default
    episode_length: int | None = None  # time limit; None = the env's default
    reset_mode: str | None = None  # "fresh" | "cached"; None = the env's default
    num_envs: int = 4
    num_steps: int = 128  # rollout length T
    epochs: int = 4
    minibatches: int = 4
    total_steps: int = 500_000
    policy_hidden: tuple[int, ...] = (64, 64)
    value_hidden: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    std_type: str = "param"  # "param" (state-independent) | "state" (softplus head)
    init_std: float = 1.0
    squash: str = "clip"  # continuous actions: "tanh" | "clip"
    init: str = "orthogonal"  # network weights: "orthogonal" | "lecun_uniform" (networks.INITS)
    normalize_obs: bool = True
    obs_norm_update: str = "after"  # "after": the update trains on the rollout's normalisation;
    # "before": the statistics absorb the batch first and the update re-normalises it (brax)
    unroll_length: int = 0  # GAE segments: 0 = one per env over num_steps; L = cut every L steps
    recompute_adv: bool = False  # GAE again in every minibatch with the current critic (brax)
    entropy: str = "gaussian"  # the entropy bonus's estimate (networks.ENTROPY_ESTIMATES):
    # "gaussian": exact, of the pre-squash Gaussian; "tanh_sample": of tanh(u), one sample (brax)
    anneal_lr: bool = True
    adaptive_beta: bool = False  # double/halve beta when the penalty leaves [target/1.5, 1.5 target]
    eval_every: int | None = None  # updates between evaluations; None: ~10 per run; 0: none
    eval_episodes: int = 10  # per seed and policy mode (deterministic and stochastic)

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

    lr: Any = 2.5e-4
    clip_eps: Any = 0.2
    beta: Any = 0.0
    beta_target: Any = 0.01  # target penalty value for adaptive beta
    ent_coef: Any = 0.0
    vf_coef: Any = 0.5
    gamma: Any = 0.99
    gae_lambda: Any = 0.95
    max_grad_norm: Any = 0.5
    reward_scale: Any = 1.0
    adam_eps: Any = 1e-5
    # which of Static.algo_ids the row trains (int32): set per row by sweep.algo, 0 otherwise;
    # not a hyperparameter of its own (not in HYPER_FIELDS, not sweepable by name)
    algo_index: Any = 0

    def as_arrays(self) -> "Hyper":
        """The same values as float32 arrays (``algo_index`` int32): the form the compiled
        program takes."""
        return Hyper(**{k: jnp.asarray(getattr(self, k), jnp.float32) for k in HYPER_FIELDS},
                     algo_index=jnp.asarray(self.algo_index, jnp.int32))


# The allowed values of every traced hyperparameter (checked by ``validate``, sweeps included).
HYPER_RANGES: dict[str, Range] = {
    "lr": POSITIVE, "clip_eps": POSITIVE, "beta": NON_NEGATIVE, "beta_target": POSITIVE,
    "ent_coef": NON_NEGATIVE, "vf_coef": NON_NEGATIVE, "gamma": Range(0, 1, lo_open=True),
    "gae_lambda": Range(0, 1), "max_grad_norm": POSITIVE, "reward_scale": POSITIVE,
    "adam_eps": POSITIVE,
}
HYPER_FIELDS = tuple(f.name for f in dataclasses.fields(Hyper) if f.name != "algo_index")
"""The traced hyperparameters (float32), in declaration order."""


@dataclass(frozen=True)
class Config:
    """Everything a run needs: the program (static), its traced hyperparameters, the seeds and
    host-side options."""

    static: Static = field(default_factory=Static)
    hyper: Hyper = field(default_factory=Hyper)
    seeds: int = 4
    seed: int = 0
    run_dir: str | None = None
    runs_root: str = "runs"
    updates_per_chunk: int | None = None  # None: about 20 progress reports per run
    progress: bool = True
    checkpoint_every: int | None = None  # updates between checkpoints; None: ~10 per run + the end
    keep_checkpoints: int = 3  # newest checkpoints kept on disk
    overwrite: bool = False  # replace an existing run directory (after the config validated)
    memory_limit_mb: float | None = None  # None: the device's memory (GPU) / available RAM (CPU)
    # Sweeps (see overlap_jax/sweep.py): traced keys are vmapped in one program; static keys are
    # an outer loop of programs. Each is ((key, (v1, v2, ...)), ...) in command-line order.
    sweep: tuple = ()
    static_sweep: tuple = ()
    program: tuple = ()  # ((static key, value), ...) this program of a static sweep stands for
    # multi-algo programs (sweep.algo): ((algo id, Hyper), ...), each algo's traced values as
    # `algo=<id>` with the same overrides composes them; a row takes its algo's, then its swept values
    algo_hyper: tuple = ()
    overrides: tuple = ()  # the plain (non-sweep) overrides this config was composed from
    logger: str = "csv"  # csv | tensorboard (csv is always written; tensorboard adds RUN_DIR/tb/)
    raw: dict = field(default_factory=dict, compare=False, hash=False)  # the resolved YAML


# ---- validation ---------------------------------------------------------------------------


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


def validate(cfg: Config) -> Config:
    """Raise ``ConfigError`` (one line) for any value a user can get wrong."""
    s, h = cfg.static, cfg.hyper
    if len(s.algo_ids) > 1:  # a multi-algo program: valid when each algo's run would be
        hypers = dict(cfg.algo_hyper)
        _check(len(set(s.algo_ids)) == len(s.algo_ids), f"algo={s.algo} repeats an algo")
        _check(set(hypers) == set(s.algo_ids),
               f"algo={s.algo} holds several algos, but algo_hyper gives values for {sorted(hypers)}")
        for a in s.algo_ids:
            validate(dataclasses.replace(cfg, static=dataclasses.replace(s, algo=a), hyper=hypers[a],
                                         algo_hyper=()))
        return cfg
    _check(s.env in ENVS, f"unknown env {s.env!r}; allowed: {', '.join(ENVS)}")
    try:
        sur = surrogates.get(s.algo)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    info = ENVS[s.env]
    _check(not (sur.continuous_only and info.discrete),
           f"algo={s.algo} needs continuous actions (closed-form Gaussian W2), but env={s.env} is "
           f"discrete; continuous envs: {', '.join(k for k, v in ENVS.items() if not v.discrete)}")
    for name in ("num_envs", "num_steps", "epochs", "minibatches", "total_steps"):
        v = getattr(s, name)
        _check(isinstance(v, int) and v >= 1, f"{name} must be a positive integer, got {v!r}")
    _check(s.batch_size % s.minibatches == 0,
           f"minibatches={s.minibatches} does not divide the batch num_envs*num_steps="
           f"{s.num_envs}*{s.num_steps}={s.batch_size}")
    _check(s.total_steps >= s.batch_size,
           f"total_steps={s.total_steps} is smaller than one batch ({s.batch_size} steps)")
    _check(s.activation in ACTIVATIONS,
           f"unknown activation {s.activation!r}; allowed: {', '.join(ACTIVATIONS)}")
    _check(s.std_type in ("param", "state"), f"std_type must be 'param' or 'state', got {s.std_type!r}")
    _check(s.squash in ("tanh", "clip"), f"squash must be 'tanh' or 'clip', got {s.squash!r}")
    _check(s.init in INITS, f"network.init must be one of {', '.join(INITS)}, got {s.init!r}")
    _check(s.obs_norm_update in ("after", "before"),
           f"obs_norm_update must be 'after' or 'before', got {s.obs_norm_update!r}")
    _check(s.entropy in ENTROPY_ESTIMATES,
           f"entropy must be one of {', '.join(ENTROPY_ESTIMATES)}, got {s.entropy!r}")
    _check(s.entropy != "tanh_sample" or s.squash == "tanh",
           f"entropy=tanh_sample estimates the entropy of tanh-squashed actions: it needs "
           f"network.squash=tanh, got {s.squash!r}")
    _check(isinstance(s.unroll_length, int) and s.unroll_length >= 0 and
           (s.unroll_length == 0 or s.num_steps % s.unroll_length == 0),
           f"unroll_length must be 0 (whole rollout) or divide num_steps={s.num_steps}, got {s.unroll_length!r}")
    _check(not s.recompute_adv or s.num_segments % s.minibatches == 0,
           f"recompute_adv=true shuffles whole GAE segments: minibatches={s.minibatches} must divide the "
           f"{s.num_segments} segments (num_envs*num_steps/unroll_length)")
    _check(s.reset_mode in (None, "fresh", "cached"),
           f"reset_mode must be fresh, cached or null, got {s.reset_mode!r}")
    _check(s.eval_every is None or (isinstance(s.eval_every, int) and s.eval_every >= 0),
           f"eval_every must be an integer >= 0 (0: no evaluation) or null, got {s.eval_every!r}")
    _check(isinstance(s.eval_episodes, int) and s.eval_episodes >= 1,
           f"eval_episodes must be a positive integer, got {s.eval_episodes!r}")
    POSITIVE.check("network.init_std", s.init_std)
    _check(s.episode_length is None or (isinstance(s.episode_length, int) and not isinstance(s.episode_length, bool)
                                        and s.episode_length >= 1),
           f"env.episode_length must be a positive integer (steps per episode) or null (the env's own "
           f"time limit), got {s.episode_length!r}")
    _check(all(isinstance(x, int) and x > 0 for x in s.policy_hidden + s.value_hidden),
           "network.policy_hidden / network.value_hidden must be lists of positive integers")
    if info.source == "brax":
        from overlap_jax.envs.brax import BACKENDS

        _check(s.env_backend in (None,) + BACKENDS,
               f"unknown brax backend {s.env_backend!r}; allowed: {', '.join(BACKENDS)}")
    elif info.source == "playground":
        from overlap_jax.envs.playground import IMPLS

        _check(s.env_backend in (None,) + IMPLS,
               f"unknown playground impl {s.env_backend!r}; allowed: {', '.join(IMPLS)}")
    for name in HYPER_FIELDS:
        HYPER_RANGES[name].check(name, getattr(h, name))
    _check(sur.base != "sqrt_clip" or h.clip_eps < 1,
           f"clip_eps must be < 1 for {s.algo} (it clips q = sqrt(r) to [1-eps, 1+eps]), got {h.clip_eps}")
    _check(isinstance(cfg.seeds, int) and cfg.seeds >= 1, f"seeds must be an integer >= 1, got {cfg.seeds!r}")
    _check(isinstance(cfg.seed, int) and cfg.seed >= 0, f"seed must be an integer >= 0, got {cfg.seed!r}")
    _check(cfg.updates_per_chunk is None or (isinstance(cfg.updates_per_chunk, int) and cfg.updates_per_chunk >= 1),
           f"updates_per_chunk must be a positive integer or null, got {cfg.updates_per_chunk!r}")
    _check(cfg.checkpoint_every is None or (isinstance(cfg.checkpoint_every, int) and cfg.checkpoint_every >= 1),
           f"checkpoint_every must be a positive integer or null, got {cfg.checkpoint_every!r}")
    _check(isinstance(cfg.keep_checkpoints, int) and cfg.keep_checkpoints >= 1,
           f"keep_checkpoints must be an integer >= 1, got {cfg.keep_checkpoints!r}")
    if cfg.memory_limit_mb is not None:
        POSITIVE.check("memory_limit_mb", cfg.memory_limit_mb, " or null")
    _check(cfg.logger in ("csv", "tensorboard"),
           f"logger must be csv or tensorboard, got {cfg.logger!r}")
    return cfg


# ---- from a (Hydra) mapping ---------------------------------------------------------------


def from_dict(d: dict) -> Config:
    """Build and validate a Config from the resolved YAML mapping (see ``conf/config.yaml``)."""
    d = dict(d)
    env = dict(d.get("env") or {})
    net = dict(d.get("network") or {})
    try:
        env_name = resolve(str(env.get("name", "cartpole")))
    except ValueError as e:
        raise ConfigError(str(e)) from None

    def num(key, kind=float):
        v = d[key]
        if kind is int:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or int(v) != v:
                raise ConfigError(f"{key} must be an integer, got {v!r}")
            return int(v)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{key} must be a number, got {v!r}")
        return float(v)

    def num_in(node, key, name):
        v = node[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{name} must be a number, got {v!r}")
        return float(v)

    def flag(key):
        v = d[key]
        if not isinstance(v, bool):
            raise ConfigError(f"{key} must be true or false, got {v!r}")
        return v

    def ints(key):
        v = net[key]
        if not isinstance(v, (list, tuple)):
            raise ConfigError(f"network.{key} must be a list of positive integers, got {v!r}")
        try:
            return tuple(int(x) for x in v)
        except (TypeError, ValueError):
            raise ConfigError(f"network.{key} must be a list of positive integers, got {v!r}") from None

    static = Static(
        env=env_name,
        algo=str(d["algo"]),
        env_backend=env.get("backend"),
        episode_length=env.get("episode_length"),
        reset_mode=env.get("reset_mode"),
        num_envs=num("num_envs", int),
        num_steps=num("num_steps", int),
        epochs=num("epochs", int),
        minibatches=num("minibatches", int),
        total_steps=num("total_steps", int),
        policy_hidden=ints("policy_hidden"),
        value_hidden=ints("value_hidden"),
        activation=str(net["activation"]),
        std_type=str(net["std_type"]),
        init_std=num_in(net, "init_std", "network.init_std"),
        squash=str(net["squash"]),
        # keys added after a run directory was written take Static's defaults (older config.yaml)
        init=str(net.get("init", Static.init)),
        normalize_obs=flag("normalize_obs"),
        obs_norm_update=str(d.get("obs_norm_update", Static.obs_norm_update)),
        unroll_length=num("unroll_length", int) if "unroll_length" in d else Static.unroll_length,
        recompute_adv=flag("recompute_adv") if "recompute_adv" in d else Static.recompute_adv,
        entropy=str(d.get("entropy", Static.entropy)),
        anneal_lr=flag("anneal_lr"),
        adaptive_beta=flag("adaptive_beta"),
        eval_every=None if d.get("eval_every") is None else num("eval_every", int),
        eval_episodes=num("eval_episodes", int),
    )
    # keys added after a run directory was written take their defaults (older config.yaml)
    hyper = Hyper(**{k: num(k) if k in d else getattr(Hyper(), k) for k in HYPER_FIELDS})
    per_algo = d.get("algo_hyper") or {}
    _check(isinstance(per_algo, dict), f"algo_hyper must be a mapping of algo: {{key: value}}, got {per_algo!r}")
    algo_hyper = tuple((str(a), hyper.replace(**{k: float(v) for k, v in (vals or {}).items()
                                                  if k in HYPER_FIELDS}))
                       for a, vals in per_algo.items())
    upc = d.get("updates_per_chunk")
    ckpt_every = d.get("checkpoint_every")
    mem = d.get("memory_limit_mb")
    cfg = Config(
        static=static,
        hyper=hyper,
        seeds=num("seeds", int),
        seed=num("seed", int),
        run_dir=d.get("run_dir"),
        runs_root=str(d.get("runs_root", "runs")),
        updates_per_chunk=None if upc is None else num("updates_per_chunk", int),
        progress=flag("progress"),
        checkpoint_every=None if ckpt_every is None else num("checkpoint_every", int),
        keep_checkpoints=num("keep_checkpoints", int) if "keep_checkpoints" in d else 3,
        overwrite=flag("overwrite") if "overwrite" in d else False,
        memory_limit_mb=None if mem is None else num("memory_limit_mb"),
        logger=str(d.get("logger", "csv")),
        algo_hyper=algo_hyper,
        raw=d,
    )
    return validate(cfg)


# ---- sweeps -------------------------------------------------------------------------------

# Keys that change shapes or code: swept as an outer loop of compiled programs.
SWEEP_STATIC = (
    "env", "num_envs", "num_steps", "epochs", "minibatches", "total_steps",
    "network.policy_hidden", "network.value_hidden", "network.activation", "network.std_type",
    "network.init_std", "network.squash", "network.init", "env.backend", "env.episode_length",
    "env.reset_mode", "normalize_obs", "obs_norm_update", "unroll_length", "recompute_adv", "entropy", "anneal_lr",
    "adaptive_beta",
)
SWEEP_TRACED = HYPER_FIELDS  # vmapped inside one program
# The algo: rows of one program too (each row selects its surrogate), its values algo ids.
SWEEP_ALGO = "algo"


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
    import glob

    import yaml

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
    import difflib

    last: dict[str, str] = {}
    for k in keys:
        last.setdefault(k.rsplit(".", 1)[-1], k)
    out = difflib.get_close_matches(key, keys, n=3, cutoff=0.6)
    out += [last[m] for m in difflib.get_close_matches(key.rsplit(".", 1)[-1], list(last), n=3, cutoff=0.6)]
    initials = "".join(w[0] for w in re.split(r"[._]+", key) if w)
    out += [k for k in keys if len(initials) > 1 and k.rsplit(".", 1)[-1] == initials]
    return list(dict.fromkeys(out))[:3]


def check_override(o: str) -> None:
    """``ConfigError`` (one line: what is wrong, what is allowed) for an override Hydra would
    answer with its own messages: no ``=``, no key, dashes, ``+``/``~``, an unknown key (with
    the closest valid keys), a mapping instead of a leaf, or a value it cannot parse."""
    key, sep, value = o.partition("=")
    if o.startswith("-"):
        bare = o.lstrip("-")
        raise ConfigError(f"{o!r}: options are key=value without dashes, e.g. "
                          f"{bare if sep else bare + '=VALUE'}")
    _check(bool(sep), f"override {o!r} is not of the form key=value")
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
        raise ConfigError(f"cannot parse the value of {o!r} ({_first_line(e)}); a value is a number, "
                          "true/false, null, a string or a list such as [64,64]") from None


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
    for o in overrides:
        check_override(o)
        key, _, value = o.partition("=")
        if key.startswith("sweep."):
            sweeps.append(o)
            continue
        if key.startswith("algo_hyper."):
            per_algo.append(o)
            continue
        group = key
        if group in GROUPS and value not in available(group):
            if group == "env" and value in ALIASES:
                # a source or paper id (CartPole-v1, CheetahRun, ...) -> its YAML's short name
                o = f"{key}={ALIASES[value]}"
            elif group == "algo" and value in surrogates.NOT_IMPLEMENTED:
                raise ConfigError(f"algo={value}: {surrogates.NOT_IMPLEMENTED[value]}")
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


def to_dict(cfg: Config) -> dict:
    """A JSON-able view of the resolved configuration (for the run directory)."""
    return {
        "static": dataclasses.asdict(cfg.static),
        "hyper": {k: float(getattr(cfg.hyper, k)) for k in HYPER_FIELDS},
        "seeds": cfg.seeds,
        "seed": cfg.seed,
        "run_dir": cfg.run_dir,
        "updates_per_chunk": cfg.updates_per_chunk,
        "checkpoint_every": cfg.checkpoint_every,
        "keep_checkpoints": cfg.keep_checkpoints,
        "sweep": {k: list(v) for k, v in cfg.sweep},
        "static_sweep": {k: [list(x) if isinstance(x, tuple) else x for x in v] for k, v in cfg.static_sweep},
        "program": {k: list(v) if isinstance(v, tuple) else v for k, v in cfg.program},
        "algo_hyper": {a: {k: float(getattr(h, k)) for k in HYPER_FIELDS} for a, h in cfg.algo_hyper},
        "logger": cfg.logger,
        "yaml": cfg.raw,
    }
