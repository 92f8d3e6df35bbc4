"""Learning parity with brax.training PPO: ``python -m overlap_jax.parity --env humanoid ...``.

Throughput (``overlap_jax.bench``) says nothing about learning. This measures, at equal env
steps, the deterministic evaluation return of

* **brax** -- ``brax.training.agents.ppo.train`` with the hyperparameters matched to ours
  (``bench.peer_kwargs``), one call per seed (seeds 0 .. S-1), ``run_evals=True``,
  ``deterministic_eval=True``;
* **ours** -- ``algo=ppo`` (``--algo``) with the env's YAML, the S seeds as rows of the CLI's
  own program (``train.run``);

on the same protocol: after each of ``--evals`` equal blocks of training, ``--eval-episodes``
fresh episodes of at most the env's time limit with the deterministic policy, their mean return
per seed. Both sides train exactly ``evals x ceil(steps / (evals x batch)) x batch`` env steps
(brax rounds its budget the same way; checked). Prints a table (mean ± sample std over seeds,
the difference and Welch's t of the final returns, each side's mean policy entropy per block)
and writes the curves, per-seed numbers and per-block diagnostics (``DIAGNOSTICS`` for ours;
brax's evaluation episode length and entropy) to ``--out`` (JSON).

Example (tiny, CPU)::

    python -m overlap_jax.parity --env inverted_pendulum --steps 2048 --seeds 2 --evals 2 \\
        --override num_envs=8 --override num_steps=16 --override minibatches=2
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any, Sequence

import numpy as np

from overlap_jax.tools import bench
from overlap_jax.run import loggers, train
from overlap_jax.core.options import ConfigError
from overlap_jax.run.schema import Config
from overlap_jax.envs import env_info


def schedule(cfg: Config, steps: int, evals: int) -> tuple[int, int]:
    """``(updates per evaluation block, total updates)`` for at least ``steps`` env steps in
    ``evals`` equal blocks of whole updates (batches)."""
    per_block = max(1, math.ceil(steps / (evals * cfg.static.batch_size)))
    return per_block, per_block * evals


def configure(env: str, steps: int, seeds: int, evals: int, eval_episodes: int, algo: str = "ppo",
              overrides: Sequence[str] = (), first_seed: int = 0) -> tuple[Config, int]:
    """Our config for the parity run (validated before anything compiles) and the updates per
    evaluation block. Seeds are ``first_seed .. first_seed + seeds - 1`` on both sides."""
    base = bench.with_algo(bench.load_config(env, overrides), algo)
    per_block, n = schedule(base, steps, evals)
    cfg = bench.with_algo(bench.load_config(env, [
        *overrides, f"total_steps={n * base.static.batch_size}", f"eval_every={per_block}",
        f"eval_episodes={eval_episodes}", f"seeds={seeds}", f"seed={first_seed}"]), algo)
    if cfg.static.num_updates != n:
        raise ConfigError(f"total_steps={n * base.static.batch_size} gave {cfg.static.num_updates} updates, "
                          f"expected {n}")
    return cfg, per_block


# Training diagnostics recorded beside the returns, each the mean over an evaluation block's
# updates ([evals][seeds]); with brax's entropy they show how the two policies' spread evolves.
DIAGNOSTICS = ("entropy", "kl", "clip_frac", "episode_length")


def _block_means(x: np.ndarray, per_block: int) -> list[list[float]]:
    """[seeds, updates] -> [evals][seeds]: the mean of each block of ``per_block`` updates (NaN
    entries, e.g. an episode length where no episode ended, left out)."""
    blocks = x.reshape(x.shape[0], -1, per_block)
    with np.errstate(all="ignore"):
        counts = np.isfinite(blocks).sum(-1)
        means = np.where(counts > 0, np.nansum(blocks, -1) / np.maximum(counts, 1), np.nan)
    return means.T.tolist()


def run_ours(cfg: Config, per_block: int) -> dict[str, Any]:
    """Train ``cfg.seeds`` seeds as the CLI does (``train.run``: the same program, chunks and
    evaluation program), keeping every update's metrics in memory; the deterministic
    evaluation after each block."""
    s = cfg.static
    mem = loggers.InMemory()
    summary = train.run(cfg, log=lambda *_: None, loggers=[mem])
    metrics = mem.arrays()
    ret = metrics["eval_return_det"]  # [seeds, updates], NaN between evals
    at = np.arange(per_block - 1, s.num_updates, per_block)
    if not np.isfinite(ret[:, at]).all():
        raise RuntimeError("an evaluation returned a non-finite value (or ran off schedule)")
    diag = {k: _block_means(np.asarray(metrics[k], np.float64), per_block) for k in DIAGNOSTICS}
    diag["eval_length"] = metrics["eval_length_det"][:, at].T.tolist()
    return {"steps": [int((u + 1) * s.batch_size) for u in at],
            "returns": ret[:, at].T.tolist(),  # [evals][seeds]
            "diagnostics": diag,
            "compile_time_s": summary["compile_time_s"], "train_time_s": summary["train_time_s"],
            "env_steps_per_sec": summary["env_steps_per_sec"]}


def run_brax(cfg: Config, per_block: int, evals: int, eval_episodes: int,
             after_seed=lambda partial: None) -> dict[str, Any]:
    """One brax PPO run per seed 0 .. seeds-1 on the same budget; its evaluations after each
    of its ``evals`` training epochs (the one before training is dropped). ``after_seed`` gets
    the result so far after every seed (for partial writes)."""
    s = cfg.static
    want = [(i + 1) * per_block * s.batch_size for i in range(evals)]  # ours' evaluation steps
    kwargs = bench.peer_kwargs(cfg)
    curves, times = [], []
    for seed in range(cfg.seed, cfg.seed + cfg.seeds):
        calls: list[tuple[int, float]] = []

        def progress(num_steps, metrics, calls=calls):
            m = bench.scalar_metrics(metrics)
            calls.append((int(num_steps), m["eval/episode_reward"],
                          m.get("eval/avg_episode_length", math.nan), m.get("training/entropy_loss", math.nan)))

        t0 = time.perf_counter()
        bench.brax_ppo_train(cfg, want[-1], seed, evals + 1, progress, run_evals=True,
                             num_eval_envs=eval_episodes, deterministic_eval=True)
        times.append(time.perf_counter() - t0)
        curve = [c for c in calls if c[0] > 0]
        if [c[0] for c in curve] != want:
            raise RuntimeError(f"brax PPO (seed {seed}) evaluated at steps {[c[0] for c in curve]}, "
                               f"expected {want} (batch layout mismatch?)")
        if not np.isfinite([c[1] for c in curve]).all():
            raise RuntimeError(f"brax PPO (seed {seed}) returned a non-finite evaluation")
        curves.append(curve)
        column = lambda j: [[c[i][j] for c in curves] for i in range(evals)]  # noqa: E731
        # brax reports entropy_loss = -entropy_cost * entropy (its tanh-sample estimate)
        cost = kwargs.get("entropy_cost") or math.nan
        diag = {"eval_length": column(2), "entropy": [[-e / cost for e in x] for x in column(3)]}
        result = {"steps": want, "returns": column(1), "diagnostics": diag,
                  "seeds_done": len(curves), "time_s_per_seed": list(times), "kwargs": kwargs}
        after_seed(result)
    return result


def compare(a: Sequence[float], b: Sequence[float]) -> dict[str, float | None]:
    """Means, sample std (ddof=1; None for one seed), ``a - b`` and Welch's t (None unless both
    sides have >= 2 seeds and some spread) of two sets of per-seed returns."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    sa, sb = (float(x.std(ddof=1)) if x.size > 1 else None for x in (a, b))
    diff = float(a.mean() - b.mean())
    se = math.sqrt(sa ** 2 / a.size + sb ** 2 / b.size) if sa is not None and sb is not None else 0.0
    return {"mean_a": float(a.mean()), "std_a": sa, "mean_b": float(b.mean()), "std_b": sb,
            "diff": diff, "welch_t": diff / se if se > 0 else None}


def merge(parts: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One result from several runs of the same schedule: brax's seeds concatenated in the order
    given (e.g. one process per seed, ``--skip-ours --first-seed k``) and the one run that has
    ``ours``; ``final`` recomputed. ``ValueError`` (one line) when they do not fit together."""
    if not parts:
        raise ValueError("nothing to merge")
    ours = [p for p in parts if "ours" in p]
    if len(ours) > 1:
        raise ValueError(f"{len(ours)} of the files hold our runs; merge one of ours with brax's")
    first = parts[0]
    for p in parts[1:]:
        for key in ("env", "evals", "eval_episodes"):
            if p.get(key) != first.get(key):
                raise ValueError(f"cannot merge runs with different {key}: {first.get(key)!r} vs {p.get(key)!r}")
    out = {k: v for k, v in first.items() if k not in ("ours", "brax", "final")}
    out["merged_from"] = [p.get("meta", {}).get("argv") for p in parts]
    if ours:
        out["ours"], out["algo"], out["seeds"] = ours[0]["ours"], ours[0]["algo"], ours[0]["seeds"]
    braxes = [p["brax"] for p in parts if "brax" in p]
    if braxes:
        steps = braxes[0]["steps"]
        if any(b["steps"] != steps for b in braxes) or (ours and ours[0]["ours"]["steps"] != steps):
            raise ValueError("the runs evaluated at different env steps (different --steps or batch layout)")
        seeds_joined = lambda rows: [sum((r[i] for r in rows), []) for i in range(len(steps))]  # noqa: E731
        out["brax"] = {"steps": steps, "returns": seeds_joined([b["returns"] for b in braxes]),
                       "seeds_done": sum(b["seeds_done"] for b in braxes),
                       "time_s_per_seed": sum((b["time_s_per_seed"] for b in braxes), []),
                       "kwargs": braxes[0]["kwargs"]}
        names = set.intersection(*(set(b.get("diagnostics", {})) for b in braxes))
        if names:
            out["brax"]["diagnostics"] = {k: seeds_joined([b["diagnostics"][k] for b in braxes]) for k in sorted(names)}
    if ours and braxes:
        out["final"] = compare(out["ours"]["returns"][-1], out["brax"]["returns"][-1])
    return out


def markdown(res: dict[str, Any]) -> str:
    o, b = res.get("ours"), res.get("brax")
    ours_head = f"ours {res['algo']} (mean ± std, {res['seeds']} seeds)" if o else "ours"
    ent = {name: side["diagnostics"]["entropy"] for name, side in (("ours", o), ("brax", b))
           if side and "entropy" in side.get("diagnostics", {})}
    lines = [f"| env steps | {ours_head} | brax PPO (mean ± std) |" + "".join(f" entropy, {k} |" for k in ent),
             "|---|---|---|" + "---|" * len(ent)]
    def cell(x) -> str:
        x = np.asarray(x, np.float64)
        return f"{x.mean():.1f} ± {x.std(ddof=1):.1f}" if x.size > 1 else f"{x.mean():.1f}"

    for i, n in enumerate((o or b)["steps"]):
        lines.append(f"| {n:,} | {cell(o['returns'][i]) if o else 'not run'} | "
                     f"{cell(b['returns'][i]) if b else 'not run'} |"
                     + "".join(f" {np.nanmean(np.asarray(e[i], np.float64)):.2f} |" for e in ent.values()))
    if o and b:
        c = res["final"]
        t = "n/a" if c["welch_t"] is None else f"{c['welch_t']:.2f}"
        lines.append(f"\nFinal: ours - brax = {c['diff']:.1f} (Welch's t = {t}).")
    return "\n".join(lines)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="humanoid", help="a Brax or Playground env name")
    p.add_argument("--steps", type=float, default=50e6, help="env steps per seed (rounded up to whole blocks)")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--evals", type=int, default=10, help="evaluations (equal training blocks)")
    p.add_argument("--eval-episodes", type=int, default=128)
    p.add_argument("--algo", default="ppo", help="our algo (default ppo, the like-for-like one)")
    p.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="config override for ours (and, through the matched kwargs, brax)")
    p.add_argument("--skip-brax", action="store_true")
    p.add_argument("--skip-ours", action="store_true", help="brax only (e.g. one process per brax seed)")
    p.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. first-seed + seeds - 1")
    p.add_argument("--merge", nargs="+", metavar="JSON",
                   help="combine earlier results (brax's seeds from each, ours from one) into --out")
    p.add_argument("--out", default="parity_results.json")
    a = p.parse_args(argv)
    if a.seeds < 1 or a.evals < 1 or a.eval_episodes < 1 or a.steps <= 0 or a.first_seed < 0:
        p.error("--seeds, --evals, --eval-episodes and --steps must be positive, --first-seed >= 0")
    if a.skip_brax and a.skip_ours:
        p.error("--skip-brax and --skip-ours leave nothing to run")
    return a


def main_merge(paths: Sequence[str], out: str) -> int:
    try:
        parts = []
        for path in paths:
            with open(path) as f:
                parts.append(json.load(f))
        res = merge(parts)
    except (OSError, ValueError, KeyError) as e:  # json.JSONDecodeError is a ValueError
        print(f"overlap_jax.parity: error: cannot merge: {e}", file=sys.stderr)
        return 2
    bench.write_json(res, out)
    print(markdown(res))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    a = parse_args(sys.argv[1:] if argv is None else argv)
    if a.merge:
        return main_merge(a.merge, a.out)
    try:
        cfg, per_block = configure(a.env, int(a.steps), a.seeds, a.evals, a.eval_episodes, a.algo,
                                   a.override, a.first_seed)
        if not a.skip_brax:
            if env_info(cfg.static.env).source not in ("brax", "playground"):
                raise ConfigError(f"env={cfg.static.env} is a {env_info(cfg.static.env).source} env; brax PPO "
                                  "needs a brax or playground env (or pass --skip-brax)")
    except ConfigError as e:
        print(f"overlap_jax.parity: error: {e}", file=sys.stderr)
        return 2
    bench.say(f"parity: env={a.env} {cfg.static.num_updates} updates x {cfg.static.batch_size} = "
               f"{cfg.static.num_updates * cfg.static.batch_size:,} steps per seed, {a.seeds} seeds")
    res: dict[str, Any] = {"meta": bench.metadata(argv, "overlap_jax.parity"), "env": cfg.static.env,
                           "algo": cfg.static.algo, "seeds": a.seeds, "evals": a.evals,
                           "eval_episodes": a.eval_episodes}
    try:
        if not a.skip_ours:
            res["ours"] = run_ours(cfg, per_block)
            bench.write_json(res, a.out)  # written again after every brax seed: a cut-off run keeps its part
        if not a.skip_brax:
            def partial(b: dict[str, Any]) -> None:
                res["brax"] = b
                bench.write_json(res, a.out)

            run_brax(cfg, per_block, a.evals, a.eval_episodes, partial)
            if "ours" in res:
                res["final"] = compare(res["ours"]["returns"][-1], res["brax"]["returns"][-1])
            bench.write_json(res, a.out)
    except RuntimeError as e:
        print(f"overlap_jax.parity: error: {e}", file=sys.stderr)
        return 1
    bench.say(f"results written to {a.out}")
    print(markdown(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
