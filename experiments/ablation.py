"""The paper's two appendix ablations in one command.

    python experiments/ablation.py                          # MountainCarContinuous-v0, 1M steps, 4 seeds
    python experiments/ablation.py --also-cartpole          # ... and CartPole-v1
    python experiments/ablation.py --quick                  # small CPU check of the whole pipeline

* Table "clip": clip eps {0.1, 0.2, 0.5} x batch size {8192, 16384, 32768} x lr {1e-4, 3e-4,
  1e-3}, BPPO vs PPO.
* Table "beta": beta {0, 0.1, 1, 2, 5} x the same batch sizes and lrs, BTRPO vs TRPO-KL (the
  paper's first-order "TRPO", algo ``trpo_kl``).

Each (algo, batch size) is one compiled program (batch size changes shapes: num_envs = batch /
the env's num_steps); inside it, the grid value x lr x seeds are rows of one vmapped sweep
(``overlap_jax.run.sweep``), sharded over all local devices. Every other setting is the env's YAML
(``overlap_jax/conf/env/*.yaml``; the paper's appendix gives none for the ablation).

Writes ``--out`` (default ``results/ablation/<env id>``): ``tables.md`` (the paper's layout, its
numbers beside ours), ``scores.csv`` (every seed), ``heatmap_clip.png`` / ``heatmap_beta.png``,
``metadata.json`` and ``README.md`` (command, machine, wall time). Run directories go to
``--runs-root`` (default ``runs/ablation/<env id>``); a program whose run directory already has a
``summary.json`` is not trained again, so an interrupted ablation resumes where it stopped.
``--merge`` keeps the tables already in ``--out`` that this invocation does not run (e.g.
``--tables beta --merge`` adds the beta table beside an earlier clip table); every table keeps
its own command, machine and wall time.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime as _dt
import json
import math
import os
import platform
import shutil
import sys
import time
from typing import Any, Sequence

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, ROOT)

from overlap_jax.run import config as config_lib  # noqa: E402
from overlap_jax.run import runs  # noqa: E402
from overlap_jax.run.config import ConfigError  # noqa: E402
from overlap_jax.envs import ENVS, resolve  # noqa: E402

ALGO_NAMES = {"bppo": "BPPO", "ppo": "PPO", "btrpo": "BTRPO", "trpo_kl": "TRPO-KL"}
BATCH_SIZES = (8192, 16384, 32768)
LRS = (1e-4, 3e-4, 1e-3)

# The paper's numbers ("final returns", 4 seeds), transcribed from its appendix tables
# (labels tab:cartpole_ablation and tab:cartpole_trpo_btrpo_ablation), keyed (value, BS, LR).
PAPER_CLIP = {  # (BPPO, PPO)
    (0.1, 8192, 1e-4): (-20.6, -20.3), (0.1, 8192, 3e-4): (-15.7, -15.0), (0.1, 8192, 1e-3): (-6.2, -7.5),
    (0.1, 16384, 1e-4): (-23.1, -22.7), (0.1, 16384, 3e-4): (-19.3, -18.9), (0.1, 16384, 1e-3): (-11.8, -12.4),
    (0.1, 32768, 1e-4): (-22.7, -22.8), (0.1, 32768, 3e-4): (-22.0, -21.6), (0.1, 32768, 1e-3): (-16.5, -16.7),
    (0.2, 8192, 1e-4): (-20.9, -20.5), (0.2, 8192, 3e-4): (21.1, -15.1), (0.2, 8192, 1e-3): (-6.1, -5.9),
    (0.2, 16384, 1e-4): (-22.6, -23.0), (0.2, 16384, 3e-4): (-19.4, -19.3), (0.2, 16384, 1e-3): (-12.2, -11.8),
    (0.2, 32768, 1e-4): (-23.2, -23.3), (0.2, 32768, 3e-4): (91.9, -22.0), (0.2, 32768, 1e-3): (-16.7, -16.7),
    (0.5, 8192, 1e-4): (-20.8, -20.5), (0.5, 8192, 3e-4): (-99.6, 92.6), (0.5, 8192, 1e-3): (-99.6, 38.5),
    (0.5, 16384, 1e-4): (-22.9, -21.5), (0.5, 16384, 3e-4): (-19.7, -19.2), (0.5, 16384, 1e-3): (-99.6, -11.3),
    (0.5, 32768, 1e-4): (-22.7, -23.2), (0.5, 32768, 3e-4): (-22.0, -22.5), (0.5, 32768, 1e-3): (-97.2, -16.4),
}
PAPER_BETA = {  # (TRPO, BTRPO): the paper's column order
    (0.0, 8192, 1e-4): (-20.7, -20.8), (0.0, 8192, 3e-4): (91.3, -99.9), (0.0, 8192, 1e-3): (-6.5, -99.9),
    (0.0, 16384, 1e-4): (-22.5, -22.9), (0.0, 16384, 3e-4): (93.9, -19.3), (0.0, 16384, 1e-3): (93.5, -99.9),
    (0.0, 32768, 1e-4): (-22.7, -23.2), (0.0, 32768, 3e-4): (-34.2, -22.4), (0.0, 32768, 1e-3): (-16.5, -17.8),
    (0.1, 8192, 1e-4): (-20.8, 92.4), (0.1, 8192, 3e-4): (93.2, -15.8), (0.1, 8192, 1e-3): (94.5, -73.9),
    (0.1, 16384, 1e-4): (-22.4, -23.0), (0.1, 16384, 3e-4): (92.5, 93.2), (0.1, 16384, 1e-3): (-12.1, -12.0),
    (0.1, 32768, 1e-4): (-22.2, -23.2), (0.1, 32768, 3e-4): (-21.6, -21.8), (0.1, 32768, 1e-3): (-16.8, 93.0),
    (1.0, 8192, 1e-4): (-20.6, -20.6), (1.0, 8192, 3e-4): (-15.6, -15.8), (1.0, 8192, 1e-3): (-6.7, 93.9),
    (1.0, 16384, 1e-4): (-22.4, -21.9), (1.0, 16384, 3e-4): (-19.0, -19.3), (1.0, 16384, 1e-3): (-12.4, -12.2),
    (1.0, 32768, 1e-4): (-22.7, -22.6), (1.0, 32768, 3e-4): (-21.8, -21.8), (1.0, 32768, 1e-3): (-16.5, -16.5),
    (2.0, 8192, 1e-4): (-20.3, -20.4), (2.0, 8192, 3e-4): (-15.6, -15.9), (2.0, 8192, 1e-3): (29.5, -6.4),
    (2.0, 16384, 1e-4): (-22.4, -22.7), (2.0, 16384, 3e-4): (-19.2, -19.3), (2.0, 16384, 1e-3): (-13.0, -12.4),
    (2.0, 32768, 1e-4): (-22.6, -22.8), (2.0, 32768, 3e-4): (-21.6, -20.9), (2.0, 32768, 1e-3): (-16.9, -16.5),
    (5.0, 8192, 1e-4): (-20.2, -20.2), (5.0, 8192, 3e-4): (-16.8, -16.1), (5.0, 8192, 1e-3): (-15.0, -9.3),
    (5.0, 16384, 1e-4): (-21.7, -22.3), (5.0, 16384, 3e-4): (-19.2, -19.0), (5.0, 16384, 1e-3): (-15.2, -12.1),
    (5.0, 32768, 1e-4): (-22.2, -22.8), (5.0, 32768, 3e-4): (-21.4, -21.4), (5.0, 32768, 1e-3): (-17.1, -16.8),
}


@dataclasses.dataclass(frozen=True)
class Table:
    name: str  # clip | beta
    key: str  # the swept hyperparameter
    label: str  # its column header
    values: tuple[float, ...]
    algos: tuple[str, ...]  # in the paper's column order
    paper: dict  # (value, bs, lr) -> numbers in ``algos`` order
    caption: str


TABLES = (
    Table("clip", "clip_eps", "Clip", (0.1, 0.2, 0.5), ("bppo", "ppo"), PAPER_CLIP,
          "Ablation on clipping (eps), batch size (BS) and learning rate (LR), BPPO vs PPO"),
    Table("beta", "beta", "β", (0.0, 0.1, 1.0, 2.0, 5.0), ("trpo_kl", "btrpo"), PAPER_BETA,
          "Ablation on penalty weight (beta), batch size (BS) and learning rate (LR), TRPO-KL vs BTRPO"),
)

DISCREPANCY = (
    "The paper's appendix section is titled \"Ablation on Mountain Car\" and its returns (-99.6 ... "
    "93.9) are on MountainCarContinuous-v0's scale (about -0.1 a² per step, +100 at the goal), while "
    "both table captions say CartPole (whose returns lie in [0, 500]). We therefore run "
    "MountainCarContinuous-v0 by default and CartPole-v1 as well (`--also-cartpole`); the paper's "
    "numbers are shown beside ours for both, but they can only be compared with MountainCar's.")


# ---- running ------------------------------------------------------------------------------


def grid(args, table: Table) -> tuple[tuple[float, ...], tuple[int, ...], tuple[float, ...]]:
    values = tuple(args.clips) if table.name == "clip" and args.clips else table.values
    if table.name == "beta" and args.betas:
        values = tuple(args.betas)
    return values, tuple(args.batch_sizes), tuple(args.lrs)


def program_overrides(env: str, algo: str, bs: int, num_steps: int, table: Table,
                      values: Sequence[float], lrs: Sequence[float], args) -> list[str]:
    if bs % num_steps:
        raise ConfigError(f"batch size {bs} is not a multiple of {env}'s num_steps={num_steps}")
    fmt = lambda xs: "[" + ",".join(repr(float(x)) for x in xs) + "]"  # noqa: E731
    return [f"env={env}", f"algo={algo}", f"total_steps={args.total_steps}", f"seeds={args.seeds}",
            f"seed={args.seed}", f"num_envs={bs // num_steps}", "progress=false",
            f"sweep.{table.key}={fmt(values)}", f"sweep.lr={fmt(lrs)}", *args.set]


def selected(args) -> list[Table]:
    """The tables ``--tables`` names (default both), in the paper's order."""
    return [t for t in TABLES if t.name in args.tables]


def plan(args, env: str) -> list[tuple[Table, str, int, config_lib.Config]]:
    """Every program of one env, composed and validated before anything is trained."""
    num_steps = config_lib.load([f"env={env}"]).static.num_steps
    out = []
    for table in selected(args):
        values, sizes, lrs = grid(args, table)
        for algo in table.algos:
            for bs in sizes:
                cfg = config_lib.load(program_overrides(env, algo, bs, num_steps, table, values, lrs, args))
                out.append((table, algo, bs, cfg))
    return out


def train_program(cfg: config_lib.Config, run_dir: str, log) -> dict[str, Any]:
    """Train one program into ``run_dir``, or read its summary if it finished before."""
    from overlap_jax.run import train

    if os.path.exists(os.path.join(run_dir, "summary.json")):
        log(f"  done before: {run_dir}")
        return {**runs.read_summary(run_dir), "_read_back": True}
    if os.path.isdir(run_dir) and os.listdir(run_dir):  # interrupted: keep it aside, start over
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        shutil.move(run_dir, f"{run_dir}.incomplete-{stamp}")
    cfg = dataclasses.replace(cfg, run_dir=run_dir)
    s = train.run(cfg, runs.prepare(cfg), log=log)
    s.pop("_state", None)
    return s


def records(table: Table, algo: str, bs: int, cfg, summary: dict) -> list[dict[str, Any]]:
    """One record per row (seed) of a program's summary."""
    det = summary.get("final_eval_return_det")
    stoch = summary.get("final_eval_return_stoch")
    failed = {f["row"] for f in summary.get("failed") or []}  # stopped by the NaN/Inf guard
    out = []
    for i, r in enumerate(summary["rows"]):
        out.append({
            "env": cfg.static.env, "table": table.name, "algo": algo, "grid_key": table.key,
            "grid_value": r["hyper"][table.key], "batch_size": bs, "num_envs": cfg.static.num_envs,
            "num_steps": cfg.static.num_steps, "lr": r["hyper"]["lr"], "row": r["row"],
            "seed": r["seed"], "final_eval_return_det": det[i] if det else None,
            "final_eval_return_stoch": stoch[i] if stoch else None,
            "final_return": summary["final_return"][i], "run_dir": summary.get("run_dir"),
            "failed": r["row"] in failed,
        })
    return out


# ---- writing ------------------------------------------------------------------------------


def score(rec: dict) -> float:
    """The number a table reports: the last deterministic evaluation, else training episodes."""
    v = rec["final_eval_return_det"]
    return rec["final_return"] if v is None else v


def _cell(r: dict) -> tuple:
    return (r["algo"], float(r["grid_value"]), r["batch_size"], float(r["lr"]))


def cell_means(recs: list[dict], table: Table, field=score) -> dict[tuple, float]:
    """Mean over the seeds of each cell; rows the NaN/Inf guard stopped are left out (NaN
    where every row of a cell failed)."""
    import numpy as np

    groups: dict[tuple, list[float]] = {}
    for r in recs:
        if r["table"] == table.name:
            groups.setdefault(_cell(r), [])
            if not r.get("failed"):
                groups[_cell(r)].append(field(r))
    return {k: float(np.mean(v)) if v else math.nan for k, v in groups.items()}


def cell_failures(recs: list[dict], table: Table) -> dict[tuple, tuple[int, int]]:
    """(failed rows, rows) of each cell that has a failed row."""
    out: dict[tuple, list[int]] = {}
    for r in recs:
        if r["table"] == table.name:
            c = out.setdefault(_cell(r), [0, 0])
            c[0] += bool(r.get("failed"))
            c[1] += 1
    return {k: (a, b) for k, (a, b) in out.items() if a}


def _key(v: float, bs: int, lr: float) -> tuple:
    return (round(float(v), 6), int(bs), round(float(lr), 8))


def paper_value(table: Table, algo: str, v: float, bs: int, lr: float) -> float | None:
    paper = {_key(*k): x for k, x in table.paper.items()}
    x = paper.get(_key(v, bs, lr))
    return None if x is None else x[table.algos.index(algo)]


def _fmt(x: float | None) -> str:
    return "—" if x is None else "failed" if math.isnan(x) else f"{x:.1f}"


def table_markdown(recs: list[dict], table: Table, args, env_id: str) -> str:
    values, sizes, lrs = grid(args, table)
    ev = cell_means(recs, table)
    tr = cell_means(recs, table, lambda r: r["final_return"])
    bad = cell_failures(recs, table)
    names = [ALGO_NAMES[a] for a in table.algos]
    head = [table.label, "BS", "LR"]
    for n in names:
        head += [f"{n} (ours, eval)", f"{n} (ours, train)", f"{n} (paper)"]
    lines = [f"### {table.caption} — {env_id}, {args.total_steps:,} env steps, {args.seeds} seeds", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for v in values:
        for bs in sizes:
            for lr in lrs:
                cells = [f"{v:g}", str(bs), f"{lr:.0e}".replace("e-0", "e-")]
                for a in table.algos:
                    k = (a, float(v), bs, float(lr))
                    mark = " †" if k in bad else ""
                    cells += [_fmt(ev.get(k)) + mark, _fmt(tr.get(k)) + mark,
                              _fmt(paper_value(table, a, v, bs, lr))]
                lines.append("| " + " | ".join(cells) + " |")
    if bad:
        lines += ["", f"† {sum(a for a, _ in bad.values())} of {sum(b for _, b in bad.values())} rows "
                  "of these cells were stopped by the NaN/Inf guard and are left out of the means "
                  "(\"failed\": all of them)."]
    return "\n".join(lines)


def heatmap(recs: list[dict], table: Table, args, env_id: str, path: str) -> None:
    """One figure per table: a BS x LR heatmap per (algo, ours/paper) and grid value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    values, sizes, lrs = grid(args, table)
    ev = cell_means(recs, table)
    rows = []
    for a in table.algos:
        rows.append((f"{ALGO_NAMES[a]} (ours)", lambda v, bs, lr, a=a: ev.get((a, float(v), bs, float(lr)))))
        rows.append((f"{ALGO_NAMES[a]} (paper)", lambda v, bs, lr, a=a: paper_value(table, a, v, bs, lr)))
    data = np.full((len(rows), len(values), len(sizes), len(lrs)), np.nan)
    for i, (_, get) in enumerate(rows):
        for j, v in enumerate(values):
            for b, bs in enumerate(sizes):
                for c, lr in enumerate(lrs):
                    x = get(v, bs, lr)
                    data[i, j, b, c] = np.nan if x is None else x
    keep = [i for i in range(len(rows)) if not np.all(np.isnan(data[i]))]  # no paper cells: drop
    rows, data = [rows[i] for i in keep], data[keep]
    vmin, vmax = np.nanmin(data), np.nanmax(data)
    fig, axes = plt.subplots(len(rows), len(values), figsize=(2.4 * len(values) + 1, 2.1 * len(rows) + 0.8),
                             squeeze=False)
    for i, (name, _) in enumerate(rows):
        for j, v in enumerate(values):
            ax = axes[i, j]
            im = ax.imshow(data[i, j], vmin=vmin, vmax=vmax, cmap="viridis", aspect="auto")
            for b in range(len(sizes)):
                for c in range(len(lrs)):
                    x = data[i, j, b, c]
                    ax.text(c, b, "—" if np.isnan(x) else f"{x:.0f}", ha="center", va="center",
                            color="k" if np.isnan(x) or x >= (vmin + vmax) / 2 else "w", fontsize=8)
            ax.set_xticks(range(len(lrs)), [f"{lr:.0e}" for lr in lrs], fontsize=7)
            ax.set_yticks(range(len(sizes)), [str(s) for s in sizes], fontsize=7)
            if i == 0:
                ax.set_title(f"{table.label}={v:g}", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{name}\nBS", fontsize=8)
            if i == len(rows) - 1:
                ax.set_xlabel("LR", fontsize=8)
    fig.colorbar(im, ax=axes, shrink=0.6, label="final return (ours: eval, deterministic; — = not run)")
    fig.suptitle(f"{table.caption}\n{env_id}, {args.total_steps:,} steps, {args.seeds} seeds", fontsize=10)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def machine() -> dict[str, Any]:
    import jax

    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    except OSError:
        pass
    return {"host": platform.node(), "cpu": cpu, "cpu_count": os.cpu_count(),
            "platform": jax.devices()[0].platform, "device_kind": jax.devices()[0].device_kind,
            "devices": [str(d) for d in jax.local_devices()],
            "versions": runs.versions()}


CSV_FIELDS = ["env", "table", "algo", "grid_key", "grid_value", "batch_size", "num_envs", "num_steps", "lr",
              "row", "seed", "final_eval_return_det", "final_eval_return_stoch", "final_return", "run_dir",
              "failed"]
CSV_TYPES = {"grid_value": float, "batch_size": int, "num_envs": int, "num_steps": int, "lr": float,
             "row": int, "seed": int, "final_eval_return_det": float, "final_eval_return_stoch": float,
             "final_return": float, "failed": lambda v: v == "True"}


def read_scores(path: str) -> list[dict[str, Any]]:
    """``scores.csv`` back as records (empty cells: None)."""
    with open(path, newline="") as f:
        return [{k: (None if v == "" else CSV_TYPES.get(k, str)(v)) for k, v in r.items()}
                for r in csv.DictReader(f)]


def previous(out: str, args, settings_now: dict[str, Any]) -> tuple[list[dict[str, Any]], dict[str, dict]]:
    """For ``--merge``: the records and per-table provenance of the tables in ``out`` that this
    invocation does not run (they are kept; the ones it runs are replaced). ``ConfigError`` (one
    line) if ``out`` cannot be read or its kept tables were made with other settings (budget,
    seeds, batch sizes, lrs, the env's YAML settings, extra overrides, their grid values)."""
    scores, meta_path = os.path.join(out, "scores.csv"), os.path.join(out, "metadata.json")
    if not os.path.exists(scores):
        return [], {}
    run_now = {t.name for t in selected(args)}
    try:
        with open(meta_path) as f:
            old = json.load(f)
        so = old["settings"]
        kept_names = [t for t in so["tables"] if t not in run_now]
        recs = [r for r in read_scores(scores) if r["table"] not in run_now]
        per_table = old.get("per_table") or {  # before per-table provenance: the whole invocation
            t: {**{k: old.get(k) for k in ("command", "wall_time_s", "program_time_s", "programs", "rows",
                                           "finished", "machine")},
                "note": "totals of the whole invocation (all its tables)"} for t in so["tables"]}
        per_table = {t: per_table[t] for t in kept_names}
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(f"--merge: cannot read {out}'s scores.csv / metadata.json: "
                          f"{type(e).__name__}: {e}") from None
    # the grid values of a replaced table need not match; those of a kept one must
    skip = {"tables"} | {key for t, key in (("clip", "clips"), ("beta", "betas")) if t not in kept_names}
    for k, now in settings_now.items():
        if k not in skip and so.get(k) != now:
            raise ConfigError(f"--merge: {out} was made with {k}={so.get(k)}, this run has {k}={now}")
    return recs, per_table


def settings(args, c0: config_lib.Config) -> dict[str, Any]:
    """The settings every table of one results directory shares (``metadata.json``)."""
    return {"total_steps": args.total_steps, "seeds": args.seeds, "seed": args.seed,
            "batch_sizes": list(args.batch_sizes), "lrs": list(args.lrs),
            "tables": [t.name for t in selected(args)],
            "clips": list(grid(args, TABLES[0])[0]), "betas": list(grid(args, TABLES[1])[0]),
            "num_steps": c0.static.num_steps, "epochs": c0.static.epochs,
            "minibatches": c0.static.minibatches, "ent_coef": c0.hyper.ent_coef,
            "gamma": c0.hyper.gamma, "gae_lambda": c0.hyper.gae_lambda,
            "anneal_lr": c0.static.anneal_lr, "eval_episodes": c0.static.eval_episodes,
            "extra": list(args.set)}


def _provenance(name: str, p: dict[str, Any]) -> list[str]:
    m = p.get("machine") or {}
    lines = [f"Table {name}: command `{p.get('command')}`",
             f"Machine: {m.get('host')}, {m.get('cpu')} ({m.get('cpu_count')} cores), JAX on "
             f"{m.get('platform')} ({len(m.get('devices') or [])} device(s)"
             + (f": {m['device_kind']})" if m.get("device_kind") and m.get("platform") != "cpu" else ")"),
             f"Wall time: {p.get('wall_time_s', 0):.0f} s; compile + train time of its programs: "
             f"{p.get('program_time_s', 0):.0f} s ({p.get('programs')} programs, {p.get('rows')} rows); "
             f"finished {p.get('finished')}"]
    if p.get("read_back"):
        lines.append(f"({p['read_back']} of its programs were read back from run directories trained "
                     "earlier: their compile + train time counts above, their wall time does not.)")
    if p.get("note"):
        lines.append(p["note"])
    return [ln + "  " for ln in lines[:-1]] + lines[-1:]  # Markdown line breaks


def write_outputs(out: str, env_id: str, recs: list[dict], args, meta: dict) -> None:
    """``scores.csv``, a heatmap per table, ``metadata.json``, ``tables.md`` and ``README.md``
    for every table that ``recs`` holds, each with its own provenance (``meta["per_table"]``).
    A hand-written ``notes.md`` in ``out`` is left alone and linked."""
    os.makedirs(out, exist_ok=True)
    tables = [t for t in TABLES if any(r["table"] == t.name for r in recs)]
    with open(os.path.join(out, "scores.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS, lineterminator="\n")
        w.writeheader()
        w.writerows(recs)
    for t in tables:
        heatmap(recs, t, args, env_id, os.path.join(out, f"heatmap_{t.name}.png"))
    runs.write_json(os.path.join(out, "metadata.json"), meta)
    settings = meta["settings"]
    notes = os.path.exists(os.path.join(out, "notes.md"))
    text = [f"# Ablations on {env_id}", "",
            f"**Note on the paper.** {DISCREPANCY}", "",
            "Ours: mean over seeds of the last evaluation (deterministic policy, "
            f"{settings['eval_episodes']} episodes per seed) — `eval` — and of the training episodes of "
            "the last updates — `train`. Paper: its \"final return\" (4 seeds).", "",
            f"Settings (the env's YAML; the paper gives none for the ablation): num_steps="
            f"{settings['num_steps']} per env, num_envs = BS / num_steps, epochs={settings['epochs']}, "
            f"minibatches={settings['minibatches']}, ent_coef={settings['ent_coef']}, gamma="
            f"{settings['gamma']}, gae_lambda={settings['gae_lambda']}, lr annealed linearly: "
            f"{settings['anneal_lr']}, extra overrides: {settings['extra'] or 'none'}.", ""]
    if notes:
        text += ["What the numbers show, and where they differ from the paper: [notes.md](notes.md).", ""]
    for t in tables:
        text += [table_markdown(recs, t, args, env_id), "", *_provenance(t.name, meta["per_table"][t.name]),
                 "", f"![{t.name}](heatmap_{t.name}.png)", ""]
    with open(os.path.join(out, "tables.md"), "w") as f:
        f.write("\n".join(text))
    readme = [f"# Ablation results: {env_id}", "", DISCREPANCY, "",
              f"- `tables.md`: the tables ({', '.join(t.name for t in tables)}) in the paper's layout, the "
              "paper's numbers beside ours, each with its command, machine and wall time",
              f"- {', '.join(f'`heatmap_{t.name}.png`' for t in tables)}: one heatmap figure per table",
              "- `scores.csv`: every seed of every cell (eval det/stoch, training return)",
              "- `metadata.json`: commands, machine, versions, wall times, settings"]
    if notes:
        readme.append("- `notes.md`: what the numbers show")
    readme.append("")
    for t in tables:
        readme += _provenance(t.name, meta["per_table"][t.name]) + [""]
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write("\n".join(readme))


# ---- main ---------------------------------------------------------------------------------


def parse(argv: Sequence[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="MountainCarContinuous-v0", help="env (our name or its id)")
    p.add_argument("--also-cartpole", action="store_true", help="run CartPole-v1 as well")
    p.add_argument("--total-steps", type=float, default=None, help="env steps per seed (default 1e6)")
    p.add_argument("--seeds", type=int, default=None, help="seeds per cell (default 4)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-sizes", type=int, nargs="+", default=None)
    p.add_argument("--lrs", type=float, nargs="+", default=None)
    p.add_argument("--clips", type=float, nargs="+", default=None)
    p.add_argument("--betas", type=float, nargs="+", default=None)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="extra override for every program (repeatable), e.g. --set ent_coef=0")
    p.add_argument("--tables", default="clip,beta",
                   help="comma-separated tables to run: clip (BPPO vs PPO), beta (BTRPO vs TRPO-KL)")
    p.add_argument("--quick", action="store_true",
                   help="small check: batch sizes 512 1024, 2 seeds, 20480 steps (unless given)")
    p.add_argument("--out", default=None, help="results directory (default results/ablation/<env id>)")
    p.add_argument("--merge", action="store_true",
                   help="keep the tables already in --out that --tables does not run (same budget, "
                        "seeds and grid), e.g. --tables beta --merge adds the beta table to a clip one")
    p.add_argument("--runs-root", default=None,
                   help="run directories (default runs/ablation/<env id>; with two envs, <runs-root>/<env id>)")
    a = p.parse_args(argv)
    a.total_steps = int(a.total_steps or (20480 if a.quick else 1_000_000))
    a.seeds = a.seeds or (2 if a.quick else 4)
    a.batch_sizes = a.batch_sizes or ([512, 1024] if a.quick else list(BATCH_SIZES))
    a.lrs = a.lrs or list(LRS)
    a.tables = [x.strip() for x in a.tables.split(",") if x.strip()]
    if not a.tables or set(a.tables) - {t.name for t in TABLES}:
        p.error(f"--tables must be a comma-separated subset of {','.join(t.name for t in TABLES)}")
    return a


def _out_dirs(args, env: str, n_envs: int) -> tuple[str, str]:
    """(results directory, runs root) of one env."""
    env_id = ENVS[env].paper_name
    if args.out:
        out = args.out if n_envs == 1 else os.path.join(args.out, env_id)
    else:
        out = os.path.join("results", "ablation", env_id)
    root = os.path.join(args.runs_root or os.path.join("runs", "ablation"), env_id) \
        if n_envs > 1 or not args.runs_root else args.runs_root
    return out, root


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv)
    log = print
    try:
        envs = [resolve(args.env)] + (["cartpole"] if args.also_cartpole and resolve(args.env) != "cartpole" else [])
        plans = {env: plan(args, env) for env in envs}  # every program validated first
        kept = {env: previous(_out_dirs(args, env, len(envs))[0], args, settings(args, plans[env][0][3]))
                if args.merge else ([], {}) for env in envs}
    except (ConfigError, ValueError) as e:
        print(f"ablation: error: {e}", file=sys.stderr)
        return 2
    command = " ".join(["python", "experiments/ablation.py", *(sys.argv[1:] if argv is None else argv)])
    host = machine()
    for env, progs in plans.items():
        env_id = ENVS[env].paper_name
        out, root = _out_dirs(args, env, len(envs))
        t0 = time.perf_counter()
        recs, per_table = [], {}
        for i, (table, algo, bs, cfg) in enumerate(progs):
            log(f"=== {env_id} [{i + 1}/{len(progs)}] table {table.name}: {ALGO_NAMES[algo]}, batch {bs} "
                f"({cfg.static.num_envs} envs x {cfg.static.num_steps} steps), "
                f"{len(cfg.sweep[0][1]) * len(cfg.sweep[1][1]) * cfg.seeds} rows")
            t_prog = time.perf_counter()
            s = train_program(cfg, os.path.join(root, table.name, f"{algo}-bs{bs}"), log)
            new = records(table, algo, bs, cfg, s)
            p = per_table.setdefault(table.name, {"command": command, "machine": host, "wall_time_s": 0.0,
                                                  "program_time_s": 0.0, "programs": 0, "rows": 0})
            p["wall_time_s"] += time.perf_counter() - t_prog
            p["program_time_s"] += s["compile_time_s"] + s["train_time_s"]
            p["programs"] += 1
            p["read_back"] = p.get("read_back", 0) + int(bool(s.get("_read_back")))
            p["rows"] += len(new)
            p["finished"] = _dt.datetime.now().isoformat(timespec="seconds")
            recs += new
        old_recs, old_tables = kept[env]
        recs = old_recs + recs
        merged = {**old_tables, **per_table}
        per_table = {t.name: merged[t.name] for t in TABLES if t.name in merged}
        meta = {"env": env_id, "machine": host, "rows": len(recs), "runs_root": root,
                "invocation": {"command": command, "wall_time_s": time.perf_counter() - t0,
                               "programs": len(progs),
                               "finished": _dt.datetime.now().isoformat(timespec="seconds")},
                "per_table": per_table,
                "settings": {**settings(args, progs[0][3]), "tables": list(per_table)}}
        write_outputs(out, env_id, recs, args, meta)
        log(f"{env_id}: {len(progs)} programs in {meta['invocation']['wall_time_s']:.0f} s; {len(recs)} rows "
            f"({', '.join(per_table)}) -> {out}/tables.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
