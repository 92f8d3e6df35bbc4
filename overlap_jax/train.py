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

import sys
import time
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from overlap_jax import config as config_lib
from overlap_jax import runs, tblog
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


def compile_concurrently(init, step, keys, hyper):
    """Compile the init and the chunk program at the same time (XLA compiles release the GIL;
    for MJX envs each takes tens of seconds), then run init: ``(state, compiled step)``."""
    from concurrent.futures import ThreadPoolExecutor

    abstract = jax.eval_shape(init, keys, hyper)
    first = jnp.zeros((), jnp.int32)
    with ThreadPoolExecutor(2) as ex:
        f_init = ex.submit(lambda: init.lower(keys, hyper).compile())
        f_step = ex.submit(lambda: step.lower(abstract, hyper, first).compile())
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
        x = last_eval[f"eval_return_{mode}"]
        out[f"final_eval_return_{mode}"] = [float(v) for v in x]
        out[f"final_eval_return_{mode}_mean"] = float(x.mean())
        out[f"final_eval_return_{mode}_iqm"] = runs.iqm(x)
    return out


def run(cfg: Config, run_dir: str | None = None, log=print) -> dict[str, Any]:
    """Train ``cfg.seeds`` seeds of ``cfg`` in one compiled program; returns the summary.

    With ``run_dir`` (already prepared, see ``runs.prepare``) the config, per-update metrics and
    summary are written there.
    """
    from overlap_jax.trainer import EVAL_NAMES, METRIC_NAMES, Trainer, seed_keys

    s = cfg.static
    trainer = Trainer(s)
    hyper = cfg.hyper.as_arrays()
    seeds = list(range(cfg.seed, cfg.seed + cfg.seeds))
    keys = seed_keys(cfg.seed, cfg.seeds)
    k = chunk_size(s.num_updates, cfg.updates_per_chunk)
    n_chunks = s.num_updates // k
    log(f"overlap_jax: env={s.env} algo={s.algo} seeds={cfg.seeds} updates={s.num_updates} "
        f"(batch {s.num_envs}x{s.num_steps}={s.batch_size}, {k} per chunk) "
        f"device={jax.devices()[0].platform}")
    if run_dir:
        runs.write_config(run_dir, cfg)
        log(f"run directory: {run_dir}")
        writer = runs.MetricsWriter(run_dir, METRIC_NAMES)
        eval_writer = runs.EvalWriter(run_dir, EVAL_NAMES)
    tb = tblog.open_logger(cfg.logger, run_dir, tblog.row_names(seeds), METRIC_NAMES, EVAL_NAMES)

    t0 = time.perf_counter()
    init = jax.jit(jax.vmap(trainer.init, in_axes=(0, None)))
    step = jax.jit(jax.vmap(lambda st, h, u: trainer.update_chunk(st, h, k, u), in_axes=(0, None, None)),
                   donate_argnums=0)
    state, compiled = compile_concurrently(init, step, keys, hyper)
    compile_time = time.perf_counter() - t0

    bar = _Progress(s.num_updates, cfg.progress, log)
    returns = np.zeros((cfg.seeds, s.num_updates), np.float32)
    last_eval: dict[str, np.ndarray] = {}
    t1 = time.perf_counter()
    for c in range(n_chunks):
        state, metrics = compiled(state, hyper, jnp.asarray(c * k, jnp.int32))
        metrics = jax.device_get(metrics)
        returns[:, c * k:(c + 1) * k] = metrics["episode_return"]
        evals = runs.eval_rows(metrics, EVAL_NAMES)
        if run_dir:
            writer.append(seeds, c * k, s.batch_size, metrics)
            eval_writer.append(seeds, c * k, s.batch_size, metrics, evals)
        if tb:
            tb.append(c * k, s.batch_size, metrics, evals)
        r = metrics["episode_return"][:, -1]
        sps = (c + 1) * k * s.batch_size * cfg.seeds / (time.perf_counter() - t1)
        text = f"return {r.mean():.1f} ± {r.std():.1f}"
        if len(evals):
            last_eval = {n: metrics[n][:, evals[-1]] for n in EVAL_NAMES}
            e = last_eval["eval_return_det"]
            text += f" | eval {e.mean():.1f} ± {e.std():.1f}"
        bar.update(k, f"{text} | {sps:,.0f} steps/s")
    train_time = time.perf_counter() - t1
    bar.close()
    if tb:
        tb.close()

    window = max(1, min(10, s.num_updates // 10))
    final = returns[:, -window:].mean(axis=1)
    env_steps = s.num_updates * s.batch_size
    summary = {
        "env": s.env,
        "algo": s.algo,
        "seeds": seeds,
        "final_return": [float(x) for x in final],
        "final_return_mean": float(final.mean()),
        "final_return_std": float(final.std()),
        "final_return_iqm": runs.iqm(final),
        "final_window_updates": window,
        **_eval_summary(last_eval),
        "num_updates": s.num_updates,
        "env_steps_per_seed": env_steps,
        "env_steps_total": env_steps * cfg.seeds,
        "env_steps_per_sec": env_steps * cfg.seeds / train_time,
        "env_steps_per_sec_per_seed": env_steps / train_time,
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
    summary["_state"] = state  # for in-process callers; not written to disk
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        print("env:  " + ", ".join(config_lib.available("env")))
        print("algo: " + ", ".join(config_lib.available("algo")))
        return 0
    try:
        cfg = config_lib.load(argv)
        run_dir = runs.prepare(cfg)
    except ConfigError as e:
        print(f"overlap_jax: error: {e}", file=sys.stderr)
        return 2
    run(cfg, run_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
