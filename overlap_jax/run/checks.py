"""Validation: the checks that relate several options of a ``Config``, and ``validate``.

Each option's own declaration is checked by ``core.options.check_option``; what relates several
(minibatches divides the batch, a CNN torso fits the frame, ...) is the short list
``CROSS_CHECKS`` here (the env source's ``check_config`` among them), ending with the update
rule's own ``checks``. ``validate`` runs both; ``check_other_rules`` / ``check_other_sources``
check the values a mapping holds for the options its program does not read. Every failure is a
one-line ``ConfigError``.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from overlap_jax.core import cores, surrogates
from overlap_jax.core.networks import NATURE_MIN_SIZE, pooled_shape, torso_for
from overlap_jax.core.options import (HYPER_OPTIONS, STATIC_OPTIONS, ConfigError, all_source_options, check_option,
                                      checked_env_info, convert_option, first_line, lookup, require,
                                      source_options)
from overlap_jax.core.rules import registry
from overlap_jax.envs import ENVS, SOURCES
from overlap_jax.run.schema import HOST_OPTIONS, Config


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


def check_other_rules(d: dict, rule) -> None:
    """The values ``d`` holds for the other rules' options must be allowed too (config.yaml sets
    them all; a program reads only its rule's)."""
    for o in registry.all_options("static") + registry.all_options("traced"):
        found, v = lookup(d, o.yaml_key)
        if found and (rule is None or o.rule != rule.name):
            check_option(o, convert_option(o, v))


def check_other_sources(d: dict, env: str) -> None:
    """The values ``d`` holds for the other env sources' options must be allowed too (config.yaml
    sets them all; a program reads only its env's source's; ``_check_source`` then asks for null)."""
    source = checked_env_info(env).source
    for o in all_source_options():
        found, v = lookup(d, o.yaml_key)
        if found and o.source != source:
            check_option(o, convert_option(o, v))
