"""Throughput benchmark: ``python -m overlap_jax.bench [--envs humanoid,ant,cheetah_run] ...``.

Measures, in one process on whatever accelerator JAX sees, per env:

* **ceiling** -- raw env-step throughput of our ``VecEnv`` (same ``num_envs``, same auto-reset)
  under ``lax.scan``, stepping with actions sampled from the trainer's own *initial* policy
  (actor forward + sample + ``env.step``; no learning). MJX solver cost depends on the state, so
  uniform random actions would not be a fair ceiling.
* **peer** -- ``brax.training.agents.ppo.train`` on the same env (Brax env with
  ``backend=mjx``; Playground env with ``impl=jax`` and Playground's
  ``wrap_for_brax_training``) with hyperparameters matched to ours (``peer_kwargs``).
* **ours** -- the compiled, seed-vmapped ``Trainer.update_chunk`` of each ``--algos`` entry,
  with 1 seed and ``--seeds`` seeds, timed over ``--updates`` updates after compilation.

Every throughput excludes compilation; every timed region ends with ``block_until_ready`` (or
a ``device_get`` of its outputs), so it contains the device work. Results go to a JSON file
(``--out``) with versions, device and date; a Markdown table (``render_markdown``, for
BENCHMARKS.md) is printed last.

Example (tiny, CPU)::

    python -m overlap_jax.bench --envs inverted_pendulum --seeds 2 --updates 2 \\
        --peer-steps 20000 --override num_envs=8 --override num_steps=16 --override minibatches=2
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime as _dt
import functools
import json
import math
import os
import sys
import time
from typing import Any, Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from overlap_jax.run import config as config_lib
from overlap_jax.core import cores
from overlap_jax.run import checks, devices, program, rows as rows_lib, runs
from overlap_jax.run.schema import Config
from overlap_jax.core.options import ConfigError, Static
from overlap_jax.envs import env_info, make_env
from overlap_jax.core.trainer import Trainer

DEFAULT_ENVS = ("humanoid", "ant", "cheetah_run")
DEFAULT_ALGOS = ("ppo", "bppo")
DEFAULT_PEER_STEPS = 5_000_000
PARTS = ("ceiling", "ceiling_n", "ours", "peer")

# Brax PPO unroll_length per env (brax's / playground's tuned layouts); ours
# num_steps = unroll_length * (batch_size * num_minibatches / num_envs).
PEER_UNROLL: dict[str, int] = {
    "ant": 5,
    "humanoid": 10,
    "halfcheetah": 20,
    "inverted_pendulum": 5,
    "cheetah_run": 30,
    "cartpole_swingup": 30,
    "hopper_hop": 30,
    "walker_walk": 30,
    "humanoid_walk": 30,
}
DEFAULT_UNROLL = 10

PEER_NOTES = (
    "Matched: num_envs, batch layout (unroll_length x batch_size x num_minibatches = num_envs x "
    "num_steps), num_updates_per_batch = epochs, network sizes and activation, obs "
    "normalisation, gamma, gae_lambda, lr, entropy, value coefficient, reward scaling, clip eps, "
    "max grad norm, time limit, no evaluation episodes on either side (ours eval_every=0 unless "
    "overridden, brax run_evals=False). Matched only where ours is configured so (the env YAML "
    "or --override): GAE over unroll_length-step segments recomputed per minibatch "
    "(unroll_length, recompute_adv), the normaliser updated before the SGD (obs_norm_update), "
    "lecun_uniform init (network.init), Adam's eps 1e-8 (adam_eps), constant lr (anneal_lr), "
    "the entropy bonus of the tanh-squashed action estimated at one sample (entropy=tanh_sample; "
    "ours by default: the pre-squash Gaussian's, exactly). "
    "Not matched: brax masks truncations in GAE (ours bootstraps V(final obs)), does not clip "
    "normalised observations (ours at +-10), and computes no overlap diagnostics (ours does)."
)

TABLE_COLUMNS = (
    "env", "algo", "seeds", "ceiling steps/s", "brax steps/s", "ours 1-seed steps/s",
    "ours N-seed steps/s", "ours/brax", "ours/ceiling", "N-seed/1-seed",
    "compile s (ceiling / brax / ours 1 / ours N)", "peak MiB",
)


# ---- helpers ------------------------------------------------------------------------------


def _device() -> jax.Device:
    return jax.devices()[0]


def peak_memory_bytes() -> int | None:
    """The device's peak bytes in use so far (process-wide, never reset), or None where the
    backend keeps no statistics (CPU)."""
    try:
        stats = _device().memory_stats()
    except Exception:  # some backends raise instead of returning None
        return None
    if not stats:
        return None
    v = stats.get("peak_bytes_in_use", stats.get("bytes_in_use"))
    return None if v is None else int(v)


def program_bytes(compiled: Any) -> int | None:
    """Device memory one compiled program needs (arguments + outputs + temporaries - aliased),
    from XLA's memory analysis; available on every backend."""
    try:
        m = compiled.memory_analysis()
    except Exception:
        return None
    if m is None:
        return None
    return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
               - m.alias_size_in_bytes)


def _finite_positive(x: Any) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def _ratio(a: Any, b: Any) -> float | None:
    if not (_finite_positive(a) and _finite_positive(b)):
        return None
    return float(a) / float(b)


def say(msg: str) -> None:
    """A progress line on stderr, ``[bench]``-prefixed (parity's too)."""
    print(f"[bench] {msg}", file=sys.stderr, flush=True)


def load_config(env: str, overrides: Sequence[str] = ()) -> Config:
    """``config.load(["env=<env>", "eval_every=0", *overrides])``; ``env``/``algo`` may not be
    overridden here (the benchmark sets them). Evaluation episodes are off unless an override
    turns them on: the peer runs with ``run_evals=False``, so both sides time training alone
    (and ours then compiles without the evaluation's second copy of the env step)."""
    for o in overrides:
        key = o.partition("=")[0].lstrip("+~")
        if key in ("env", "algo"):
            raise ConfigError(f"--override {o!r}: use --envs / --algos to choose {key}")
    return config_lib.load([f"env={env}", "eval_every=0", *overrides])


def with_algo(cfg: Config, algo: str | None) -> Config:
    """``cfg`` with its algo replaced by ``algo`` (None: as it is), validated again."""
    if algo is None or algo == cfg.static.algo:
        return cfg
    return checks.validate(dataclasses.replace(cfg, static=dataclasses.replace(cfg.static, algo=algo)))


# ---- (a) the ceiling ----------------------------------------------------------------------


def prepare_ceiling(cfg: Config, seed: int | None = None) -> dict[str, Any]:
    """The ceiling's program (see ``ceiling``) lowered but not compiled, with its inputs: the
    trainer's initial state is built here (a small program of its own, timed into
    ``setup_time_s``); ``compile_prepared`` compiles it beside other programs."""
    s = cfg.static
    trainer = Trainer(s)
    hyper = cfg.hyper.as_arrays()
    key = jax.random.PRNGKey(cfg.seed if seed is None else seed)
    k_init, k_act = jax.random.split(key)

    def scan_steps(carry, params, stats):
        def step(c, _):
            vs, k, core = c  # core: a recurrent actor's state (None: feed-forward)
            k, k_a = jax.random.split(k)
            action, core = trainer.act_step(params, stats, vs.obs, core, k_a)
            vs, out = trainer.env.step(vs, action)
            if core is not None:
                core = cores.reset(core, out.terminated | out.truncated)
            return (vs, k, core), jnp.sum(out.reward)

        carry, rewards = jax.lax.scan(step, carry, None, length=s.num_steps)
        return carry, jnp.sum(rewards)

    t0 = time.perf_counter()
    state = jax.jit(trainer.init)(k_init, hyper)
    carry = (state.env_state, k_act, trainer.actor_state(s.num_envs))
    jax.block_until_ready(carry)
    lowered = jax.jit(scan_steps, donate_argnums=0).lower(carry, state.params, state.obs_stats)
    return {"cfg": cfg, "lowered": (lowered,), "inputs": (carry, state.params, state.obs_stats),
            "setup_time_s": time.perf_counter() - t0}


def ceiling(cfg: Config, repeats: int = 3, warmup: int = 1, seed: int | None = None,
            prepared: dict[str, Any] | None = None) -> dict[str, Any]:
    """Env steps/s of ``num_envs`` auto-resetting envs under ``lax.scan`` over ``num_steps``,
    acting with the trainer's initial policy (actor forward, sample, ``VecEnv.step``).

    The scan is compiled once (or taken from ``prepared``, see ``prepare_ceiling``);
    ``warmup`` untimed calls, then ``repeats`` timed calls, each carrying the env state
    (donated) into the next. ``compile_time_s`` includes building the initial state."""
    p = prepared
    if p is None:
        p = prepare_ceiling(cfg, seed)
        compile_prepared([p])
    s = cfg.static
    (compiled,) = _compiled(p)
    carry, params, stats = p["inputs"]
    compile_time = p["setup_time_s"] + p["compile_time_s"]

    for _ in range(warmup):
        carry, total = compiled(carry, params, stats)
    jax.block_until_ready((carry, total) if warmup else carry)

    t1 = time.perf_counter()
    for _ in range(repeats):
        carry, total = compiled(carry, params, stats)
    jax.block_until_ready((carry, total))
    elapsed = time.perf_counter() - t1

    steps = repeats * s.num_envs * s.num_steps
    return {
        "env": s.env,
        "num_envs": s.num_envs,
        "num_steps": s.num_steps,
        "repeats": repeats,
        "env_steps": steps,
        "time_s": elapsed,
        "env_steps_per_sec": steps / elapsed,
        "compile_time_s": compile_time,
        "compile_concurrency": p.get("compile_concurrency", 1),
        "reward_sum_last": float(total),
        "program_bytes": program_bytes(compiled),
        "peak_bytes": peak_memory_bytes(),
    }


# ---- (b) the peer: brax PPO ---------------------------------------------------------------


def peer_layout(static: Static) -> dict[str, int]:
    """Brax PPO's batch layout for our ``num_envs x num_steps`` batch, ``minibatches`` and
    ``epochs``: ``unroll_length`` is ours where set, else from ``PEER_UNROLL`` (the largest value
    <= it that divides the batch evenly), ``batch_size = num_envs * num_steps / (unroll_length *
    num_minibatches)``."""
    want = static.unroll_length or PEER_UNROLL.get(static.env, DEFAULT_UNROLL)
    for u in range(min(want, static.num_steps), 0, -1):
        if static.num_steps % u == 0 and (static.num_envs * static.num_steps // u) % static.minibatches == 0:
            break
    else:  # pragma: no cover  (u = 1 always fits a validated config)
        raise ValueError(f"no brax unroll_length fits num_steps={static.num_steps}")
    batch_size = static.num_envs * static.num_steps // (u * static.minibatches)
    assert batch_size * u * static.minibatches == static.batch_size
    return {
        "num_envs": static.num_envs,
        "unroll_length": u,
        "unroll_length_preferred": want,
        "batch_size": batch_size,
        "num_minibatches": static.minibatches,
        "num_updates_per_batch": static.epochs,
    }


def peer_kwargs(cfg: Config) -> dict[str, Any]:
    """The ``brax.training.agents.ppo.train`` keyword arguments matching ``cfg`` (JSON-able;
    the network factory is built from ``network``)."""
    s, h = cfg.static, cfg.hyper
    layout = peer_layout(s)
    episode_length = make_env(s.env, s.env_backend, s.episode_length).spec.max_episode_steps
    if s.episode_length:
        episode_length = s.episode_length
    network = {
        "policy_hidden_layer_sizes": list(s.policy_hidden),
        "value_hidden_layer_sizes": list(s.value_hidden),
        "activation": s.activation,
        # ours tanh + state std == brax tanh_normal (softplus std head); otherwise a Gaussian
        "distribution_type": "tanh_normal" if s.squash == "tanh" else "normal",
    }
    if s.squash != "tanh":
        network.update(noise_std_type="log", init_noise_std=float(s.init_std),
                       state_dependent_std=s.std_type == "state")
    return {
        "num_envs": layout["num_envs"],
        "unroll_length": layout["unroll_length"],
        "batch_size": layout["batch_size"],
        "num_minibatches": layout["num_minibatches"],
        "num_updates_per_batch": layout["num_updates_per_batch"],
        "episode_length": int(episode_length),
        "action_repeat": 1,
        "normalize_observations": bool(s.normalize_obs),
        "discounting": float(h.gamma),
        "gae_lambda": float(h.gae_lambda),
        "learning_rate": float(h.lr),
        "entropy_cost": float(h.ent_coef),
        "vf_loss_coefficient": float(h.vf_coef),
        "reward_scaling": float(h.reward_scale),
        "clipping_epsilon": float(h.clip_eps),
        "max_grad_norm": float(h.max_grad_norm),
        "network": network,
    }


@contextlib.contextmanager
def device_put_replicated_shim():
    """Provide ``jax.device_put_replicated`` (removed from JAX, still called by brax 0.14.2's
    PPO) for the duration of the block only: the pytree is stacked along a new leading axis of
    size ``len(devices)`` and placed with one slice per device, sharded over a mesh axis named
    ``"i"`` -- the layout brax's ``pmap(training_epoch)`` returns, so its second call reuses the
    first call's executable (with a plain single-device ``device_put`` it compiled twice).
    Restores JAX afterwards."""
    if hasattr(jax, "device_put_replicated"):
        yield
        return

    def device_put_replicated(x, devices):
        devices = list(devices)
        n = len(devices)
        mesh = jax.sharding.Mesh(np.array(devices), ("i",))
        sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("i"))
        return jax.tree.map(lambda a: jax.device_put(jnp.stack([jnp.asarray(a)] * n), sharding), x)

    jax.device_put_replicated = device_put_replicated
    try:
        yield
    finally:
        del jax.device_put_replicated


def _peer_env(static: Static):
    """The peer's environment and ``wrap_env_fn`` (None: brax's default training wrapper)."""
    info = env_info(static.env)
    if info.source == "brax":
        from brax import envs as brax_envs  # ~4.5 s; imports mujoco: Brax envs only (see envs/brax.py)

        return brax_envs.get_environment(info.env_id, backend=static.env_backend or "mjx"), None
    if info.source == "playground":
        from mujoco_playground import registry, wrapper  # ~4.5 s; imports mujoco: Playground envs only

        env = registry.load(info.env_id, config_overrides={"impl": static.env_backend or "jax"})
        return env, wrapper.wrap_for_brax_training
    raise ValueError(f"env={static.env} is a {info.source} env; brax PPO needs a brax or playground env")


def scalar_metrics(metrics: dict[str, Any]) -> dict[str, float]:
    """The entries of a brax metrics dict that are scalars, as floats."""
    out = {}
    for k, v in metrics.items():
        try:
            out[k] = float(np.asarray(v))
        except (TypeError, ValueError):
            pass
    return out


def _activation(name: str) -> Callable:
    return {"tanh": nn.tanh, "relu": nn.relu, "silu": nn.swish, "elu": nn.elu}[name]


def brax_ppo_train(cfg: Config, steps: int, seed: int, num_evals: int, progress: Callable,
                   run_evals: bool = False, num_eval_envs: int | None = None,
                   deterministic_eval: bool = False) -> None:
    """Run ``brax.training.agents.ppo.train`` on ``cfg``'s env with the matched keyword arguments
    (``peer_kwargs``) and network, single device, ``progress(num_steps, metrics)`` as brax's
    ``progress_fn``; the ``device_put_replicated`` shim is active only inside."""
    # brax's PPO (heavy, imports mujoco): only the peer run needs it (not with --skip-peer)
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    kw = peer_kwargs(cfg)
    net = kw["network"]
    factory = functools.partial(
        ppo_networks.make_ppo_networks,
        **{**{k: v for k, v in net.items() if k != "activation"},
           "policy_hidden_layer_sizes": tuple(net["policy_hidden_layer_sizes"]),
           "value_hidden_layer_sizes": tuple(net["value_hidden_layer_sizes"]),
           "activation": _activation(net["activation"])})
    env, wrap_fn = _peer_env(cfg.static)
    with device_put_replicated_shim():
        ppo.train(
            environment=env,
            num_timesteps=int(steps),
            max_devices_per_host=1,
            wrap_env=True,
            wrap_env_fn=wrap_fn,
            network_factory=factory,
            seed=int(seed),
            num_evals=num_evals,
            run_evals=run_evals,
            num_eval_envs=num_eval_envs or cfg.static.num_envs,
            deterministic_eval=deterministic_eval,
            progress_fn=progress,
            **{k: v for k, v in kw.items() if k != "network"},
        )


def peer(cfg: Config, steps: int = DEFAULT_PEER_STEPS, seed: int | None = None,
         num_evals: int = 3) -> dict[str, Any]:
    """Brax PPO env steps/s on ``cfg``'s env with matched hyperparameters (``peer_kwargs``).

    Runs with ``run_evals=False`` and ``num_evals`` (>= 3), so ``progress_fn`` is called right
    after each of ``num_evals - 1`` training epochs (brax times each epoch itself, after
    ``block_until_ready``, as ``training/sps``). The first epoch contains the compilation; the
    steps/s is (steps of the later epochs) / (wall time from the first to the last
    ``progress_fn`` call). ``steps`` is the total budget (``num_timesteps``)."""
    if num_evals < 3:
        raise ValueError("num_evals must be >= 3 (the first epoch includes compilation)")
    kw = peer_kwargs(cfg)
    calls: list[tuple[float, int, dict[str, float]]] = []

    def progress(num_steps, metrics):
        t = time.perf_counter()
        calls.append((t, int(num_steps), scalar_metrics(metrics)))

    t0 = time.perf_counter()
    brax_ppo_train(cfg, steps, cfg.seed if seed is None else seed, num_evals, progress)
    total_time = time.perf_counter() - t0
    if len(calls) < 2:
        raise RuntimeError(f"brax PPO called progress_fn {len(calls)} times; need >= 2")
    (t_first, n_first, m_first), (t_last, n_last, m_last) = calls[0], calls[-1]
    timed_steps = n_last - n_first
    elapsed = t_last - t_first
    epoch_time = elapsed / (len(calls) - 1)
    return {
        "env": cfg.static.env,
        "kwargs": kw,
        "num_timesteps": int(steps),
        "env_steps": timed_steps,
        "time_s": elapsed,
        "env_steps_per_sec": timed_steps / elapsed,
        # brax's own per-epoch timing of the last epoch (training only)
        "brax_training_sps": m_last.get("training/sps"),
        "brax_training_sps_first_epoch": m_first.get("training/sps"),
        # everything before the first progress_fn call (env reset, init, compile) minus one
        # compile-free epoch
        "compile_time_s": max(0.0, (t_first - t0) - epoch_time),
        "total_time_s": total_time,
        "progress_calls": [(n, t - t0) for t, n, _ in calls],
        "notes": PEER_NOTES,
        "program_bytes": None,
        "peak_bytes": peak_memory_bytes(),
    }


# ---- (c) ours -----------------------------------------------------------------------------


def prepare_ours(cfg: Config, seeds: int, algo: str | None = None, chunk: int = 1) -> dict[str, Any]:
    """Our training program exactly as the CLI runs it (``program.build``: the same object, so
    the same compiled executables, for the same config, chunk and row count), with its row
    inputs (``seeds`` seeds as rows, padded to the device count and placed as the CLI places
    them), lowered but not compiled: ``compile_prepared`` compiles several of these at once.
    Evaluation (``--override eval_every=N``) is the CLI's too: its own program, called at the
    evaluated chunks."""
    cfg = dataclasses.replace(with_algo(cfg, algo), seeds=seeds, sweep=(), program=())
    prog = program.build(cfg.static, chunk)
    keys, hyper = prog.place(*rows_lib.row_inputs(cfg, rows_lib.rows(cfg)))
    lowered = () if prog.is_compiled(keys.shape[0]) else prog.lower(keys, hyper)
    return {"cfg": cfg, "seeds": seeds, "chunk": chunk, "keys": keys, "hyper": hyper,
            "program": prog, "lowered": lowered}


def compile_prepared(preps: Sequence[dict[str, Any]], threads: int = 8) -> None:
    """Compile every prepared program (``prepare_ours``: the CLI's init, chunk and evaluation;
    ``prepare_ceiling``: the scan) concurrently with ``program.compile_lowered``. Each gets
    ``compiled`` and ``compile_time_s`` (the longest of its compiles, timed inside its thread,
    so it includes contention with the others; ``compile_concurrency`` says how many preps
    compiled at once; 0 s where the program was already compiled in this process). A failed
    compile is kept as ``compile_error`` (raised when that program is measured), so one broken
    program does not stop the others. A ``prepare_ours`` program's executables are kept by its
    ``Program``, where the CLI finds them."""
    jobs = [(i, j) for i, p in enumerate(preps) for j in range(len(p["lowered"]))]
    timed = program.compile_lowered([preps[i]["lowered"][j] for i, j in jobs], threads)
    done = dict(zip(jobs, timed))
    for i, p in enumerate(preps):
        mine = [done[(i, j)] for j in range(len(p["lowered"]))]
        p["compile_error"] = next((t.result for t in mine if isinstance(t.result, Exception)), None)
        p["compile_time_s"] = max((t.seconds for t in mine), default=0.0)
        p["compile_concurrency"] = len(preps)
        prog = p.get("program")
        if prog is None:
            p["compiled"] = tuple(t.result for t in mine)
        elif p["compile_error"] is None:
            p["compiled"] = prog.adopt(p["keys"].shape[0], mine) if mine else prog.compiled(p["keys"], p["hyper"])


def _compiled(prep: dict[str, Any]) -> tuple:
    """A prep's compiled programs, or its ``compile_error`` raised."""
    if prep.get("compile_error") is not None:
        raise prep["compile_error"]
    return prep["compiled"]


def ours(cfg: Config, seeds: int, algo: str | None = None, updates: int = 5, chunk: int = 1,
         warmup: int = 1, prepared: dict[str, Any] | None = None) -> dict[str, Any]:
    """Env steps/s of our training program with ``seeds`` seeds as rows, as the CLI runs it:
    ``Program.chunk`` of ``chunk`` updates (state donated, metrics fetched to the host after
    each call, the evaluation program where one is due). Compiled first (timed separately; or
    taken from ``prepared``, see ``compile_prepared``), then ``warmup`` untimed chunks, then
    ``ceil(updates / chunk)`` timed chunks."""
    p = prepared
    if p is None:
        p = prepare_ours(cfg, seeds, algo, chunk)
        compile_prepared([p])
    cfg, chunk, hyper, prog = p["cfg"], p["chunk"], p["hyper"], p["program"]
    s = cfg.static
    compiled = _compiled(p)
    n_chunks = max(1, -(-updates // chunk))
    state = compiled.init(p["keys"], hyper)
    done = 0

    def call(state):
        nonlocal done
        state, metrics = prog.chunk(compiled, state, hyper, done // chunk)
        done += chunk
        return state, devices.unpad(metrics, seeds)

    for _ in range(warmup):
        state, metrics = call(state)
    jax.block_until_ready(state)

    t1 = time.perf_counter()
    for _ in range(n_chunks):
        state, metrics = call(state)
    jax.block_until_ready(state)
    elapsed = time.perf_counter() - t1

    ret = np.asarray(metrics["episode_return"])
    steps = n_chunks * chunk * s.batch_size * seeds
    return {
        "env": s.env,
        "algo": s.algo,
        "seeds": seeds,
        "updates": n_chunks * chunk,
        "chunk": chunk,
        "batch_size": s.batch_size,
        "env_steps": steps,
        "time_s": elapsed,
        "env_steps_per_sec": steps / elapsed,
        "env_steps_per_sec_per_seed": steps / seeds / elapsed,
        "compile_time_s": p["compile_time_s"],
        "compile_concurrency": p.get("compile_concurrency", 1),
        "metrics_finite": bool(all(np.all(np.isfinite(np.asarray(metrics[k]))) for k in prog.trainer.metric_names)),
        "episode_return_last": [float(x) for x in ret[:, -1]],
        "program_bytes": program_bytes(compiled.step),
        "peak_bytes": peak_memory_bytes(),
    }


# ---- ratios, table, metadata --------------------------------------------------------------


def _sps(d: Any) -> float | None:
    return d.get("env_steps_per_sec") if isinstance(d, dict) else None


def ratios(env_result: dict[str, Any]) -> dict[str, dict[str, float | None]]:
    """Per algo: ours(1 seed)/brax, ours(1 seed)/ceiling, ours(N seeds, total)/ours(1 seed),
    all from the measured ``env_steps_per_sec``. None where a side is missing."""
    out = {}
    peer_sps = _sps(env_result.get("peer"))
    ceil_sps = _sps(env_result.get("ceiling"))
    for algo, by_seeds in (env_result.get("ours") or {}).items():
        one = _sps(by_seeds.get("1"))
        n_keys = [k for k in by_seeds if k != "1"]
        many = _sps(by_seeds[max(n_keys, key=int)]) if n_keys else None
        out[algo] = {
            "ours_vs_brax": _ratio(one, peer_sps),
            "ours_vs_ceiling": _ratio(one, ceil_sps),
            "nseed_vs_1seed": _ratio(many, one),
        }
    return out


def metadata(argv: Sequence[str] | None = None, module: str = "overlap_jax.bench") -> dict[str, Any]:
    d = _device()
    return {
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "device": str(d),
        "device_kind": getattr(d, "device_kind", None),
        "platform": d.platform,
        "device_count": jax.device_count(),
        "versions": runs.versions(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),  # e.g. command buffers change the timings
        "command": " ".join([sys.executable.rsplit("/", 1)[-1], "-m", module,
                             *(sys.argv[1:] if argv is None else argv)]),
        "notes": ("env_steps_per_sec excludes compilation. peak_bytes is the device's "
                  "process-wide peak so far (memory_stats; None on CPU), so it accumulates "
                  "over measurements in run order; program_bytes is XLA's memory analysis of "
                  "that measurement's compiled program."),
    }


def _fmt_num(x: Any) -> str:
    if not isinstance(x, (int, float)) or not math.isfinite(x):
        return "–"
    if abs(x) >= 100:
        return f"{x:,.0f}"
    return f"{x:.3g}"


def _fmt_ratio(x: Any) -> str:
    return "–" if not isinstance(x, (int, float)) else f"{x:.2f}"


def _fmt_s(x: Any) -> str:
    return "–" if not isinstance(x, (int, float)) else f"{x:.1f}"


def _peak_mib(env_result: dict[str, Any]) -> str:
    peaks = []
    for d in [env_result.get("ceiling"), env_result.get("peer")] + [
            r for by in (env_result.get("ours") or {}).values() for r in by.values()]:
        if isinstance(d, dict) and isinstance(d.get("peak_bytes"), int):
            peaks.append(d["peak_bytes"])
    return f"{max(peaks) / 2**20:,.0f}" if peaks else "n/a"


def table_rows(results: dict[str, Any]) -> list[list[str]]:
    """One row per (env, algo), cells in ``TABLE_COLUMNS`` order."""
    rows = []
    for env, r in results["envs"].items():
        rat = r.get("ratios") or ratios(r)
        ceil_d, peer_d = r.get("ceiling"), r.get("peer")
        for algo, by_seeds in (r.get("ours") or {"–": {}}).items():
            one = by_seeds.get("1")
            n_keys = [k for k in by_seeds if k != "1"]
            n = max(n_keys, key=int) if n_keys else None
            many = by_seeds.get(n) if n else None
            a = rat.get(algo, {})
            comp = " / ".join(_fmt_s(d.get("compile_time_s") if isinstance(d, dict) else None)
                              for d in (ceil_d, peer_d, one, many))
            rows.append([
                env, algo, str(n or 1), _fmt_num(_sps(ceil_d)), _fmt_num(_sps(peer_d)),
                _fmt_num(_sps(one)), _fmt_num(_sps(many)),
                _fmt_ratio(a.get("ours_vs_brax")), _fmt_ratio(a.get("ours_vs_ceiling")),
                _fmt_ratio(a.get("nseed_vs_1seed")), comp, _peak_mib(r),
            ])
    return rows


def render_markdown(results: dict[str, Any]) -> str:
    """The results as a Markdown table (for BENCHMARKS.md), with a line on device/versions."""
    meta = results.get("meta", {})
    v = meta.get("versions", {})
    lines = [
        f"Device: {meta.get('device_kind') or meta.get('device', '?')} ({meta.get('platform', '?')}); "
        f"jax {v.get('jax', '?')}, brax {v.get('brax', '?')}; {meta.get('date', '')}. "
        "Env steps/s exclude compilation; ours/brax and ours/ceiling use 1 seed; "
        "N-seed/1-seed compares total steps/s.",
        "",
        "| " + " | ".join(TABLE_COLUMNS) + " |",
        "|" + "|".join("---" for _ in TABLE_COLUMNS) + "|",
    ]
    lines += ["| " + " | ".join(row) + " |" for row in table_rows(results)]
    errors = [(env, what, msg) for env, r in results["envs"].items()
              for what, msg in (r.get("errors") or {}).items()]
    if errors:
        lines.append("")
        lines += [f"- {env} {what}: {msg}" for env, what, msg in errors]
    return "\n".join(lines)


# ---- driver -------------------------------------------------------------------------------


def bench_env(env: str, overrides: Sequence[str] = (), seeds: int = 9,
              algos: Sequence[str] = DEFAULT_ALGOS, updates: int = 5, chunk: int = 1,
              peer_steps: int = DEFAULT_PEER_STEPS, skip_peer: bool = False,
              ceiling_repeats: int = 3, log: Callable[[str], None] = say,
              parts: Sequence[str] = PARTS) -> dict[str, Any]:
    """The measurements of ``parts`` for one env; a failing one is recorded under ``errors``."""
    cfg = load_config(env, overrides)
    out: dict[str, Any] = {"config": config_lib.to_dict(cfg), "ceiling": None, "ceiling_n": None, "peer": None,
                           "ours": {}, "errors": {}}
    out["config"].pop("yaml", None)

    def attempt(name, fn, report=True):
        try:
            res = fn()
        except Exception as e:  # keep going: one broken measurement should not lose the rest
            msg = f"{type(e).__name__}: {str(e).strip().splitlines()[0] if str(e).strip() else ''}"
            out["errors"][name] = msg
            log(f"{env} {name}: FAILED {msg}")
            return None
        if report:
            log(f"{env} {name}: {res['env_steps_per_sec']:,.0f} env steps/s "
                f"(compile {res['compile_time_s']:.1f}s)")
        return res

    # Programs are lowered first, then compiled together: the first of ours (algo[0], 1 seed)
    # alone, as the CLI compiles, so its compile time is the one a user waits for; then the
    # rest of ours and the ceilings concurrently (their compile times include that contention).
    seed_counts = [1] if seeds == 1 else [1, seeds]
    ceilings = {}
    if "ceiling" in parts:
        ceilings["ceiling"] = cfg
    if "ceiling_n" in parts and seeds > 1:
        # the env alone at the N-seed run's batch (seeds x num_envs envs): what bounds the
        # N-seed / 1-seed ratio from the env side
        ceilings["ceiling_n"] = dataclasses.replace(
            cfg, static=dataclasses.replace(cfg.static, num_envs=seeds * cfg.static.num_envs))
    label = {"ceiling": "ceiling", "ceiling_n": f"ceiling x{seeds} envs"}
    preps: dict[Any, Any] = {}
    for name, c in ceilings.items():
        preps[name] = attempt(label[name], lambda c=c: prepare_ceiling(c), report=False)
    if "ours" in parts:
        for a in algos:
            for n in seed_counts:
                preps[(a, n)] = prepare_ours(cfg, n, a, chunk)
    preps = {k: p for k, p in preps.items() if p is not None}
    first = [k for k in preps if k not in ceilings][:1]
    t = time.perf_counter()
    compile_prepared([preps[k] for k in first])
    compile_prepared([p for k, p in preps.items() if k not in first])
    log(f"{env}: {len(preps)} programs compiled in {time.perf_counter() - t:.1f}s")
    for name, c in ceilings.items():
        if name in preps:
            out[name] = attempt(label[name], lambda: ceiling(c, repeats=ceiling_repeats, prepared=preps[name]))
            preps[name] = None
    for algo in algos if "ours" in parts else ():
        out["ours"][algo] = {}
        for n in seed_counts:
            res = attempt(f"ours {algo} seeds={n}",
                          lambda: ours(cfg, n, algo=algo, updates=updates, chunk=chunk,
                                       prepared=preps[(algo, n)]))
            preps[(algo, n)] = None  # free its executables and buffers
            if res is not None:
                out["ours"][algo][str(n)] = res
    if skip_peer or "peer" not in parts:
        out["peer"] = None
        out["peer_skipped"] = True
    else:
        out["peer"] = attempt("brax ppo", lambda: peer(cfg, steps=peer_steps))
    out["ratios"] = ratios(out)
    return out


def run(envs: Sequence[str] = DEFAULT_ENVS, overrides: Sequence[str] = (), seeds: int = 9,
        algos: Sequence[str] = DEFAULT_ALGOS, updates: int = 5, chunk: int = 1,
        peer_steps: int = DEFAULT_PEER_STEPS, skip_peer: bool = False, ceiling_repeats: int = 3,
        argv: Sequence[str] | None = None, log: Callable[[str], None] = say,
        parts: Sequence[str] = PARTS, out: str | None = None) -> dict[str, Any]:
    """Benchmark every env; returns ``{"meta": ..., "envs": {env: ...}}`` (also written to
    ``out`` after each env, so a run stopped part-way keeps what it measured)."""
    results = {"meta": metadata(argv), "settings": {
        "envs": list(envs), "overrides": list(overrides), "seeds": seeds, "algos": list(algos),
        "updates": updates, "chunk": chunk, "peer_steps": peer_steps, "skip_peer": skip_peer,
        "ceiling_repeats": ceiling_repeats, "parts": list(parts)}, "envs": {}}
    log(f"device {results['meta']['device']} ({results['meta']['platform']})")
    for env in envs:
        results["envs"][env] = bench_env(env, overrides, seeds, algos, updates, chunk, peer_steps,
                                         skip_peer, ceiling_repeats, log, parts)
        if out:
            write_json(results, out)
    return results


def _json_default(o: Any):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def write_json(results: dict[str, Any], path: str) -> None:
    with open(path, "w") as f:
        json.dump(results, f, indent=2, default=_json_default)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m overlap_jax.bench",
                                description="Throughput: env ceiling vs brax PPO vs overlap_jax.")
    p.add_argument("--envs", default=",".join(DEFAULT_ENVS), help="comma-separated env names")
    p.add_argument("--seeds", type=int, default=9, help="vmapped seeds for the N-seed run (1 always runs)")
    p.add_argument("--updates", type=int, default=5, help="our updates to time (after compile + 1 warm-up chunk)")
    p.add_argument("--chunk", type=int, default=1, help="updates per compiled chunk")
    p.add_argument("--algos", default=",".join(DEFAULT_ALGOS), help="comma-separated algos")
    p.add_argument("--peer-steps", type=int, default=DEFAULT_PEER_STEPS,
                   help="brax PPO num_timesteps (half is timed: the first epoch has the compile)")
    p.add_argument("--skip-peer", action="store_true", help="do not run brax PPO")
    p.add_argument("--parts", default=",".join(PARTS), help="comma-separated subset of " + ",".join(PARTS))
    p.add_argument("--ceiling-repeats", type=int, default=3, help="timed scans of num_steps for the ceiling")
    p.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="config override passed to config.load (repeatable)")
    p.add_argument("--out", default="bench_results.json", help="JSON results path")
    p.add_argument("--markdown", default=None, help="also write the Markdown table here")
    a = p.parse_args(argv)
    a.envs = [e.strip() for e in a.envs.split(",") if e.strip()]
    a.algos = [x.strip() for x in a.algos.split(",") if x.strip()]
    a.parts = [x.strip() for x in a.parts.split(",") if x.strip()]
    if not a.parts or set(a.parts) - set(PARTS):
        p.error(f"--parts must be a comma-separated subset of {','.join(PARTS)}")
    for name in ("seeds", "updates", "chunk", "peer_steps", "ceiling_repeats"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    if not a.envs:
        p.error("--envs is empty")
    if not a.algos:
        p.error("--algos is empty")
    return a


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    a = parse_args(argv)
    try:  # configuration errors before anything is compiled
        for env in a.envs:
            cfg = load_config(env, a.override)
            for algo in a.algos:
                with_algo(cfg, algo)
    except ConfigError as e:
        print(f"overlap_jax.bench: error: {e}", file=sys.stderr)
        return 2
    results = run(a.envs, a.override, a.seeds, a.algos, a.updates, a.chunk, a.peer_steps,
                  a.skip_peer, a.ceiling_repeats, argv, parts=a.parts, out=a.out)
    write_json(results, a.out)
    md = render_markdown(results)
    if a.markdown:
        with open(a.markdown, "w") as f:
            f.write(md + "\n")
    say(f"results written to {a.out}")
    print(md)
    return 1 if any(r["errors"] for r in results["envs"].values()) else 0


if __name__ == "__main__":
    sys.exit(main())
