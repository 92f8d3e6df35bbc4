"""Command line: ``python -m overlap_jax.train [key=value ...]``.

Examples::

    python -m overlap_jax.train                                   # CartPole-v1, bppo, 4 seeds
    python -m overlap_jax.train env=humanoid algo=bppo seeds=9    # one program, 9 seeds
    python -m overlap_jax.train env=cheetah_run algo=btrpo beta=0.05

The host loop calls one compiled, seed-vmapped chunk of updates at a time, writes the metrics
of every chunk to the run directory and updates the progress bar. Configuration errors end
with one line on stderr and exit code 2, before anything is compiled.
"""

from __future__ import annotations

import functools
import os
import signal
import sys
import threading
import time
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from overlap_jax import config as config_lib
from overlap_jax import runs
from overlap_jax.config import Config, ConfigError


def chunk_size(num_updates: int, requested: int | None, reports: int = 20) -> int:
    """Updates per compiled call: the requested number, or the largest divisor of
    ``num_updates`` giving at least ``reports`` progress reports (so every chunk has the same
    shape and compiles once)."""
    if requested is not None:
        if num_updates % requested:
            raise ConfigError(f"updates_per_chunk={requested} does not divide num_updates={num_updates}")
        return requested
    target = max(1, num_updates // reports)
    return max(d for d in range(1, target + 1) if num_updates % d == 0)


def compile_concurrently(compile_init, compile_step, keys, hyper):
    """Compile the init and the chunk program at the same time (XLA compiles release the GIL;
    for MJX envs each takes tens of seconds), then run init: ``(state, compiled step)``.
    ``compile_init()`` / ``compile_step()`` return the compiled programs."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as ex:
        f_init = ex.submit(compile_init)
        f_step = ex.submit(compile_step)
        init_c, step_c = f_init.result(), f_step.result()
    state = init_c(keys, hyper)
    jax.block_until_ready(state)
    return state, step_c


class _Progress:
    """A tqdm bar on a terminal; one plain line per chunk otherwise (logs, CI, notebooks)."""

    def __init__(self, total: int, enabled: bool, log):
        self.total, self.enabled, self.log, self.done = total, enabled, log, 0
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="upd", dynamic_ncols=True, file=sys.stderr)

    def update(self, n: int, text: str) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
            self.bar.set_postfix_str(text)
        elif self.enabled:
            self.log(f"  update {self.done:>6}/{self.total} | {text}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _eval_summary(last_eval: dict[str, np.ndarray]) -> dict[str, Any]:
    """summary.json fields of the last evaluation (empty when evaluation is off)."""
    out: dict[str, Any] = {}
    for mode in ("det", "stoch") if last_eval else ():
        x = np.asarray(last_eval[f"eval_return_{mode}"], np.float32)
        out[f"final_eval_return_{mode}"] = [float(v) for v in x]
        out[f"final_eval_return_{mode}_mean"] = float(x.mean())
        out[f"final_eval_return_{mode}_iqm"] = runs.iqm(x)
    return out


def checkpoint_updates(num_updates: int, k: int, every: int | None) -> list[int]:
    """Update counts after which a checkpoint is written: the first chunk end at or past each
    multiple of ``every`` (None: a tenth of the run), and always the last update."""
    every = every or max(1, -(-num_updates // 10))
    out, due = [], every
    for end in range(k, num_updates + 1, k):
        if end >= due or end == num_updates:
            out.append(end)
            due = (end // every + 1) * every
    return out


class StopRequest:
    """While active, SIGINT / SIGTERM only set ``signal``; the host loop stops at the next chunk
    boundary (checkpoint, flush, exit 0). A second Ctrl-C interrupts at once."""

    def __init__(self) -> None:
        self.signal: str | None = None
        self._old: dict = {}

    def _handle(self, signum, frame) -> None:
        if self.signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum).name

    def __enter__(self) -> "StopRequest":
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def report_nonfinite(nonfinite: np.ndarray, first_update: int, seeds: Sequence[int],
                     failures: dict[str, dict], log) -> None:
    """Record (once per seed) the first update whose ``nonfinite`` bitmask is set; ``nonfinite``
    has shape [rows, K] for updates first_update+1 .. first_update+K."""
    from overlap_jax.trainer import NONFINITE_BITS

    for i in np.flatnonzero((nonfinite != 0).any(axis=1)):
        if str(i) in failures:
            continue
        j = int(np.argmax(nonfinite[i] != 0))
        mask, u = int(nonfinite[i, j]), first_update + j + 1
        what = [name for bit, name in NONFINITE_BITS.items() if mask & bit]
        failures[str(i)] = {"row": int(i), "seed": int(seeds[i]), "update": u, "quantity": what}
        log(f"overlap_jax: seed {seeds[i]}: non-finite {' and '.join(what)} at update {u}; this seed "
            f"stays frozen at its last good state (after update {u - 1}), the other seeds go on")


_COMPILED: dict = {}


@functools.lru_cache(maxsize=8)
def _trainer(static):
    """The Trainer and its jitted, seed-vmapped init for one static config (cached per process)."""
    from overlap_jax.trainer import Trainer

    trainer = Trainer(static)
    return trainer, jax.jit(jax.vmap(trainer.init, in_axes=(0, None)))


def _sig(tree) -> tuple:
    return jax.tree.structure(tree), tuple((x.shape, x.dtype) for x in jax.tree.leaves(tree))


def _compiled_init(static, keys, hyper):
    """The seed-vmapped init compiled for these shapes (cached per process)."""
    key = (static, "init", _sig(keys), _sig(hyper))
    if key not in _COMPILED:
        _COMPILED[key] = _trainer(static)[1].lower(keys, hyper).compile()
    return _COMPILED[key]


def _programs(static, k: int, state, hyper):
    """The compiled chunk program, shared by the runs of one process with the same static config
    and shapes (so a resumed run in the same process reuses the very program)."""
    key = (static, k, _sig(state), _sig(hyper))
    if key not in _COMPILED:
        trainer = _trainer(static)[0]
        step = jax.jit(jax.vmap(lambda st, h, u: trainer.update_chunk(st, h, k, u),
                                in_axes=(0, None, None)), donate_argnums=0)
        _COMPILED[key] = step.lower(state, hyper, jnp.zeros((), jnp.int32)).compile()
    return _COMPILED[key]


def run(cfg: Config, run_dir: str | None = None, log=print, resume: bool = False,
        stop_after: int | None = None) -> dict[str, Any]:
    """Train ``cfg.seeds`` seeds of ``cfg`` in one compiled program; returns the summary.

    With ``run_dir`` (already prepared, see ``runs.prepare``) the config, per-update metrics,
    checkpoints and summary are written there. ``resume=True`` continues ``run_dir`` from its
    latest checkpoint (metrics rows after it are dropped). SIGINT/SIGTERM, or ``stop_after``
    updates (for tests), stop the run at the next chunk boundary with a checkpoint.
    """
    with StopRequest() as stop:  # from the start: a signal during compilation stops after one chunk
        return _run(cfg, run_dir, log, resume, stop_after, stop)


def _run(cfg: Config, run_dir: str | None, log, resume: bool, stop_after: int | None,
         stop: StopRequest) -> dict[str, Any]:
    from overlap_jax import checkpoint
    from overlap_jax.trainer import EVAL_NAMES, METRIC_NAMES, seed_keys

    s = cfg.static
    hyper = cfg.hyper.as_arrays()
    seeds = list(range(cfg.seed, cfg.seed + cfg.seeds))
    keys = seed_keys(cfg.seed, cfg.seeds)
    k = chunk_size(s.num_updates, cfg.updates_per_chunk)
    n_chunks = s.num_updates // k
    ckpt_at = set(checkpoint_updates(s.num_updates, k, cfg.checkpoint_every)) if run_dir else set()
    log(f"overlap_jax: env={s.env} algo={s.algo} seeds={cfg.seeds} updates={s.num_updates} "
        f"(batch {s.num_envs}x{s.num_steps}={s.batch_size}, {k} per chunk) "
        f"device={jax.devices()[0].platform}")
    returns = np.zeros((cfg.seeds, s.num_updates), np.float32)
    failures: dict[str, dict] = {}
    last_eval: dict[str, np.ndarray] = {}
    start = 0

    t0 = time.perf_counter()
    abstract = jax.eval_shape(_trainer(s)[1], keys, hyper)
    if resume:
        if not run_dir:
            raise ConfigError("resume needs a run directory")
        state, meta = checkpoint.restore(run_dir, cfg, abstract)
        start = meta["update"]
        if start % k:
            raise ConfigError(f"checkpoint {meta['path']} is at update {start}, not at a chunk end "
                              f"of {k} updates (was updates_per_chunk changed?)")
        returns[:, :start] = np.asarray(meta["host"]["returns"], np.float32).reshape(cfg.seeds, start)
        failures = dict(meta["host"].get("failures", {}))
        last_eval = {n: np.asarray(v, np.float32) for n, v in meta["host"].get("last_eval", {}).items()}
        dropped = sum(runs.truncate_csv(os.path.join(run_dir, f), start) for f in runs.CSV_FILES)
        log(f"resuming {run_dir} from checkpoint {start} ({dropped} later csv rows dropped)")
    elif run_dir:
        runs.write_config(run_dir, cfg)
    if run_dir:
        log(f"run directory: {run_dir}")
        writer = runs.MetricsWriter(run_dir, METRIC_NAMES)
        eval_writer = runs.EvalWriter(run_dir, EVAL_NAMES)
    if resume:
        compiled = _programs(s, k, abstract, hyper)
    else:
        state, compiled = compile_concurrently(lambda: _compiled_init(s, keys, hyper),
                                               lambda: _programs(s, k, abstract, hyper), keys, hyper)
    compile_time = time.perf_counter() - t0

    def save(state, done):
        host = {"returns": returns[:, :done].tolist(), "failures": failures,
                "last_eval": {n: np.asarray(v).tolist() for n, v in last_eval.items()}}
        return checkpoint.save(run_dir, state, cfg, done, host)

    bar = _Progress(s.num_updates, cfg.progress, log)
    bar.done = start
    done, stopped = start, None
    t1 = time.perf_counter()
    try:
        for c in range(start // k, n_chunks):
            state, metrics = compiled(state, hyper, jnp.asarray(c * k, jnp.int32))
            metrics = jax.device_get(metrics)
            returns[:, c * k:(c + 1) * k] = metrics["episode_return"]
            report_nonfinite(np.asarray(metrics["nonfinite"]), c * k, seeds, failures, log)
            done = (c + 1) * k
            evals = runs.eval_rows(metrics, EVAL_NAMES)
            if run_dir:
                writer.append(seeds, c * k, s.batch_size, metrics)
                eval_writer.append(seeds, c * k, s.batch_size, metrics, evals)
            r = metrics["episode_return"][:, -1]
            sps = (done - start) * s.batch_size * cfg.seeds / (time.perf_counter() - t1)
            text = f"return {r.mean():.1f} ± {r.std():.1f}"
            if len(evals):
                last_eval = {n: metrics[n][:, evals[-1]] for n in EVAL_NAMES}
                e = last_eval["eval_return_det"]
                text += f" | eval {e.mean():.1f} ± {e.std():.1f}"
            bar.update(k, f"{text} | {sps:,.0f} steps/s")
            if stop.signal is None and stop_after is not None and done >= stop_after:
                stop.signal = "stop_after"
            if run_dir and (done in ckpt_at or (stop.signal and done < s.num_updates)):
                save(state, done)
            if stop.signal and done < s.num_updates:
                stopped = stop.signal
                break
    except runs.StorageError as e:
        last = checkpoint.latest(run_dir) if run_dir else None
        hint = f"; resume with: python -m overlap_jax.train resume={run_dir}" if last is not None else ""
        raise runs.StorageError(f"{e}{hint}") from None
    train_time = time.perf_counter() - t1
    bar.close()

    ran = max(1, done)
    window = max(1, min(10, ran // 10))
    final = returns[:, ran - window:ran].mean(axis=1)
    healthy = np.array([str(i) not in failures for i in range(cfg.seeds)])
    good = final[healthy] if healthy.any() else final
    env_steps = s.num_updates * s.batch_size
    steps_now = (done - start) * s.batch_size
    summary = {
        "env": s.env,
        "algo": s.algo,
        "seeds": seeds,
        "final_return": [float(x) for x in final],
        "final_return_mean": float(good.mean()),
        "final_return_std": float(good.std()),
        "final_return_iqm": runs.iqm(good),
        "final_window_updates": window,
        **_eval_summary(last_eval),
        "num_updates": s.num_updates,
        "updates_done": done,
        "interrupted": stopped is not None,
        "failed": sorted(failures.values(), key=lambda f: f["row"]),
        "resumed_from": start if resume else None,
        "checkpoint": (checkpoint.latest(run_dir) if run_dir else None),
        "env_steps_per_seed": env_steps,
        "env_steps_total": env_steps * cfg.seeds,
        "env_steps_per_sec": steps_now * cfg.seeds / max(train_time, 1e-9),
        "env_steps_per_sec_per_seed": steps_now / max(train_time, 1e-9),
        "compile_time_s": compile_time,
        "train_time_s": train_time,
        "device": str(jax.devices()[0]),
        "platform": jax.devices()[0].platform,
        "versions": runs.versions(),
        "command": runs.command_line(),
        "run_dir": run_dir,
    }
    if run_dir:
        runs.write_summary(run_dir, summary)
    if failures:
        log(f"failed seeds (excluded from mean/IQM): {', '.join(str(f['seed']) for f in summary['failed'])}")
    log(f"final return (mean of last {window} updates) per seed: "
        + " ".join(f"{x:.1f}" for x in final)
        + f" | mean {summary['final_return_mean']:.1f} IQM {summary['final_return_iqm']:.1f}")
    if last_eval:
        log(f"final eval return (deterministic, {s.eval_episodes} episodes) per seed: "
            + " ".join(f"{x:.1f}" for x in summary["final_eval_return_det"])
            + f" | mean {summary['final_eval_return_det_mean']:.1f} "
              f"IQM {summary['final_eval_return_det_iqm']:.1f}")
    log(f"{summary['env_steps_per_sec']:,.0f} env steps/s over {cfg.seeds} seeds "
        f"(compile {compile_time:.1f}s, train {train_time:.1f}s)")
    if run_dir:
        log(f"run directory: {run_dir}")
    if stopped:
        log(f"stopped by {stopped} after update {done}/{s.num_updates}; checkpoint "
            f"{summary['checkpoint']} written")
        if run_dir:
            log(f"resume with: python -m overlap_jax.train resume={run_dir}")
    summary["_state"] = state  # for in-process callers; not written to disk
    return summary


RESUME_KEYS = ("progress", "checkpoint_every", "keep_checkpoints")


def read_run_config(run_dir: str, overrides: Sequence[str] = (), allowed: Sequence[str] = RESUME_KEYS
                    ) -> Config:
    """The configuration of an existing run directory (its config.yaml), with the host-side keys
    ``allowed`` overridable; ``ConfigError`` (one line) for a missing or unreadable config."""
    import yaml

    path = os.path.join(run_dir, "config.yaml")
    if not os.path.isdir(run_dir):
        raise ConfigError(f"run directory {run_dir!r} does not exist")
    try:
        with open(path) as f:
            d = yaml.safe_load(f)
        if not isinstance(d, dict):
            raise ValueError("not a mapping")
    except FileNotFoundError:
        raise ConfigError(f"{path} is missing; {run_dir!r} is not an overlap_jax run directory") from None
    except (OSError, ValueError, yaml.YAMLError) as e:
        raise ConfigError(f"{path} is not a readable config: {config_lib._first_line(e)}") from None
    for o in overrides:
        key, sep, value = o.partition("=")
        if key not in allowed or not sep:
            raise ConfigError(f"resume=RUN_DIR continues the run with its own config.yaml; only "
                              f"{', '.join(allowed)} may be given with it, got {o!r}")
        d[key] = yaml.safe_load(value)
    d["run_dir"] = run_dir
    try:
        return config_lib.from_dict(d)
    except (KeyError, TypeError) as e:
        raise ConfigError(f"{path} is not a complete overlap_jax config (missing {e})") from None


def resume_config(run_dir: str, overrides: Sequence[str] = ()) -> Config:
    """The configuration for ``resume=RUN_DIR``: the run's config.yaml with ``RESUME_KEYS``
    overridable; checks the run directory is writable and its latest checkpoint matches
    (``ConfigError`` otherwise), all before anything compiles."""
    from overlap_jax import checkpoint

    cfg = read_run_config(run_dir, overrides)
    runs.check_writable(run_dir)
    meta = checkpoint.read_meta(run_dir)
    checkpoint.check_compatible(meta, cfg, cfg.seeds)
    return cfg


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        print("env:  " + ", ".join(config_lib.available("env")))
        print("algo: " + ", ".join(config_lib.available("algo")))
        return 0
    resume = next((a.partition("=")[2] for a in argv if a.startswith("resume=")), None)
    try:
        if resume not in (None, "", "null"):
            rest = [a for a in argv if not a.startswith("resume=")]
            cfg = resume_config(resume, rest)
            run(cfg, resume, resume=True)
        else:
            cfg = config_lib.load(argv)
            run(cfg, runs.prepare(cfg))
    except ConfigError as e:
        print(f"overlap_jax: error: {e}", file=sys.stderr)
        return 2
    except runs.StorageError as e:
        print(f"overlap_jax: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
