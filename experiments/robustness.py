"""Stability at high learning rates and long inner loops (issue 37), as sensitivity curves.

    python experiments/robustness.py                 # the four CPU envs, both axes (about 2 h on 2 cores)
    python experiments/robustness.py --dry-run       # the plan, with estimated wall times
    python experiments/robustness.py --summarize     # train nothing: CSV, figures, summary.md again
    python experiments/robustness.py --envs humanoid --axes lr --train-only   # the GPU call

Per env, with the env's YAML layout (``overlap_jax/conf/env/``, or the gymnax source's for
Acrobot-v1 and Pendulum-v1) and the same env steps for every program; 16 seeds on the lr axis
and for trpo, 8 on the epochs axis (30 epochs cost 3-7x an lr row: 16 would not fit 2 hours):

* ``lr``: ppo, bppo, btrpo, trpo_kl x lr {1e-4 ... 3e-2} x seeds, the rows of ONE program
  (``sweep.algo`` and ``sweep.lr`` are traced); each algo's YAML values otherwise (btrpo and
  trpo_kl at beta 1);
* ``trpo``: the natural-gradient TRPO (max_kl 0.01) as its own program: it takes no policy lr
  step, so its line is the reference on every lr figure (its critic keeps the YAML lr);
* ``epochs<E>``: the same four algos x seeds at lr 1e-3 with E epochs, E in {4, 10, 30} (epochs
  changes shapes: one program each). The ``lr`` program's lr=1e-3 rows are the axis' point at the
  env's YAML epochs: its first 8 seeds are read from it, not trained again (CartPole's 20 epochs
  add a fourth point).

The command is resumable: a program whose run directory finished is read back, one with a
checkpoint continues from it, the others train, ``lr`` and ``trpo`` of every env first, then the
epochs programs; an interrupted program (SIGINT / SIGTERM) stops the command, and the same
command continues it. Then it writes ``--out`` (default ``results/robustness``):

* ``<env>/<program>/``: the run directories (``metrics.csv`` and ``checkpoints/`` stay out of git);
* ``scores.csv``: one line per env x axis x algo x lr/epochs x seed: the final deterministic
  evaluation return, the best evaluation during the run, the row's status (ok / failed: the
  NaN/Inf guard froze it), ``collapsed`` (failed, or a final return below the env's threshold,
  halfway from a uniformly random policy's mean return to the best final return of any seed on
  the env: ``collapse_thresholds``) and the row's ratio statistics averaged over its
  updates (p99 and max of r, KL and H^2 sample estimates and closed forms, clip fraction);
* figures (``lr_scores.png``, ``lr_collapse.png``, ``lr_ratios.png`` and the same for
  ``epochs``) and ``summary.md`` (every plotted number as a table), all computed from
  ``scores.csv`` alone;
* ``notes.md`` (what the study shows), where the four CPU envs ran on both axes: every number in
  it looked up and every comparison computed or checked (``robustness_notes.py``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shlex
import sys
from typing import Any, Callable, Sequence

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from overlap_jax.run import config as config_lib  # noqa: E402
from overlap_jax.tools import paper, report  # noqa: E402
from overlap_jax.run import runs
from overlap_jax.run.config import ConfigError  # noqa: E402
from overlap_jax.run.stats import iqm  # noqa: E402
from robustness_plan import (AXES, COLLAPSE_FRACTION, CPU_ENVS, ENVS, EPOCHS, FIXED_LR, LRS,  # noqa: E402
                             SGD_ALGOS, EnvPlan, Program, _num, collapse_thresholds, threshold_text,
                             yaml_epochs)
import robustness_notes as notes  # noqa: E402


# ---- the programs -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Settings:
    """What the command line chose: the grid, seeds and budget scale, shared by every env."""

    algos: tuple[str, ...] = SGD_ALGOS
    lrs: tuple[float, ...] = LRS
    epochs: tuple[int, ...] = EPOCHS
    axes: tuple[str, ...] = AXES
    seeds: int | None = None  # None: each env's
    epoch_seeds: int | None = None  # the epochs axis; None: each env's
    scale: float = 1.0
    extra: tuple[str, ...] = ()  # key=value overrides for every program


def _fmt(xs: Sequence[float]) -> str:
    return "[" + ",".join(f"{x:g}" for x in xs) + "]"


def programs(p: EnvPlan, st: Settings, out: str) -> list[Program]:
    """The env's programs, each composed and validated (``ConfigError`` before anything trains)."""
    seeds = st.seeds or p.seeds
    eseeds = min(st.epoch_seeds or p.epoch_seeds, seeds) if "lr" in st.axes else st.epoch_seeds or p.epoch_seeds
    steps = max(1, int(round(p.steps * st.scale)))
    base = [f"env={p.env}", f"total_steps={steps}"]
    algos = f"sweep.algo=[{','.join(st.algos)}]"
    specs: list[tuple[str, str, int | None, list[str], tuple[str, ...]]] = []
    own = yaml_epochs(p)
    # the lr program's rows at FIXED_LR are the epochs axis' point at the YAML epochs (cartpole: 20)
    reuse = "lr" in st.axes and "epochs" in st.axes and FIXED_LR in st.lrs
    if "lr" in st.axes:
        specs.append(("lr", "lr", None, base + [f"seeds={seeds}", algos, f"sweep.lr={_fmt(st.lrs)}"], st.algos))
        specs.append(("trpo", "reference", None, base + [f"seeds={seeds}", "algo=trpo", *p.trpo_overrides],
                      ("trpo",)))
    if "epochs" in st.axes:
        for e in st.epochs:
            if e == own and reuse:
                continue  # read from the lr program (see records_of)
            specs.append((f"epochs{e}", "epochs", e,
                          base + [f"seeds={eseeds}", algos, f"epochs={e}", f"lr={FIXED_LR:g}"], st.algos))
    out_progs = []
    for name, axis, e, ov, ids in specs:
        ov = tuple(ov) + tuple(st.extra)
        config_lib.load(list(ov))
        rd = os.path.join(out, p.key, name)
        n = eseeds if axis == "epochs" else seeds
        job = paper.EnvJob(f"{p.key}/{name}", ids, ov, rd, len(ids) * (len(st.lrs) if name == "lr" else 1) * n,
                           steps, paper.job_status(rd))
        out_progs.append(Program(p, name, axis, e, job, eseeds if reuse and name == "lr" else 0))
    return out_progs


def plan(envs: Sequence[str], st: Settings, out: str) -> list[Program]:
    """Every program of ``envs``, the lr axes (and trpo) of all envs before any epochs program."""
    for k in envs:
        if k not in ENVS:
            raise ConfigError(f"no env {k!r}; choose from {', '.join(ENVS)}")
    for a in st.algos:
        if a not in SGD_ALGOS:
            raise ConfigError(f"--algos: {a!r} is not one of {', '.join(SGD_ALGOS)}")
    if not set(st.axes) <= set(AXES) or not st.axes:
        raise ConfigError(f"--axes must be a subset of {','.join(AXES)}")
    progs = [q for k in envs for q in programs(ENVS[k], st, out)]
    return sorted(progs, key=lambda q: q.axis == "epochs")  # stable: env order kept within each axis


def describe(progs: Sequence[Program]) -> str:
    lines = [f"{len(progs)} programs"]
    for q in progs:
        j = q.job
        sps, where = q.plan.throughput
        est = ""
        if sps:  # the lr program's measured throughput, scaled by the epochs (an upper bound: rollouts don't scale)
            per = (q.epochs or yaml_epochs(q.plan)) / yaml_epochs(q.plan)
            est = f", ~{j.rows * j.steps * per / sps / 60:.1f} min of training ({sps:,.0f} steps/s, {where})"
        lines.append(f"  {j.env}: {j.rows} rows x {j.steps:,} steps [{j.status}]{est}")
        lines.append(f"    python -m overlap_jax.train {shlex.join(j.overrides)} run_dir={shlex.quote(j.run_dir)}")
    return "\n".join(lines)


# ---- per-row records: scores.csv --------------------------------------------------------------

RATIO_STATS = ("ratio_p99", "ratio_max", "kl", "kl_exact", "h2", "h2_exact", "clip_frac")
CSV_COLUMNS = ["env", "env_id", "axis", "algo", "lr", "epochs", "seed", "row", "program", "steps", "score",
               "score_stoch", "final_return", "peak_score", "status", "failed_update", "collapsed",
               "threshold", *RATIO_STATS, "ratio_max_peak", "healthy_updates"]


def row_stats(metrics: pd.DataFrame) -> pd.DataFrame:
    """Per row, the mean over its healthy updates (the NaN/Inf guard passed, the value finite) of
    each ratio statistic, the largest r of the run and the number of healthy updates."""
    m = metrics[metrics["nonfinite"] == 0].copy()
    m["h2_exact"] = 1.0 - m["bc_exact"]
    cols = [c for c in RATIO_STATS]
    finite = m[cols].where(np.isfinite(m[cols]))
    finite["row"] = m["row"]
    out = finite.groupby("row")[cols].mean()
    out["ratio_max_peak"] = m.groupby("row")["ratio_max"].max()
    out["healthy_updates"] = m.groupby("row").size()
    return out


def _rows(summary: dict) -> list[dict]:
    if "rows" in summary:
        return summary["rows"]
    return [{"row": i, "seed": s, "hyper": {}} for i, s in enumerate(summary["seeds"])]


def ran_steps(q: Program) -> int:
    """The env steps per row the program ran (summary.json: whole updates, so CartPole's
    100,000 asked are 99,840), the asked ones where it has not finished."""
    if q.job.status != "finished":
        return q.job.steps
    return int(runs.read_summary(q.job.run_dir).get("env_steps_per_seed") or q.job.steps)


def records_of(q: Program, root: str) -> list[dict[str, Any]]:
    """One record per row of a finished program (CSV_COLUMNS); the lr program's rows at
    FIXED_LR with the YAML epochs (its first ``also_epochs`` seeds, the epochs axis' seed count)
    are repeated as the epochs axis' point at those epochs."""
    rd = q.job.run_dir
    s = runs.read_summary(rd)
    cfg = config_lib.load(list(q.job.overrides))
    stats = row_stats(runs.read_metrics(rd))
    peak = runs.read_metrics(rd, "eval.csv").groupby("row")["return_det"].max() \
        if os.path.exists(runs.csv_path(os.path.join(rd, "eval.csv"))) else pd.Series(dtype=float)
    failed = {int(f["row"]): int(f["update"]) for f in s.get("failed") or []}
    det, stoch = s.get("final_eval_return_det"), s.get("final_eval_return_stoch")
    out = []
    first = sorted({int(r["seed"]) for r in _rows(s)})[:q.also_epochs]
    for i, r in enumerate(_rows(s)):
        row, hyper = int(r["row"]), r.get("hyper") or {}
        score = float(det[i]) if det else math.nan
        rec = {"env": q.plan.key, "env_id": q.plan.title, "axis": q.axis, "algo": hyper.get("algo", cfg.static.algo),
               "lr": float(hyper.get("lr", cfg.hyper.lr)), "epochs": cfg.static.epochs, "seed": int(r["seed"]),
               "row": row, "program": os.path.relpath(rd, root), "steps": ran_steps(q), "score": score,
               "score_stoch": float(stoch[i]) if stoch else math.nan,
               "final_return": float(s["final_return"][i]), "peak_score": float(peak.get(row, math.nan)),
               "status": "failed" if row in failed else "ok", "failed_update": failed.get(row, ""),
               "collapsed": math.nan, "threshold": math.nan}  # with_collapse: from every row of the env
        if row in stats.index:
            rec.update({k: float(stats.loc[row, k]) for k in (*RATIO_STATS, "ratio_max_peak", "healthy_updates")})
        out.append(rec)
        if rec["seed"] in first and math.isclose(rec["lr"], FIXED_LR):  # the epochs axis' point at the YAML epochs
            out.append({**rec, "axis": "epochs"})
    return out


def with_collapse(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with ``threshold`` (``collapse_thresholds``) and ``collapsed``: stopped by the
    NaN/Inf guard, or a final return below the threshold."""
    thr = df["env"].map(collapse_thresholds(df)).astype(float)
    return df.assign(threshold=thr, collapsed=(df["status"] == "failed") | ~(df["score"] >= thr))


def collect(progs: Sequence[Program], root: str, old: pd.DataFrame | None = None) -> pd.DataFrame:
    """The records of every finished program (empty frame with CSV_COLUMNS if none); a finished
    program without its metrics.csv (a clone: it is not committed) keeps its lines of ``old``
    (the scores.csv written before). The lr program's rows at FIXED_LR also enter the epochs
    axis where they stand for an epochs program (``Program.also_epochs``)."""
    recs: list[dict] = []
    kept = [] if old is None else [old.iloc[:0]]
    for q in (q for q in progs if q.job.status == "finished"):
        if os.path.exists(runs.csv_path(os.path.join(q.job.run_dir, "metrics.csv"))):
            recs += records_of(q, root)
        elif old is not None:  # what ran, also where an older scores.csv wrote the asked steps
            kept.append(old[old["program"] == os.path.relpath(q.job.run_dir, root)].assign(steps=ran_steps(q)))
    frames = [f for f in [pd.DataFrame(recs, columns=CSV_COLUMNS)] + kept if len(f)]  # pandas: no empty frames
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=CSV_COLUMNS)


def write_csv(df: pd.DataFrame, path: str) -> None:
    df.to_csv(path, index=False, lineterminator="\n", float_format="%.6g")


def read_csv(path: str) -> pd.DataFrame:
    return pd.read_csv(path, keep_default_na=True)


# ---- cells: what every figure and table shows -------------------------------------------------


def cell_table(df: pd.DataFrame, reps: int = 2000, seed: int = 0) -> pd.DataFrame:
    """One line per (env, axis, algo, value): rows, failed, collapsed (and of those, collapsed after
    an evaluation at or above the threshold), IQM [95% CI] of the healthy rows' scores (rliable),
    and the median and quartiles across healthy rows of every ratio statistic."""
    df = df.copy()
    df["value"] = np.where(df["axis"] == "epochs", df["epochs"], df["lr"])
    df["method"] = df["axis"] + "|" + df["algo"] + "|" + df["value"].map(lambda v: f"{v:g}")
    df["failed"] = df["status"] == "failed"
    et = report.env_table(df, reps=reps, seed=seed)
    recs = []
    for (env, method), grp in df.groupby(["env", "method"], sort=False):
        ok = grp[~grp["failed"]]
        t = et.loc[(env, method)]
        coll = grp["collapsed"].astype(bool)
        rec = {"env": env, "axis": grp["axis"].iloc[0], "algo": grp["algo"].iloc[0],
               "value": float(grp["value"].iloc[0]), "steps": int(grp["steps"].iloc[0]), "rows": len(grp),
               "threshold": float(grp["threshold"].iloc[0]),
               "failed": int(grp["failed"].sum()), "collapsed": int(coll.sum()),
               "lost": int((coll & (grp["peak_score"] >= grp["threshold"])).sum()),
               "iqm": t["IQM"], "lo": t["IQM lo"], "hi": t["IQM hi"], "n": int(t["n"])}
        for k in (*RATIO_STATS, "ratio_max_peak"):
            v = ok[k].to_numpy(np.float64)
            v = v[np.isfinite(v)]
            q = np.quantile(v, [0.25, 0.5, 0.75]) if len(v) else [math.nan] * 3
            rec.update({f"{k}_q25": q[0], f"{k}_med": q[1], f"{k}_q75": q[2]})
        recs.append(rec)
    return pd.DataFrame(recs)


def write_cells(cells: pd.DataFrame, path: str) -> None:
    """``cells.csv``: the cell table every figure, summary.md and notes.md are drawn from, its
    floats written to round-trip exactly (``read_cells`` gives back the same numbers), so the
    notes can be checked against it without the bootstrap's minutes."""
    runs.write_text(path, cells.to_csv(index=False, lineterminator="\n", float_format="%.17g"))


def read_cells(path: str) -> pd.DataFrame:
    return pd.read_csv(path, float_precision="round_trip")


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95% Wilson interval of a binomial fraction k / n."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


# ---- figures ----------------------------------------------------------------------------------

COLORS = {"ppo": "C0", "bppo": "C1", "btrpo": "C2", "trpo_kl": "C3", "trpo": "black"}
MARKERS = {"ppo": "o", "bppo": "s", "btrpo": "^", "trpo_kl": "D"}  # a second cue beside the colour
LABELS = {"ppo": "PPO", "bppo": "BPPO", "btrpo": "BTRPO", "trpo_kl": "TRPO-KL (penalty)",
          "trpo": "TRPO (natural step)"}
# (statistic, label, offset): r's statistics are shown as r - 1, its distance from 1, on a log axis
RATIO_PANELS = (("ratio_p99", "p99 of r, minus 1", 1.0), ("ratio_max", "max of r, minus 1", 1.0),
                ("kl_exact", "KL(π_old‖π_new)", 0.0), ("h2_exact", "H² = 1 − BC", 0.0))
XLABEL = {"lr": "learning rate (annealed linearly from it)", "epochs": f"epochs (lr {FIXED_LR:g})"}


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _axes(plt, nrows: int, envs: Sequence[str], height: float = 3.1):
    fig, axes = plt.subplots(nrows, len(envs), figsize=(3.9 * len(envs), height * nrows + 1.2), squeeze=False,
                             layout="constrained")
    return fig, axes


def _xaxis(ax, axis: str, values: Sequence[float]) -> None:
    ax.set_xscale("log")
    ax.set_xticks(list(values), [f"{v:g}" for v in values], fontsize=7)
    ax.minorticks_off()


def _log_yticks(ax) -> None:
    """Labelled ticks on a log y axis of any span: matplotlib labels only powers of ten, so a
    panel within one decade had no y tick label; there, 1-2-5 ticks (or, within a factor of
    about 2, four linear ones) labelled as plain numbers."""
    from matplotlib import ticker

    lo, hi = ax.get_ylim()
    if not (lo > 0 and hi > lo) or math.log10(hi / lo) >= 2:
        return
    if math.log10(hi / lo) >= 0.6:
        ax.yaxis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
    else:
        ax.yaxis.set_major_locator(ticker.MaxNLocator(4))
    ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:.3g}"))
    ax.yaxis.set_minor_formatter(ticker.NullFormatter())


def _reference(ax, ref: pd.DataFrame, mid: str, lo: str | None = None, hi: str | None = None) -> None:
    """trpo's line (and band) across the panel."""
    if ref.empty or not np.isfinite(ref[mid].iloc[0]):
        return
    r = ref.iloc[0]
    ax.axhline(r[mid], color="black", ls="--", lw=1.2, label=LABELS["trpo"])
    if lo and np.isfinite(r[lo]) and np.isfinite(r[hi]):
        ax.axhspan(r[lo], r[hi], color="black", alpha=0.08)


def _mark_failed(ax, c: pd.DataFrame, y: str, color) -> None:
    """† k above each point with k NaN-guarded rows; an x on the floor where all rows failed."""
    for _, r in c[c["failed"] > 0].iterrows():
        if r["n"] == 0 or not np.isfinite(r[y]):
            ax.plot(r["value"], 0.03, "x", color=color, ms=8, mew=2, transform=ax.get_xaxis_transform())
        else:
            ax.annotate(f"†{int(r['failed'])}", (r["value"], r[y]), textcoords="offset points", xytext=(3, 4),
                        fontsize=7, color=color)


def _values(cells: pd.DataFrame, axis: str) -> list[float]:
    return sorted(cells.loc[cells["axis"] == axis, "value"].unique())


def shown(cells: pd.DataFrame, env: str, axis: str) -> pd.DataFrame:
    """The cells a panel of ``axis`` draws for ``env``: the axis' own and trpo's reference."""
    return cells[(cells["env"] == env) & cells["axis"].isin([axis, "reference"])]


def panel_title(plan: EnvPlan, cells: pd.DataFrame) -> str:
    """The env, the env steps per seed and the seeds of ``cells`` (``report.seeds_text``: the
    range where the cells differ), TRPO's reference line apart where its count differs."""
    steps = sorted({int(v) for v in cells["steps"]})
    text = f"{steps[0]:,}" if len(steps) == 1 else f"{steps[0]:,}-{steps[-1]:,}"
    ref = cells["axis"] == "reference"
    seeds = report.seeds_text(cells.loc[~ref, "rows"])
    if ref.any() and set(cells.loc[ref, "rows"]) != set(cells.loc[~ref, "rows"]):
        seeds += f" a cell, TRPO {report.seeds_text(cells.loc[ref, 'rows'])}"
    return f"{plan.title}\n{text} env steps, {seeds}"


def plot_scores(cells: pd.DataFrame, axis: str, envs: Sequence[str], path: str) -> str:
    """Final deterministic evaluation return, IQM [95% CI] of the healthy rows, against the axis."""
    plt = pyplot()
    fig, axes = _axes(plt, 1, envs)
    for ax, env in zip(axes[0], envs):
        c = cells[cells["env"] == env]
        for algo in SGD_ALGOS:
            a = c[(c["axis"] == axis) & (c["algo"] == algo)].sort_values("value")
            if a.empty:
                continue
            ax.plot(a["value"], a["iqm"], "-", marker=MARKERS[algo], color=COLORS[algo], label=LABELS[algo], ms=4)
            ax.fill_between(a["value"], a["lo"], a["hi"], color=COLORS[algo], alpha=0.15)
            _mark_failed(ax, a, "iqm", COLORS[algo])
        _reference(ax, c[c["axis"] == "reference"], "iqm", "lo", "hi")
        ax.axhline(c["threshold"].iloc[0], color="grey", lw=0.8, ls=":", label="collapse threshold")
        _xaxis(ax, axis, _values(cells, axis))
        ax.set_title(panel_title(ENVS[env], shown(cells, env, axis)), fontsize=9)
        ax.set_xlabel(XLABEL[axis], fontsize=8)
    axes[0, 0].set_ylabel("final eval return (det.): IQM [95% CI]", fontsize=8)
    _legend(fig, axes)
    _suptitle(fig, envs, "Final return against the " + ("learning rate" if axis == "lr" else "number of epochs")
              + "; dashed: TRPO; dotted: the collapse threshold; † k: rows stopped by the NaN/Inf guard, "
              "left out (x: all of them)")
    return _save(fig, plt, path)


COLLAPSE_ROWS = (("collapsed", "ended below the threshold"), ("lost", "reached it, then ended below"))


def _fraction_panel(ax, c: pd.DataFrame, axis: str, column: str) -> None:
    """The fraction ``column / rows`` of each algo's cells against the axis, 95% Wilson band,
    the algos dodged so that equal fractions stay visible; trpo's as a dashed line."""
    c = c.assign(frac=c[column] / c["rows"])
    band = [wilson(int(k), int(n)) for k, n in zip(c[column], c["rows"])]
    c["flo"], c["fhi"] = [b[0] for b in band], [b[1] for b in band]
    for i, algo in enumerate(SGD_ALGOS):
        a = c[(c["axis"] == axis) & (c["algo"] == algo)].sort_values("value")
        if a.empty:
            continue
        x = a["value"] * 1.06 ** (i - 1.5)
        ax.errorbar(x, a["frac"], yerr=[a["frac"] - a["flo"], a["fhi"] - a["frac"]], fmt="-", ms=4,
                    marker=MARKERS[algo], color=COLORS[algo], label=LABELS[algo], capsize=2, lw=1.2,
                    elinewidth=0.8)
        if column == "collapsed":
            for xi, (_, r) in zip(x[a["failed"] > 0], a[a["failed"] > 0].iterrows()):
                ax.annotate(f"†{int(r['failed'])}", (xi, r["frac"]), textcoords="offset points",
                            xytext=(3, 4), fontsize=7, color=COLORS[algo])
    _reference(ax, c[c["axis"] == "reference"], "frac")
    ax.set_ylim(-0.03, 1.03)


def plot_collapse(cells: pd.DataFrame, axis: str, envs: Sequence[str], path: str) -> str:
    """Per env, from its own scale (``collapse_thresholds``): the fraction of rows that ended
    below the threshold (or were stopped by the NaN/Inf guard), and below it the fraction that
    had reached it at an earlier evaluation and ended below (collapsed from a learned policy)."""
    plt = pyplot()
    fig, axes = _axes(plt, len(COLLAPSE_ROWS), envs, height=2.6)
    for i, (column, label) in enumerate(COLLAPSE_ROWS):
        for ax, env in zip(axes[i], envs):
            c = cells[cells["env"] == env]
            _fraction_panel(ax, c, axis, column)
            _xaxis(ax, axis, _values(cells, axis))
            if i == 0:
                ax.set_title(panel_title(ENVS[env], shown(cells, env, axis)) + "\n"
                             + threshold_text(env, c["threshold"].iloc[0]), fontsize=9)
            if i == len(COLLAPSE_ROWS) - 1:
                ax.set_xlabel(XLABEL[axis], fontsize=8)
        axes[i, 0].set_ylabel(f"fraction of seeds {label}\n[95% Wilson CI]", fontsize=8)
    _legend(fig, axes)
    _suptitle(fig, envs, "Collapse per env, from its own scale: the threshold is a uniformly random policy's "
              f"mean return plus {COLLAPSE_FRACTION:g} of the way to the best final return of any seed on the env. "
              "Top: seeds whose final return is below it, or stopped by the NaN/Inf guard (†k); bottom: of those, "
              "the seeds that had scored at or above it at an earlier evaluation. Dashed: TRPO")
    return _save(fig, plt, path)


def plot_ratios(cells: pd.DataFrame, axis: str, envs: Sequence[str], path: str) -> str:
    """Per-update ratio statistics averaged over each row's run: median and quartiles across the
    healthy rows, one row of panels per statistic."""
    plt = pyplot()
    fig, axes = _axes(plt, len(RATIO_PANELS), envs, height=2.5)
    for i, (k, label, off) in enumerate(RATIO_PANELS):
        for ax, env in zip(axes[i], envs):
            c = cells[cells["env"] == env].copy()
            for q in ("q25", "med", "q75"):
                c[f"{k}_{q}"] -= off
            for algo in SGD_ALGOS:
                a = c[(c["axis"] == axis) & (c["algo"] == algo)].sort_values("value")
                if a.empty:
                    continue
                ax.plot(a["value"], a[f"{k}_med"], "-", marker=MARKERS[algo], color=COLORS[algo],
                        label=LABELS[algo], ms=3)
                ax.fill_between(a["value"], a[f"{k}_q25"], a[f"{k}_q75"], color=COLORS[algo], alpha=0.15)
                _mark_failed(ax, a.assign(n=a["n"]), f"{k}_med", COLORS[algo])
            _reference(ax, c[c["axis"] == "reference"], f"{k}_med", f"{k}_q25", f"{k}_q75")
            ax.set_yscale("log")
            _log_yticks(ax)
            _xaxis(ax, axis, _values(cells, axis))
            if i == 0:
                ax.set_title(panel_title(ENVS[env], shown(cells, env, axis)), fontsize=9)
            if i == len(RATIO_PANELS) - 1:
                ax.set_xlabel(XLABEL[axis], fontsize=8)
        axes[i, 0].set_ylabel(label, fontsize=8)
    _legend(fig, axes)
    _suptitle(fig, envs, "Per-update statistics of r = π_new/π_old on the update's batch after its last epoch, "
              "and closed-form KL and H²: each row's mean over its healthy updates; median and IQR across "
              "healthy seeds; dashed: TRPO; † k: NaN-guarded rows left out")
    return _save(fig, plt, path)


def _suptitle(fig, envs: Sequence[str], text: str) -> None:
    import textwrap

    fig.suptitle(textwrap.fill(text, width=int(45 * len(envs))), fontsize=9)


def _legend(fig, axes) -> None:
    handles, labels = {}, []
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    labels = list(handles)
    fig.legend([handles[lab] for lab in labels], labels, loc="outside lower center", ncol=len(labels),
               fontsize=8, frameon=False)


def _save(fig, plt, path: str) -> str:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---- summary.md -------------------------------------------------------------------------------


def _ci(r) -> str:
    if r["n"] == 0:
        return f"no healthy row (†{r['failed']})"
    ci = f" [{_num(r['lo'])}, {_num(r['hi'])}]" if r["n"] > 1 else ""
    return f"{_num(r['iqm'])}{ci}" + (f" †{r['failed']}" if r["failed"] else "")


def cells_markdown(cells: pd.DataFrame, env: str) -> list[str]:
    """One env's cells as a Markdown table, the reference first, then per axis, algo, value."""
    head = ["axis", "algo", "value", "final return IQM [95% CI]", "healthy / rows", "collapsed (lost)",
            "p99 r", "max r", "peak r", "KL", "H²", "clip frac"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    c = cells[cells["env"] == env].copy()
    c["order"] = c["axis"].map({"reference": 0, "lr": 1, "epochs": 2})
    c["aorder"] = c["algo"].map({a: i for i, a in enumerate(SGD_ALGOS + ("trpo",))})
    for _, r in c.sort_values(["order", "aorder", "value"]).iterrows():
        val = "—" if r["axis"] == "reference" else f"{r['value']:g}"
        lines.append("| " + " | ".join([
            r["axis"], r["algo"], val, _ci(r), f"{r['n']} / {r['rows']}", f"{r['collapsed']} ({r['lost']})",
            *[_num(r[f"{k}_med"]) for k in ("ratio_p99", "ratio_max", "ratio_max_peak", "kl_exact", "h2_exact",
                                            "clip_frac")]]) + " |")
    return lines


def seeds_line(cells: pd.DataFrame) -> str:
    """The seeds per cell of one env's table, axis by axis (``report.seeds_text``)."""
    names = {"lr": "the lr axis", "epochs": "the epochs axis", "reference": "TRPO"}
    parts = [f"{names[a]} {report.seeds_text(cells.loc[cells['axis'] == a, 'rows'])}"
             for a in ("lr", "epochs", "reference") if (cells["axis"] == a).any()]
    return "Seeds per cell: " + ", ".join(parts) + "."


def programs_markdown(progs: Sequence[Program], root: str) -> list[str]:
    head = ["program", "rows", "env steps per row (asked)", "status", "device", "compile s", "train s",
            "env steps/s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for q in progs:
        j = q.job
        cells = [f"`{os.path.relpath(j.run_dir, root)}`", str(j.rows), f"{ran_steps(q):,} ({j.steps:,})", j.status]
        if j.status == "finished":
            s = runs.read_summary(j.run_dir)
            cells += [str(s.get("device", "?")), f"{s.get('compile_time_s', 0):.0f}",
                      f"{s.get('train_time_s', 0):.0f}", f"{s.get('env_steps_per_sec', 0):,.0f}"]
        else:
            cells += ["—"] * 4
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def write_summary(path: str, cells: pd.DataFrame, progs: Sequence[Program], envs: Sequence[str], root: str,
                  command: str, reps: int) -> None:
    lines = ["# Robustness to the learning rate and the inner loop: every plotted number", "",
             f"Written by `{command}` from `scores.csv` alone; what they show: [notes.md](notes.md).", "",
             "- final return: the last deterministic evaluation of each seed (10 episodes); IQM with a 95% "
             f"stratified-bootstrap CI (rliable, {reps} resamples) over the healthy rows. † k: k rows stopped "
             "by the NaN/Inf guard, left out of the IQM and of every ratio statistic.",
             "- collapsed: NaN-guarded, or a final return below the env's threshold, set from the env's own "
             f"scale: a uniformly random policy's mean return plus {COLLAPSE_FRACTION:g} of the way to the best "
             "final return of any healthy seed on the env; (lost): of those, the rows with an earlier "
             "evaluation at or above it.",
             "- p99 r, max r, KL (closed form, KL(π_old‖π_new)), H² (1 − closed-form BC), clip frac: each row's "
             "mean over its healthy updates, median across the healthy rows; peak r: the largest r of the "
             "row's run, median across rows.",
             f"- the epochs axis runs at lr {FIXED_LR:g}; trpo (the reference) takes the natural step "
             "(max_kl 0.01) with the YAML epochs for its critic.", ""]
    for env in envs:
        p = ENVS[env]
        c = cells[cells["env"] == env]
        lines += [f"## {p.title} (`{p.env}`)", "", f"Collapse {threshold_text(env, c['threshold'].iloc[0])} "
                  f"(random: {p.random_source}; best: the best final return of any healthy seed here).", "",
                  seeds_line(c), ""]
        lines += cells_markdown(cells, env) + [""]
    lines += ["## Programs", ""] + programs_markdown(progs, root) + [""]
    runs.write_text(path, "\n".join(lines))


# ---- command line -----------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python experiments/robustness.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--envs", help=f"comma-separated, of {', '.join(ENVS)} (default: {', '.join(CPU_ENVS)}, "
                                  "plus humanoid where --out holds its runs)")
    p.add_argument("--axes", default=",".join(AXES), help="lr (with trpo), epochs, or both (default)")
    p.add_argument("--algos", help=f"comma-separated subset of {','.join(SGD_ALGOS)}")
    p.add_argument("--lrs", help=f"comma-separated (default {','.join(f'{x:g}' for x in LRS)})")
    p.add_argument("--epochs", help=f"comma-separated (default {','.join(map(str, EPOCHS))})")
    p.add_argument("--seeds", type=int, help="seeds per cell of the lr axis and trpo (default: each env's, 16)")
    p.add_argument("--epoch-seeds", type=int, help="seeds per cell of the epochs axis (default: each env's, 8; "
                   "at most --seeds when both axes run: the lr program gives the YAML-epochs point)")
    p.add_argument("--steps-scale", type=float, default=1.0, help="multiply every env's steps by F")
    p.add_argument("--out", default=os.path.join("results", "robustness"))
    p.add_argument("--dry-run", action="store_true", help="print the plan and exit")
    p.add_argument("--summarize", action="store_true", help="train nothing; rewrite CSV, figures, summary.md")
    p.add_argument("--train-only", action="store_true", help="train, then stop (GPU calls)")
    p.add_argument("--restart", action="store_true", help="retrain programs left without a checkpoint")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap resamples of every CI")
    p.add_argument("overrides", nargs="*", help="key=value overrides for every program")
    return p


def _list(x: str | None, cast: Callable[[str], Any], default: tuple) -> tuple:
    return default if x is None else tuple(cast(v) for v in x.split(",") if v)


def settings(a: argparse.Namespace) -> Settings:
    for flag, v in (("--seeds", a.seeds), ("--epoch-seeds", a.epoch_seeds)):
        if v is not None and v < 1:
            raise ConfigError(f"{flag} must be >= 1, got {v}")
    if not (math.isfinite(a.steps_scale) and a.steps_scale > 0):
        raise ConfigError(f"--steps-scale must be positive, got {a.steps_scale}")
    try:
        return Settings(_list(a.algos, str, SGD_ALGOS), _list(a.lrs, float, LRS), _list(a.epochs, int, EPOCHS),
                        _list(a.axes, str, AXES), a.seeds, a.epoch_seeds, a.steps_scale, tuple(a.overrides))
    except ValueError as e:
        raise ConfigError(f"bad list: {e}") from None


def default_envs(out: str) -> list[str]:
    return list(CPU_ENVS) + [k for k in ENVS if k not in CPU_ENVS and os.path.isdir(os.path.join(out, k))]


def summarize(progs: Sequence[Program], envs: Sequence[str], out: str, command: str, reps: int,
              log: Callable[[str], None] = print) -> pd.DataFrame:
    """scores.csv (from the finished programs), the six figures, summary.md and, for the full CPU
    study, notes.md (from scores.csv and the programs' summary.json)."""
    path = os.path.join(out, "scores.csv")
    old = read_csv(path) if os.path.exists(path) else None
    df = with_collapse(collect(progs, out, old))
    write_csv(df, path)
    df = read_csv(path)  # what the figures show is what the CSV holds
    envs = [e for e in envs if e in set(df["env"])]
    if df.empty:
        log("no finished program: nothing to plot")
        return df
    cells = cell_table(df, reps)
    write_cells(cells, os.path.join(out, "cells.csv"))
    for axis in AXES:
        if (cells["axis"] == axis).any():
            for kind, fn in (("scores", plot_scores), ("collapse", plot_collapse), ("ratios", plot_ratios)):
                log(f"figure: {fn(cells, axis, envs, os.path.join(out, f'{axis}_{kind}.png'))}")
    write_summary(os.path.join(out, "summary.md"), cells, progs, envs, out, command, reps)
    log(f"wrote {path} ({len(df)} lines) and {os.path.join(out, 'summary.md')}")

    if notes.covers(df):
        notes.write(os.path.join(out, "notes.md"), cells, df, progs)
        log(f"wrote {os.path.join(out, 'notes.md')}")
    else:
        log("notes.md: not written (it reads the four CPU envs on both axes, with trpo)")
    return df


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    a = _parser().parse_intermixed_args(argv)

    def body(edge: runs.Boundary) -> None:
        st = settings(a)
        envs = _list(a.envs, str, tuple(default_envs(a.out)))
        progs = plan(envs, st, a.out)
        print(describe(progs))
        if a.dry_run:
            return
        if not a.summarize:
            for q in progs:
                if paper.train_env(q.job, restart=a.restart, edge=edge).get("interrupted"):
                    print(f"{q.job.env}: interrupted; the same command continues it")
                    return
            if a.train_only:
                return
        progs = plan(envs, st, a.out)  # the statuses after training
        command = "python experiments/robustness.py " + shlex.join(argv)
        summarize(progs, envs, a.out, command.strip(), a.reps)

    return runs.cli_exit(body)


if __name__ == "__main__":
    sys.exit(main())
