"""Reports over run directories: paper-style tables, RLiable aggregates and figures.

    python -m overlap_jax.report RUN_DIR... [--out DIR] [--baseline ppo] [--eval det|stoch]

Reads any set of run directories (envs x algos x seeds, from one run or many; a directory that
holds run directories stands for all of them), groups the rows (seeds, or sweep grid points x
seeds) by env x method, and writes ``DIR/report.md`` with

* a per-env table of the final evaluation return, IQM across seeds with a 95% bootstrap CI,
  best per env in bold, and the paper's "Mean IQM" row;
* across envs, on scores normalised by ``conf/reference_scores.yaml``: median, IQM, mean and
  optimality gap with stratified-bootstrap 95% CIs, the probability of improvement of every
  method over ``--baseline``, and performance profiles;
* figures (PNG and SVG under ``DIR/figures/``): learning curves, evaluation curves, the ratio
  diagnostics (mean, p99, max, min of r), clip fraction / KL / BC / H^2, aggregate CIs and
  performance profiles; curves are the IQM across seeds with the interquartile range shaded.

Rows the NaN/Inf guard stopped (``summary.json``'s ``failed``) are marked † and interrupted runs
‡ in every table and figure caption, with footnotes; failed rows enter no statistic or curve,
and a method whose every row failed is shown as failed, not scored.

Every aggregate statistic and bootstrap comes from the ``rliable`` library. The score of a row
is its last evaluation (``summary.json``'s ``final_eval_return_det``/``_stoch``, else the last
row of ``eval.csv``); runs without evaluation episodes fall back to the training-episode
``final_return`` and the report says so.

A *method* is the algo name, plus ``key=value`` for every configuration value that differs
between the rows of one (env, algo) (swept hyperparameters, or separate runs with different
settings), so that e.g. ``ppo (clip_eps=0.1)`` and ``ppo (clip_eps=0.3)`` are kept apart.

Python API (scripts, notebooks)::

    from overlap_jax.tools import report
    res = report.load(["runs/a", "runs/b"])          # Results: scores, curves, evals
    report.env_table(res.scores)                     # per-env IQM table (DataFrame)
    report.aggregate(report.score_matrices(res.scores, report.load_reference())[0])
    fig = report.plot_learning_curves(res.curves)    # matplotlib Figure
    report.write_report(["runs/a", "runs/b"], "report")
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime as _dt
import functools
import gzip
import io
import json
import math
import os
import sys
from typing import Any, Iterator, Mapping, Sequence

import matplotlib
import numpy as np
import pandas as pd
import yaml
from matplotlib.ticker import EngFormatter, MaxNLocator
from rliable import library as rly
from rliable import metrics as rly_metrics

from overlap_jax.run import runs
from overlap_jax.core.options import ConfigError
from overlap_jax.run.schema import CONF_DIR
from overlap_jax.envs import ENVS
from overlap_jax.run.stats import iqm

REFERENCE_FILE = os.path.join(CONF_DIR, "reference_scores.yaml")
RATIO_METRICS = ("ratio_mean", "ratio_p99", "ratio_max", "ratio_min")
TRUST_METRICS = ("clip_frac", "kl", "bc", "h2")
LOSS_METRICS = ("policy_loss", "value_loss", "entropy", "penalty")
# curves.csv.gz: the committed form of a run's metrics.csv (results/ leaves metrics.csv out):
# the columns every figure here draws, at most CURVE_POINTS updates per row
CURVES_FILE = "curves.csv.gz"
CURVE_COLUMNS = (("episode_return", "episode_length") + RATIO_METRICS + ("logr_max", "logr_min")
                 + TRUST_METRICS + LOSS_METRICS + ("explained_var", "grad_norm", "nonfinite"))
CURVE_POINTS = 200
AGGREGATE_NAMES = ("Median", "IQM", "Mean", "Optimality Gap")
# configuration values that never distinguish methods
_NOT_METHOD_KEYS = {"env", "algo", "seed", "seeds", "run_dir", "runs_root", "updates_per_chunk",
                    "progress", "logger", "eval_every", "eval_episodes", "yaml"}


# ---- loading ------------------------------------------------------------------------------


@dataclasses.dataclass
class Results:
    """What a set of run directories holds, in long form (pandas DataFrames).

    ``scores``: one row per (run dir, row): run, env, algo, method, row, seed, ``hp_*``,
    ``final_return`` (training episodes), ``eval_det``, ``eval_stoch`` (NaN without eval),
    ``score`` (the chosen evaluation return, else final_return) and ``score_source``.
    ``curves``: every metrics.csv row with run, env, algo, method (and row) added.
    ``evals``: every eval.csv row likewise (empty without evaluation episodes).
    """

    scores: Any
    curves: Any
    evals: Any
    runs: list[dict]
    eval_kind: str = "det"


def find_run_dirs(paths: Sequence[str]) -> list[str]:
    """The run directories named by ``paths``: a directory with ``summary.json`` is one; a
    directory without one stands for the run directories directly inside it. Anything else is
    a ``ConfigError``."""
    if not paths:
        raise ConfigError("no run directories given")
    out: list[str] = []
    for p in paths:
        if not os.path.isdir(p):
            raise ConfigError(f"{p}: no such run directory")
        if os.path.isfile(os.path.join(p, "summary.json")):
            out.append(p)
            continue
        inner = sorted(os.path.join(p, d) for d in os.listdir(p)
                       if os.path.isfile(os.path.join(p, d, "summary.json")))
        if not inner:
            raise ConfigError(f"{p}: no summary.json (not a finished run directory, and no run "
                              "directories inside it)")
        out.extend(inner)
    seen, unique = set(), []
    for p in out:
        key = os.path.realpath(p)
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def _read_json(path: str) -> dict:
    try:
        with open(path) as f:
            d = json.load(f)
    except (OSError, ValueError) as e:
        raise ConfigError(f"{path}: cannot read ({getattr(e, 'strerror', None) or e})".splitlines()[0]) from None
    if not isinstance(d, dict):
        raise ConfigError(f"{path}: not a JSON object")
    return d


def _read_csv(path: str, required: Sequence[str], cut: list[str] | None = None):
    """A run CSV as a DataFrame; a last line cut off mid-write is left out and its note appended
    to ``cut`` (``runs.read_csv_lines``); damage inside it is ``ConfigError``."""
    try:
        lines, note = runs.read_csv_lines(runs.csv_path(path))
        df = pd.read_csv(io.StringIO("".join(lines)))
        if note and cut is not None:
            cut.append(note)
    except FileNotFoundError:
        raise ConfigError(f"{path}: missing") from None
    except (OSError, ValueError) as e:  # pandas' EmptyDataError / ParserError are ValueErrors
        raise ConfigError(f"{path}: cannot read ({str(e).splitlines()[0]})") from None
    if df.empty:
        raise ConfigError(f"{path}: no rows (empty metrics)")
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise ConfigError(f"{path}: missing columns {', '.join(missing)}")
    return df


def write_curves(run_dir: str, points: int = CURVE_POINTS) -> str | None:
    """``run_dir/curves.csv.gz`` from its metrics.csv: every row's updates (evenly thinned to at
    most ``points`` per row, the first and last kept), the id columns and ``CURVE_COLUMNS``, 5
    significant digits. The report reads it where metrics.csv is absent (a fresh clone of
    results/). Returns its path, or None without a metrics.csv. Written all or nothing."""
    mpath = os.path.join(run_dir, "metrics.csv")
    if not os.path.exists(runs.csv_path(mpath)):
        return None
    df = _read_csv(mpath, ("seed", "update", "env_steps"))
    ids = [c for c in df.columns if c in ("row", "seed", "update", "env_steps") or c.startswith("hp_")]
    df = df[ids + [c for c in CURVE_COLUMNS if c in df.columns]]
    updates = np.sort(df["update"].unique())
    if len(updates) > points:  # the same updates for every row: curves stay comparable
        keep = updates[np.unique(np.round(np.linspace(0, len(updates) - 1, points)).astype(int))]
        df = df[df["update"].isin(keep)]
    path = os.path.join(run_dir, CURVES_FILE)
    text = df.to_csv(index=False, lineterminator="\n", float_format="%.5g")
    runs.write_text(path, gzip.compress(text.encode(), mtime=0))  # mtime 0: the same data, the same bytes
    return path


def _row_table(summary: dict, path: str) -> list[dict]:
    """``summary['rows']`` (sweeps), else one row per seed with no swept hyperparameters."""
    if "rows" in summary:
        rows = [{"row": int(r["row"]), "seed": int(r["seed"]), "hyper": dict(r.get("hyper") or {})}
                for r in summary["rows"]]
    else:
        seeds = summary.get("seeds")
        if not isinstance(seeds, list) or not seeds:
            raise ConfigError(f"{path}/summary.json: no 'seeds' or 'rows' list")
        rows = [{"row": i, "seed": int(s), "hyper": {}} for i, s in enumerate(seeds)]
    n = len(rows)
    fr = summary.get("final_return")
    if not isinstance(fr, list) or len(fr) != n:
        raise ConfigError(f"{path}/summary.json: 'final_return' must list one value per row ({n})")
    return rows


def _run_status(summary: dict) -> dict[str, Any]:
    """What a summary says about how its run ended: ``failed`` {row: update of the failure}
    (rows the NaN/Inf guard froze), ``interrupted`` (stopped before its last update) and
    ``updates_done`` / ``num_updates`` (over all memory spans)."""
    failed = {int(f["row"]): int(f.get("update", 0)) for f in summary.get("failed") or []
              if isinstance(f, dict) and "row" in f}
    total = runs.updates_total(summary)
    done = int(summary.get("updates_done", total) or 0)
    return {"failed": failed, "updates_done": done, "num_updates": total,
            "interrupted": bool(summary.get("interrupted")) or done < total}


def _flat_config(run_dir: str) -> dict:
    """Static and hyper values of the run (config.json), flat, for telling methods apart."""
    p = os.path.join(run_dir, "config.json")
    if not os.path.isfile(p):
        return {}
    d = _read_json(p)
    flat = {}
    for part in ("static", "hyper"):
        for k, v in (d.get(part) or {}).items():
            flat[k] = tuple(v) if isinstance(v, list) else v
    return {k: v for k, v in flat.items() if k not in _NOT_METHOD_KEYS}


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, tuple):
        return "[" + ",".join(_fmt(x) for x in v) + "]"
    return str(v)


def _run_tables(rd: str, cut: list[str]):
    """One run directory's (summary, rows, metrics or None, eval or None): a committed run may
    hold eval.csv and summary.json without its per-update metrics.csv (docs/paper.md); its
    curves then come from curves.csv.gz where committed. ``cut`` collects CSVs cut off mid-line."""
    summary = _read_json(os.path.join(rd, "summary.json"))
    for k in ("env", "algo"):
        if not isinstance(summary.get(k), str):
            raise ConfigError(f"{rd}/summary.json: no '{k}'")
    rows = _row_table(summary, rd)
    mpath = os.path.join(rd, "metrics.csv")
    if not os.path.exists(runs.csv_path(mpath)) and os.path.isfile(os.path.join(rd, CURVES_FILE)):
        mpath = os.path.join(rd, CURVES_FILE)
    has_eval = os.path.isfile(os.path.join(rd, "eval.csv"))
    metrics = (_read_csv(mpath, ("seed", "update", "env_steps"), cut)
               if os.path.exists(runs.csv_path(mpath)) or not has_eval else None)
    ev = _read_csv(os.path.join(rd, "eval.csv"), ("seed", "update", "env_steps"), cut) if has_eval else None
    seed_to_row = {r["seed"]: r["row"] for r in rows}
    for df in (metrics, ev):
        if df is not None and "row" not in df.columns:  # before sweeps: rows are the seeds in order
            df.insert(0, "row", df["seed"].map(seed_to_row))
    return summary, rows, metrics, ev


def _score_records(rd: str, summary: dict, rows: list, ev) -> list[dict]:
    """One record per row of the run: its final training return, final evaluations (the
    summary's, else eval.csv's last), failure and interruption status and hyperparameters."""
    cfg, st = _flat_config(rd), _run_status(summary)
    last_eval = {}
    if ev is not None:
        last = ev.sort_values("update").groupby("row").tail(1).set_index("row")
        last_eval = {c: last[c].to_dict() for c in ("return_det", "return_stoch") if c in last}
    out = []
    for i, r in enumerate(rows):
        def eval_score(kind: str) -> float:
            lst = summary.get(f"final_eval_return_{kind}")
            if isinstance(lst, list) and len(lst) == len(rows):
                return float(lst[i])
            return float(last_eval.get(f"return_{kind}", {}).get(r["row"], math.nan))

        # a multi-algo program's rows each carry their own algo (hp_algo)
        rec = {"run": rd, "env": summary["env"], "algo": str(r["hyper"].get("algo", summary["algo"])),
               "row": r["row"], "seed": r["seed"], "final_return": float(summary["final_return"][i]),
               "eval_det": eval_score("det"), "eval_stoch": eval_score("stoch"),
               "failed": r["row"] in st["failed"], "failed_update": st["failed"].get(r["row"], math.nan),
               "interrupted": st["interrupted"], "updates_done": st["updates_done"],
               "num_updates": st["num_updates"], "_config": {**cfg, **r["hyper"]}}
        rec.update({f"hp_{k}": v for k, v in r["hyper"].items()})
        out.append(rec)
    return out


def _scores_frame(records: list[dict], eval: str):
    """The score table: method labels, the chosen evaluation as the score (the final training
    return where a row has none) and whether a row enters the statistics."""
    scores = pd.DataFrame(records)
    scores["method"] = _method_labels(scores)
    scores = scores.drop(columns="_config")
    chosen = scores[f"eval_{eval}"]
    scores["score"] = chosen.where(chosen.notna(), scores["final_return"])
    scores["score_source"] = np.where(chosen.notna(), f"eval_{eval}", "final_return")
    # failed rows (NaN/Inf guard) and rows without a score enter no statistic
    scores["scored"] = ~scores["failed"] & np.isfinite(scores["score"].to_numpy(np.float64))
    return scores


def _tagged(frames: list, scores):
    """Per-update frames of all runs in one, each row tagged with its env, algo and method."""
    if not frames:
        return pd.DataFrame(columns=["run", "env", "algo", "method", "row", "seed", "update", "env_steps"])
    df = pd.concat(frames, ignore_index=True)
    key = scores.set_index(["run", "row"])
    df.insert(1, "env", df["run"].map(dict(zip(scores["run"], scores["env"]))))
    at = list(zip(df["run"], df["row"]))
    df.insert(2, "algo", [key["algo"].get(x) for x in at])
    df.insert(3, "method", [key["method"].get(x) for x in at])
    return df


def load(paths: Sequence[str], eval: str = "det") -> Results:
    """Load run directories (see ``find_run_dirs``); ``eval`` picks the deterministic ("det")
    or stochastic ("stoch") evaluation return as the score. Bad input -> ``ConfigError``."""
    if eval not in ("det", "stoch"):
        raise ConfigError(f"--eval must be det or stoch, got {eval!r}")
    records, curves, evals, runs_info = [], [], [], []
    for rd in find_run_dirs(paths):
        cut: list[str] = []
        summary, rows, metrics, ev = _run_tables(rd, cut)
        records += _score_records(rd, summary, rows, ev)
        st = _run_status(summary)
        for df, into in ((metrics, curves), (ev, evals)):
            if df is not None:
                df.insert(0, "run", rd)
                into.append(df)
        runs_info.append({"run": rd, "env": summary["env"], "algo": summary["algo"], "rows": len(rows),
                          "env_steps": int((metrics if metrics is not None else ev)["env_steps"].max()),
                          "curves": metrics is not None,
                          "eval": ev is not None or "final_eval_return_det" in summary,
                          "failed_rows": len(st["failed"]), **st, "failed": sorted(st["failed"]),
                          "truncated": cut, "csv_gaps": dict(summary.get("csv_gaps") or {})})
    scores = _scores_frame(records, eval)
    return Results(scores, _tagged(curves, scores), _tagged(evals, scores), runs_info, eval)


def frame_from_metrics(metrics: Mapping[str, Any], env: str, method: str, batch_size: int,
                       seeds: Sequence[int] | None = None):
    """In-memory metrics of ``jax.vmap(make_train(cfg))`` (``[seeds, num_updates]`` arrays) as
    a long DataFrame shaped like ``Results.curves``, so the plotting functions take it."""
    arrays = {k: np.asarray(v) for k, v in metrics.items()}
    n, k = next(iter(arrays.values())).shape[:2]
    seeds = list(range(n)) if seeds is None else list(seeds)
    update = np.tile(np.arange(1, k + 1), n)
    df = pd.DataFrame({"run": "<memory>", "env": env, "algo": method.split(" ")[0],
                       "method": method, "row": np.repeat(np.arange(n), k),
                       "seed": np.repeat(seeds, k), "update": update,
                       "env_steps": update * batch_size})
    for name, a in arrays.items():
        if a.shape[:2] == (n, k) and a.ndim == 2:
            df[name] = a.reshape(-1)
    return df


def load_runs(paths: Sequence[str], eval: str = "det"):
    """One row per (run dir, row) with its final scores; see ``Results.scores``."""
    return load(paths, eval).scores


def _method_labels(scores) -> list[str]:
    """algo, plus key=value for every config value that varies within its (env, algo)."""
    labels = [""] * len(scores)
    for _, grp in scores.groupby(["env", "algo"], sort=False):
        cfgs = list(grp["_config"])
        keys = sorted({k for c in cfgs for k in c})
        varying = [k for k in keys if len({c.get(k) for c in cfgs}) > 1]
        for idx, c in zip(grp.index, cfgs):
            algo = scores.at[idx, "algo"]
            extra = ", ".join(f"{k}={_fmt(c.get(k))}" for k in varying)
            labels[scores.index.get_loc(idx)] = f"{algo} ({extra})" if extra else algo
    return labels


BEST_RUN = "best_run"  # a reference max: the best scored row of the env among the runs loaded


def load_reference(path: str | None = None) -> dict[str, dict]:
    """Per-env ``{"min", "max", "min_source", "max_source"}`` from the reference-score YAML;
    envs whose ``max`` is null are left out; ``max: best_run`` stays a string until
    ``resolve_reference`` sets it from the scores being normalised."""
    path = path or REFERENCE_FILE
    try:
        with open(path) as f:
            d = yaml.safe_load(f)
    except OSError as e:
        raise ConfigError(f"{path}: cannot read reference scores ({e.strerror or e})") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(d, dict) or not isinstance(d.get("envs"), dict):
        raise ConfigError(f"{path}: expected a mapping 'envs: {{env: {{min: .., max: ..}}}}'")
    out = {}
    for env, ref in d["envs"].items():
        if not isinstance(ref, dict) or "min" not in ref or "max" not in ref:
            raise ConfigError(f"{path}: env {env!r} needs 'min' and 'max' (max may be null)")
        if ref["max"] is None or ref["min"] is None:
            continue
        lo, hi = ref["min"], ref["max"]
        if hi == BEST_RUN:  # resolved against the loaded scores (resolve_reference)
            if not isinstance(lo, (int, float)) or isinstance(lo, bool):
                raise ConfigError(f"{path}: env {env!r} needs a number min, got {lo!r}")
            out[env] = {"min": float(lo), "max": BEST_RUN, "min_source": ref.get("min_source", ""),
                        "max_source": ref.get("max_source", "")}
            continue
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (lo, hi)) or not lo < hi:
            raise ConfigError(f"{path}: env {env!r} needs numbers min < max, got {lo!r}, {hi!r}")
        out[env] = {"min": float(lo), "max": float(hi), "min_source": ref.get("min_source", ""),
                    "max_source": ref.get("max_source", "")}
    return out


def resolve_reference(ref: Mapping[str, dict], scores) -> dict[str, dict]:
    """``ref`` with every ``max: best_run`` replaced by the best scored row of that env in
    ``scores`` (the env's own scale: a port such as Brax's humanoid has no published score of
    its own task); an env whose best row does not beat its ``min`` is left out."""
    out = {}
    ok = scores[scored_mask(scores)] if len(scores) else scores
    for env, r in ref.items():
        if r["max"] != BEST_RUN:
            out[env] = dict(r)
            continue
        x = ok[ok["env"] == env]["score"].to_numpy(np.float64) if len(ok) else np.array([])
        if len(x) and float(x.max()) > r["min"]:
            out[env] = {**r, "max": float(x.max()),
                        "max_source": f"the best seed of any method in these runs ({r['max_source']})"}
    return out


# ---- statistics (all through rliable) -----------------------------------------------------


@contextlib.contextmanager
def numpy_seed(seed: int | None) -> Iterator[None]:
    """rliable's stratified bootstrap draws from numpy's global RNG: seed it for the duration
    and restore the caller's state afterwards."""
    if seed is None:
        yield
        return
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def _aggregate_func(x: np.ndarray) -> np.ndarray:
    return np.array([rly_metrics.aggregate_median(x), rly_metrics.aggregate_iqm(x),
                     rly_metrics.aggregate_mean(x), rly_metrics.aggregate_optimality_gap(x)])


def aggregate(score_dict: Mapping[str, np.ndarray], reps: int = 2000, seed: int | None = 0,
              ci: float = 0.95):
    """Median, IQM, mean and optimality gap (rliable) of ``[num_runs, num_tasks]`` score
    matrices, with stratified-bootstrap CIs (``rliable.library.get_interval_estimates``).

    Returns ``(point, interval)``: ``point[method]`` is an array in ``AGGREGATE_NAMES`` order,
    ``interval[method]`` its ``[2, 4]`` lower/upper bounds. ``seed`` fixes numpy's global RNG
    (which rliable's bootstrap uses) for the call and restores it afterwards.
    """
    with numpy_seed(seed):
        return rly.get_interval_estimates(dict(score_dict), _aggregate_func, reps=reps,
                                              confidence_interval_size=ci)


def aggregate_table(point: Mapping[str, np.ndarray], interval: Mapping[str, np.ndarray]):
    """``aggregate``'s output as a DataFrame: one row per method, value/lo/hi per statistic."""
    rows = []
    for m, p in point.items():
        rec = {"method": m}
        for j, name in enumerate(AGGREGATE_NAMES):
            rec[name] = float(p[j])
            rec[f"{name} lo"], rec[f"{name} hi"] = (float(v) for v in interval[m][:, j])
        rows.append(rec)
    return pd.DataFrame(rows).set_index("method")


def probability_of_improvement(score_dict: Mapping[str, np.ndarray], baseline: str,
                               reps: int = 2000, seed: int | None = 0, ci: float = 0.95):
    """P(X > baseline) for every other method X (``rliable.metrics.probability_of_improvement``,
    averaged over tasks) with stratified independent-bootstrap CIs. Returns ``(point, interval)``
    keyed ``"X,baseline"``."""
    pairs = {f"{m},{baseline}": (s, score_dict[baseline]) for m, s in score_dict.items()
             if m != baseline}
    if not pairs:
        return {}, {}
    with numpy_seed(seed):
        return rly.get_interval_estimates(
            pairs, lambda x, y: np.array([rly_metrics.probability_of_improvement(x, y)]), reps=reps,
            confidence_interval_size=ci)


def performance_profiles(score_dict: Mapping[str, np.ndarray], taus: np.ndarray | None = None,
                         reps: int = 2000, seed: int | None = 0):
    """Score-distribution performance profiles (fraction of runs with normalised score > tau)
    with bootstrap CIs (``rliable.library.create_performance_profile``). Returns
    ``(taus, profiles, cis)``."""
    if taus is None:
        top = max([1.0] + [float(np.max(s)) for s in score_dict.values()])
        taus = np.linspace(0.0, top, 81)
    with numpy_seed(seed):
        prof, cis = rly.create_performance_profile(dict(score_dict), taus, reps=reps)
    return taus, prof, cis


def scored_mask(scores) -> np.ndarray:
    """Rows that enter statistics: not failed (NaN/Inf guard) and with a finite score. Frames
    without a ``failed`` column (built by hand) count every finite score."""
    ok = np.isfinite(scores["score"].to_numpy(np.float64))
    if "failed" in scores:
        ok &= ~scores["failed"].to_numpy(bool)
    return ok


def env_table(scores, reps: int = 2000, seed: int | None = 0, ci: float = 0.95):
    """Per (env, method): number of scored rows ``n`` (failed rows left out, counted in
    ``failed`` of ``rows``), IQM of ``score`` across them and its bootstrap CI (rliable, one
    task), mean and std; NaN statistics where no row is left. A long DataFrame indexed by
    (env, method)."""
    recs = []
    for (env, method), grp in scores.groupby(["env", "method"], sort=False):
        x = grp["score"].to_numpy(np.float64)[scored_mask(grp)][:, None]
        lo = hi = math.nan
        if len(x) > 1:
            point, interval = _iqm_ci({method: x}, reps, seed, ci)
            lo, hi = (float(v) for v in np.ravel(interval[method]))
        stats = ({"IQM": iqm(x), "mean": float(x.mean()), "std": float(x.std())} if len(x) else
                 {"IQM": math.nan, "mean": math.nan, "std": math.nan})
        recs.append({"env": env, "method": method, "n": len(x), "IQM lo": lo, "IQM hi": hi,
                     "rows": len(grp), "failed": int(len(grp) - len(x)), **stats})
    return pd.DataFrame(recs).set_index(["env", "method"])


def _iqm_ci(score_dict, reps, seed, ci):
    with numpy_seed(seed):
        return rly.get_interval_estimates(
            score_dict, lambda x: np.array([rly_metrics.aggregate_iqm(x)]), reps=reps,
            confidence_interval_size=ci)


def score_matrices(scores, reference: Mapping[str, dict], methods: Sequence[str] | None = None,
                   envs: Sequence[str] | None = None) -> tuple[dict[str, np.ndarray], list[str], list[str]]:
    """Normalised ``[num_runs, num_tasks]`` matrices per method, as rliable wants them.

    Normalised score = (score - min) / (max - min) with the per-env reference. Failed rows
    (``scored_mask``) are left out first; only envs with a reference enter; methods that lack
    one of those envs (or whose every row failed there) are left out; where a method has
    different numbers of rows on different envs, the first ``min`` rows (by seed) of each are
    used. Returns ``(matrices, envs used, notes)``.
    """
    notes = []
    reference = resolve_reference(reference, scores)  # max: best_run -> this frame's best row
    all_envs = list(dict.fromkeys(scores["env"]))
    envs = [e for e in (envs or all_envs) if e in all_envs]
    unref = [e for e in envs if e not in reference]
    if unref:
        notes.append("no reference score, left out of the normalised aggregates: " + ", ".join(unref))
    envs = [e for e in envs if e in reference]
    if not envs:
        return {}, envs, notes
    methods = list(methods or dict.fromkeys(scores["method"]))
    had = {(e, m) for e, m in zip(scores["env"], scores["method"])}
    scores = scores[scored_mask(scores)]
    out = {}
    for m in methods:
        sub = scores[scores["method"] == m]
        have = set(sub["env"])
        lacking = [e for e in envs if e not in have]
        dead = [e for e in lacking if (e, m) in had]
        if dead:
            notes.append(f"{m}: every row failed on {', '.join(dead)}; shown as failed, not scored")
        if len(lacking) > len(dead):
            notes.append(f"{m}: no runs on {', '.join(e for e in lacking if e not in dead)}; "
                         "left out of the aggregates")
        if lacking:
            continue
        cols = [sub[sub["env"] == e].sort_values(["seed", "run"])["score"].to_numpy(np.float64)
                for e in envs]
        n = min(len(c) for c in cols)
        if n < max(len(c) for c in cols):
            notes.append(f"{m}: {', '.join(f'{e} {len(c)}' for e, c in zip(envs, cols))} rows; "
                         f"the first {n} per env enter the aggregates")
        mat = np.stack([c[:n] for c in cols], axis=1)
        lo = np.array([reference[e]["min"] for e in envs])
        hi = np.array([reference[e]["max"] for e in envs])
        out[m] = (mat - lo) / (hi - lo)
    return (out if envs else {}), envs, notes


# ---- figures -------------------------------------------------------------------------------


@functools.cache
def _figure_modules():
    """``(pyplot, seaborn, rliable.plot_utils)``, imported at the first figure: importing pyplot
    fixes matplotlib's backend (seaborn and plot_utils import it too), so the backend is chosen
    here first, and only where a figure is drawn."""
    if ("matplotlib.pyplot" not in sys.modules and "ipykernel" not in sys.modules
            and not os.environ.get("MPLBACKEND")):
        matplotlib.use("Agg")  # files only, never a display; notebooks keep their own backend
    # deferred: pyplot must follow the backend choice above
    import matplotlib.pyplot as plt
    import seaborn as sns
    from rliable import plot_utils

    return plt, sns, plot_utils


def pyplot():
    return _figure_modules()[0]


PALETTE = "tab10"  # ten hues that stay apart (tab20's light/dark pairs and seaborn's two oranges do not)
LINESTYLES = ("-", "--", ":", "-.")
MARKERS = ("o", "s", "^", "D", "v", "P", "X")  # 7, coprime with the palette's 10: see method_styles


def _method_group(method: str) -> str:
    """The algo a method label starts with: ``"bppo (ent_coef=0) †"`` -> ``"bppo"``."""
    return method.split(" ")[0]


def method_styles(methods: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``{method: {"color", "ls", "marker"}}``, no two methods alike. The variants of one algo
    (``bppo (ent_coef=0)``, ``bppo (ent_coef=0.01)``) share a colour and a marker and differ by
    line style; algos take the next slot ``g``, colour ``g % 10`` and marker ``g % 7``, so the
    (colour, marker) pair repeats only after 70 slots; an algo with more variants than line
    styles continues in a new slot."""
    cmap = pyplot().get_cmap(PALETTE)
    groups: dict[str, list[str]] = {}
    for m in dict.fromkeys(methods):
        groups.setdefault(_method_group(m), []).append(m)
    out, slot = {}, -1
    for members in groups.values():
        for j, m in enumerate(members):
            slot += j % len(LINESTYLES) == 0
            out[m] = {"color": cmap(slot % cmap.N), "ls": LINESTYLES[j % len(LINESTYLES)],
                      "marker": MARKERS[slot % len(MARKERS)]}
    return out


def method_colors(methods: Sequence[str]) -> dict[str, Any]:
    """Each method's colour in ``method_styles`` (for the figures that draw bars, not lines:
    their rows are labelled, so a colour shared by two algos is never the only cue)."""
    return {m: s["color"] for m, s in method_styles(methods).items()}


def seeds_text(counts: Sequence[int]) -> str:
    """The seeds a figure or table shows, from its cells' seed counts: ``"16 seeds"``, or the
    range where the cells differ (``"8-16 seeds"``), never the largest count alone."""
    n = sorted({int(c) for c in counts})
    if not n:
        return "no seeds"
    text = str(n[0]) if len(n) == 1 else f"{n[0]}-{n[-1]}"
    return f"{text} seed{'' if n == [1] else 's'}"


def _seed_counts(df, method: str = "method") -> list[int]:
    """The number of rows (run, row: one seed each) of every method in ``df``."""
    return df.drop_duplicates(["run", "row", method]).groupby(method).size().tolist()


def legend_below(fig, entries: Mapping[str, Any], max_cols: int = 4, fontsize: float = 9) -> None:
    """Lay the panels out and put the legend in a block of its own below them: the figure grows
    by the block's height (the panels keep theirs), in as many columns as fit its width, widened
    to three columns where more than eight entries would stack in fewer, so the legend covers no
    curve, title or tick label."""
    # tight_layout leaves a suptitle out of its reckoning: keep a line of room for one above
    title = fig.get_suptitle()  # matplotlib >= 3.8 (pyproject)
    if not entries:
        fig.tight_layout(rect=(0, 0, 1, 1 - 0.45 / fig.get_size_inches()[1] if title else 1))
        return
    entry = 0.75 + 0.07 * max(len(str(k)) for k in entries)  # inches: the line sample, then the label
    w, h = fig.get_size_inches()
    w = max(w, min(len(entries), 3 if len(entries) > 8 else 1, max_cols) * entry + 0.3)
    ncol = max(1, min(len(entries), max_cols, int((w - 0.3) // entry)))
    block = 0.21 * -(-len(entries) // ncol) + 0.25
    fig.set_size_inches(w, h + block)
    fig.tight_layout(rect=(0, block / (h + block), 1, 1 - 0.45 / (h + block) if title else 1))
    fig.legend(list(entries.values()), list(entries), loc="lower center", bbox_to_anchor=(0.5, 0.0),
               ncol=ncol, frameon=False, fontsize=fontsize)


SMOOTH = 10
"""Updates in the trailing mean that smooths each seed's per-update curve before the band across
seeds is taken (``smooth=1``: raw); metrics.csv keeps the raw values."""


def smoothed(df, metric: str, window: int, x: str = "env_steps"):
    """``df`` with ``metric`` replaced per (run, row) by its trailing mean over ``window``
    consecutive points (fewer at the start)."""
    if window <= 1:
        return df
    df = df.sort_values(["run", "row", x])
    df[metric] = df.groupby(["run", "row"], sort=False)[metric].transform(
        lambda v: v.rolling(window, min_periods=1).mean())
    return df


def env_title(env: str) -> str:
    """The env that ran (``EnvInfo.label``: Brax's ``humanoid`` is not ``Humanoid-v5``)."""
    return ENVS[env].label if env in ENVS else env


BAND = "IQM across seeds; shaded: interquartile range (25th-75th percentile) across seeds"


def curve_band(g, x: str, metric: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per value of ``x``: (xs, IQM, 25th and 75th percentile) of ``metric`` across rows. All
    three are within the rows' own range, so the band never crosses a physical limit (a
    return above CartPole's 500, a value loss below 0), as mean +- std does."""
    grp = g.groupby(x)[metric]
    q = grp.quantile([0.25, 0.75]).unstack().sort_index()
    mid = grp.agg(lambda v: iqm(v.dropna().to_numpy(np.float64)) if v.notna().any()
                  else np.nan).reindex(q.index)
    return q.index.to_numpy(), mid.to_numpy(np.float64), q[0.25].to_numpy(np.float64), q[0.75].to_numpy(np.float64)


def _curve_grid(df, metrics: Sequence[str], colors=None, x: str = "env_steps",
                logy: Sequence[str] = (), ncols: int = 3, smooth: int = 1, ylabel: str | None = None):
    """One panel per (env, metric), one line per method: the IQM across rows (seeds) at each
    x, shaded between the 25th and 75th percentiles (``curve_band``), each row's curve first
    smoothed over ``smooth`` points (``smoothed``). Several metrics: a row of panels per env;
    one metric: the envs wrapped into ``ncols`` columns. Each method has its own colour x line
    style x marker (``method_styles``); each panel's title says how many seeds it draws; the
    legend sits in a block below the panels (``legend_below``)."""
    plt = pyplot()
    envs = _order_envs(df["env"])
    styles = method_styles(list(colors or {}) + list(df["method"]))
    for m, c in (colors or {}).items():
        styles[m] = {**styles[m], "color": c}
    panels = [(e, m) for e in envs for m in metrics]
    if len(metrics) > 1:
        nrows, ncol = len(envs), len(metrics)
    else:
        ncol = min(ncols, len(envs))
        nrows = -(-len(envs) // ncol)
    titles = [f"{env_title(env)}, {seeds_text(_seed_counts(df[df['env'] == env]))}"
              + (f": {metric}" if len(metrics) > 1 else "") for env, metric in panels]
    # a panel at least as wide as its title at fontsize 10 (~0.085 in a character), so that
    # neighbouring titles do not run into each other
    width = max(3.8, 0.085 * max(map(len, titles)))
    fig, axes = plt.subplots(nrows, ncol, squeeze=False, figsize=(width * ncol + 0.4, 2.9 * nrows + 0.5))
    flat = list(axes.ravel())
    for ax in flat[len(panels):]:
        ax.set_visible(False)
    for ax, (env, metric), title in zip(flat, panels, titles):
        sub = df[df["env"] == env]
        ax.set_title(title, fontsize=10)
        if metric not in sub.columns or sub[metric].isna().all():
            ax.text(0.5, 0.5, "not recorded", ha="center", va="center", transform=ax.transAxes)
            continue
        order = {m: i for i, m in enumerate(styles)}
        groups = sorted(smoothed(sub.copy(), metric, smooth, x).groupby("method", sort=False),
                        key=lambda kv: order[kv[0]])
        for k, (method, g) in enumerate(groups):
            xs, mid, lo, hi = curve_band(g, x, metric)
            if metric in logy:  # a log axis cannot show values <= 0: floor the band at the data
                lo = np.maximum(lo, np.nanmin(g[metric].to_numpy()[g[metric].to_numpy() > 0], initial=np.inf))
            st = styles[method]
            every = max(1, len(xs) // 6)  # 6 markers a line, staggered so that lines' markers do not coincide
            ax.plot(xs, mid, color=st["color"], ls=st["ls"], marker=st["marker"], ms=4,
                    markevery=(k * every // max(1, len(groups)), every), label=method, lw=1.4)
            ax.fill_between(xs, lo, hi, color=st["color"], alpha=0.15, lw=0)
        if metric in logy:
            ax.set_yscale("log")
        ax.set_xlabel("env steps" if x == "env_steps" else x)
        if ylabel:
            ax.set_ylabel(ylabel)
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 50k, 1M: no overlapping labels
        ax.grid(alpha=0.3)
    labels: dict[str, Any] = {}
    for ax in flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            labels.setdefault(lab, h)
    legend_below(fig, {m: labels[m] for m in styles if m in labels})  # in the methods' order
    return fig


def plot_learning_curves(curves, metric: str = "episode_return", colors=None, smooth: int = SMOOTH):
    """Training-episode return (or ``metric``) vs env steps, IQM and interquartile range across
    seeds, one panel per env."""
    return _curve_grid(curves, [metric], colors, smooth=smooth, ylabel=metric.replace("_", " "))


def plot_eval_curves(evals, kind: str = "det", colors=None):
    """Evaluation return (``return_det``/``return_stoch``) vs env steps, IQM and interquartile
    range across seeds."""
    return _curve_grid(evals, [f"return_{kind}"], colors,
                       ylabel=f"eval return ({'deterministic' if kind == 'det' else 'stochastic'})")


def plot_ratio_diagnostics(curves, colors=None, smooth: int = SMOOTH):
    """mean, p99, max and min of r = pi_theta / pi_old per update (the paper's ratio plots)."""
    return _curve_grid(curves, RATIO_METRICS, colors, logy=("ratio_max",), smooth=smooth)


def plot_trust_region(curves, colors=None, smooth: int = SMOOTH):
    """Clip fraction, KL(old||new), BC and H^2 sample estimates over training."""
    return _curve_grid(curves, TRUST_METRICS, colors, smooth=smooth)


def plot_losses(curves, colors=None, smooth: int = SMOOTH):
    """Policy loss, value loss, entropy and penalty over training."""
    return _curve_grid(curves, LOSS_METRICS, colors, smooth=smooth)


def plot_aggregates(point, interval, colors=None, seeds: str | None = None):
    """Median / IQM / Mean / Optimality Gap with their 95% CIs, one panel per statistic, one
    row per method (a bar from the CI's low to its high end, a dot and tick at the estimate);
    four x ticks a panel and room between panels, so tick labels never meet. ``seeds``
    (``seeds_text``) goes into the title."""
    plt = pyplot()
    methods = list(point)
    colors = colors or method_colors(methods)
    label_w = 0.09 * max(len(m) for m in methods) + 0.3  # inches: the method names on the left
    fig, axes = plt.subplots(1, len(AGGREGATE_NAMES), sharey=True, squeeze=False,
                             figsize=(2.4 * len(AGGREGATE_NAMES) + label_w, 0.3 * len(methods) + 1.3))
    for j, (ax, name) in enumerate(zip(axes[0], AGGREGATE_NAMES)):
        for i, m in enumerate(methods):
            lo, hi = (float(v) for v in np.asarray(interval[m])[:, j])
            ax.barh(i, hi - lo, left=lo, height=0.6, color=colors.get(m), alpha=0.75)
            # a dot as well as the tick: a CI of width 0 (every seed at the same score) has no bar
            ax.plot(float(np.ravel(point[m])[j]), i, "o", ms=4.5, color=colors.get(m), mec="black", mew=0.6)
            ax.vlines(float(np.ravel(point[m])[j]), i - 0.3, i + 0.3, color="black", lw=1.2)
        ax.use_sticky_edges = False  # bars' edges would hold the limits there, margins or not
        ax.margins(x=0.06)  # estimates at a limit (IQM 1, gap 0) stay inside the panel
        ax.set_title(name, fontsize=10)
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.tick_params(axis="x", labelsize=8)
        ax.grid(axis="x", alpha=0.3)
        ax.set_xlabel("normalised score", fontsize=9)
    axes[0, 0].set_yticks(range(len(methods)), methods, fontsize=9)
    axes[0, 0].set_ylim(len(methods) - 0.5, -0.5)  # the first method on top
    if seeds:
        fig.suptitle(f"95% stratified-bootstrap CIs; {seeds}", fontsize=10)
    fig.tight_layout(w_pad=1.5)
    return fig


def plot_profiles(taus, profiles, cis, colors=None, seeds: str | None = None):
    """Performance profiles (the fraction of runs with a normalised score above tau) with their
    95% bootstrap bands, one line per method in its own ``method_styles`` style, the legend in a
    block below the axes. ``seeds`` (``seeds_text``) goes into the title."""
    plt = pyplot()
    methods = list(profiles)
    styles = method_styles(list(colors or {}) + methods)
    for m, c in (colors or {}).items():
        styles[m] = {**styles[m], "color": c}
    fig, ax = plt.subplots(figsize=(6.4, 4))
    every = max(1, len(taus) // 6)
    for k, m in enumerate(methods):
        st = styles[m]
        ax.plot(taus, profiles[m], color=st["color"], ls=st["ls"], marker=st["marker"], ms=4, lw=1.4,
                markevery=(k * every // len(methods), every), label=m)
        if cis is not None and m in cis:
            lo, hi = cis[m]
            ax.fill_between(taus, lo, hi, color=st["color"], alpha=0.1, lw=0)
    ax.set_xlabel(r"normalised score $\tau$")
    ax.set_ylabel(r"fraction of runs with score $> \tau$")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    if seeds:
        ax.set_title(seeds, fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    legend_below(fig, dict(zip(labels, handles)))
    return fig


def plot_improvement(point, interval, seeds: str | None = None):
    """rliable's probability-of-improvement plot, P(X > Y) with CIs; ``seeds`` (``seeds_text``)
    goes into the title."""
    plt, _, plot_utils = _figure_modules()
    fig, ax = plt.subplots(figsize=(5, 0.6 * len(point) + 1.5))
    plot_utils.plot_probability_of_improvement(
        {k: np.ravel(v)[0] for k, v in point.items()},
        {k: np.ravel(v) for k, v in interval.items()}, ax=ax, figsize=(5, 3))
    if seeds:
        fig.suptitle(seeds, fontsize=10)
    fig.tight_layout()
    return fig


def save_figure(fig, out_dir: str, name: str) -> list[str]:
    """Write ``name.png`` and ``name.svg`` under ``out_dir``; close the figure. No date in the
    SVG's metadata, so that the same data write the same files."""
    plt = pyplot()
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for ext in ("png", "svg"):
        p = os.path.join(out_dir, f"{name}.{ext}")
        fig.savefig(p, dpi=120, bbox_inches="tight", metadata={"Date": None} if ext == "svg" else None)
        paths.append(p)
    plt.close(fig)
    return paths


# ---- the Markdown report -------------------------------------------------------------------


def _num(x: float) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    a = abs(x)
    if a >= 1000:
        return f"{x:.0f}"
    if a >= 100:
        return f"{x:.1f}"
    if a >= 1:
        return f"{x:.2f}"
    return f"{x:.3f}"


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def order_methods(methods: Sequence[str], baseline: str) -> list[str]:
    methods = list(dict.fromkeys(methods))
    return sorted(methods, key=lambda m: (m.split(" ")[0] != baseline, m))


def _order_envs(envs: Sequence[str]) -> list[str]:
    order = {e: i for i, e in enumerate(ENVS)}
    return sorted(dict.fromkeys(envs), key=lambda e: (order.get(e, len(order)), e))


FAILED_MARK, INTERRUPTED_MARK = "†", "‡"


@dataclasses.dataclass
class Marks:
    """How the rows of each (env, method) ended, for markers and footnotes: every table cell
    and method name that shows a number of failed rows (left out) carries ``FAILED_MARK``, of
    an interrupted run ``INTERRUPTED_MARK``."""

    failed: dict[tuple[str, str], tuple[int, int, int]]  # (env, method) -> failed, rows, first update
    interrupted: dict[tuple[str, str], list[str]]  # (env, method) -> ["RUN: 8/16 updates", ...]

    @classmethod
    def of(cls, scores) -> "Marks":
        failed, interrupted = {}, {}
        for (env, m), g in scores.groupby(["env", "method"], sort=False):
            bad = g[g["failed"]] if "failed" in g else g.iloc[:0]
            if len(bad):
                failed[(env, m)] = (len(bad), len(g), int(np.nanmin(bad["failed_update"])))
            if "interrupted" in g and g["interrupted"].any():
                runs_ = g[g["interrupted"]].drop_duplicates("run")
                interrupted[(env, m)] = [f"`{r.run}`: {r.updates_done}/{r.num_updates} updates"
                                         for r in runs_.itertuples()]
        return cls(failed, interrupted)

    def cell(self, env: str, m: str) -> str:
        return ((f" {FAILED_MARK}" if (env, m) in self.failed else "")
                + (f" {INTERRUPTED_MARK}" if (env, m) in self.interrupted else ""))

    def label(self, m: str) -> str:
        """``m`` with the markers of any of its envs."""
        f = any(k[1] == m for k in self.failed)
        i = any(k[1] == m for k in self.interrupted)
        return m + (f" {FAILED_MARK}" if f else "") + (f" {INTERRUPTED_MARK}" if i else "")

    def all_failed(self, env: str, m: str) -> bool:
        f = self.failed.get((env, m))
        return f is not None and f[0] == f[1]

    def footnotes(self) -> list[str]:
        out = []
        for (env, m), (k, n, u) in self.failed.items():
            what = ("every row failed: not scored, shown as failed" if k == n else
                    f"{k} of {n} rows failed and are left out of every statistic")
            out.append(f"{FAILED_MARK} {m} on {env_title(env)}: {what} (NaN/Inf guard; first "
                       f"failure at update {u}).")
        for (env, m), lst in self.interrupted.items():
            out.append(f"{INTERRUPTED_MARK} {m} on {env_title(env)}: interrupted run, scored where "
                       f"it stopped ({'; '.join(lst)}); resume it with `python -m overlap_jax.train "
                       "resume=RUN_DIR`.")
        return out

    def caption(self, curves: bool = True) -> str:
        """What a figure caption adds: which rows are left out and which runs stopped early."""
        text = ""
        if self.failed:
            k = sum(v[0] for v in self.failed.values())
            dead = sorted({m for (e, m) in self.failed if self.all_failed(e, m)})
            text += (f" {FAILED_MARK} {k} failed row(s) (NaN/Inf guard) are left out"
                     + (f"; every row of {', '.join(dead)} failed, so it is not drawn" if dead and curves else "")
                     + ".")
        if self.interrupted:
            text += f" {INTERRUPTED_MARK} interrupted run(s): " + "; ".join(
                f"{m} {', '.join(v)}" for (e, m), v in self.interrupted.items()) + "."
        return text


def _run_status_text(r: dict) -> str:
    parts = []
    if r.get("failed_rows"):
        parts.append(f"{r['failed_rows']} of {r['rows']} rows failed {FAILED_MARK}")
    if r.get("interrupted"):
        parts.append(f"interrupted at {r['updates_done']}/{r['num_updates']} updates {INTERRUPTED_MARK}")
    parts += [f"not complete: {t}" for t in r.get("truncated") or ()]
    # a CSV deleted before a resume: its lines up to that checkpoint are gone (summary's csv_gaps)
    parts += [f"{name} lacks updates 1-{upto} (missing when resumed)" for name, upto in
              sorted((r.get("csv_gaps") or {}).items())]
    return "; ".join(parts) or "complete"


def write_report(paths: Sequence[str], out: str, baseline: str = "ppo", eval: str = "det",
                 reps: int = 2000, seed: int = 0, reference: str | None = None,
                 log=print, smooth: int = SMOOTH) -> str:
    """Build ``out/report.md`` and ``out/figures/*`` from run directories; returns the path of
    report.md. Input errors raise ``ConfigError`` before anything is written. Failed rows and
    interrupted runs are marked wherever a number of theirs is shown (``Marks``)."""
    res = load(paths, eval)
    for t in (t for r in res.runs for t in r.get("truncated") or ()):
        print(f"overlap_jax.report: warning: {t}; reported without that line, and not as complete",
              file=sys.stderr)
    ref = resolve_reference(load_reference(reference), res.scores)
    if not isinstance(reps, int) or reps < 10:
        raise ConfigError(f"--reps must be an integer >= 10, got {reps!r}")
    if not isinstance(smooth, int) or smooth < 1:
        raise ConfigError(f"--smooth must be an integer >= 1 (1: raw curves), got {smooth!r}")
    try:
        os.makedirs(os.path.join(out, "figures"), exist_ok=True)
    except OSError as e:
        raise ConfigError(f"cannot write to {out!r}: {e.strerror or e}") from None
    scores = res.scores
    envs = _order_envs(scores["env"])
    methods = order_methods(scores["method"], baseline)
    marks = Marks.of(scores)
    notes: list[str] = []
    md = _intro_md(res, envs, methods, marks, eval, reps, seed, notes)
    md += _env_table_md(scores, envs, methods, marks, reps, seed)
    figures: list[tuple[str, str, str]] = []
    md += _aggregates_md(scores, ref, envs, methods, marks, baseline, reps, seed, reference,
                         os.path.join(out, "figures"), notes, figures)
    figures = _curve_figures(res, methods, marks, eval, os.path.join(out, "figures"), smooth) + figures
    md.append("## Figures\n")
    md.append("Each figure is also written as SVG next to its PNG.\n")
    bare = [r["run"] for r in res.runs if not r.get("curves", True)]
    if bare:  # committed without metrics.csv: scores and evaluation curves only
        md.append(f"No per-update curves for {', '.join(f'`{x}`' for x in bare)}: its metrics.csv is not "
                  "here (results are committed without it); scores and evaluation curves come from "
                  "summary.json and eval.csv.\n")
    for name, caption, path in figures:
        md.append(f"### {caption}\n\n![{name}](figures/{os.path.basename(path)})\n")
    md.append("## Run directories\n")
    md.append(_md_table(["Run directory", "env", "algo", "rows", "env steps per row", "eval", "status"], [
        [f"`{r['run']}`", r["env"], r["algo"], r["rows"], r["env_steps"],
         "yes" if r["eval"] else "no", _run_status_text(r)] for r in res.runs]) + "\n")
    if notes:
        md.append("## Notes\n")
        md.append("\n".join(f"- {n}" for n in notes) + "\n")

    path = os.path.join(out, "report.md")
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write("\n".join(md))
    os.replace(tmp, path)
    scores.to_csv(os.path.join(out, "scores.csv"), index=False)
    log(f"report: {path} ({len(figures)} figures, {len(res.runs)} run directories)")
    return path


def _intro_md(res: Results, envs, methods, marks: Marks, eval: str, reps: int, seed: int,
              notes: list[str]) -> list[str]:
    scores = res.scores
    src = scores["score_source"]
    kind = "deterministic" if eval == "det" else "stochastic"
    md = ["# overlap_jax report\n"]
    md.append(f"{len(res.runs)} run directories, {len(scores)} rows (seeds x grid points); "
              f"envs: {', '.join(envs)}; methods: {', '.join(marks.label(m) for m in methods)}. "
              "Written by `overlap_jax.report` (no date: the same runs give the same file).\n")
    n_failed = int(scores["failed"].sum())
    if n_failed or marks.interrupted:
        md.append((f"**{n_failed} of {len(scores)} rows failed** (stopped by the NaN/Inf guard, "
                   f"marked {FAILED_MARK}) and are left out of every statistic and figure. "
                   if n_failed else "")
                  + (f"**{sum(len(v) for v in marks.interrupted.values())} interrupted run(s)** "
                     f"(marked {INTERRUPTED_MARK}) are scored where they stopped. "
                     if marks.interrupted else "") + "See the footnotes under each table.\n")
    if (src == "final_return").all():
        md.append("Score: **training-episode return** (`final_return`: mean over the last updates' "
                  "finished episodes, stochastic policy); these runs have no evaluation episodes.\n")
    else:
        md.append(f"Score: final **evaluation return, {kind} policy** (the last evaluation of each "
                  "seed)." + (" Rows without evaluation episodes use the training-episode "
                              "`final_return` instead." if (src == "final_return").any() else "") + "\n")
        if (src == "final_return").any():
            fb = scores.loc[src == "final_return", "run"].unique()
            notes.append("training returns instead of evaluation returns for: " + ", ".join(fb))
    md.append(f"Aggregate statistics, bootstrap CIs (95%, {reps} replications, numpy seed {seed}), "
              "probabilities of improvement and performance profiles are computed with "
              "[rliable](https://github.com/google-research/rliable) (Agarwal et al., 2021).\n")
    return md


def _env_table_md(scores, envs, methods, marks: Marks, reps: int, seed: int) -> list[str]:
    et = env_table(scores, reps, seed)
    md = ["## Final return per environment\n",
          "IQM across seeds [95% bootstrap CI] (number of seeds scored); best IQM per environment "
          "in bold.\n"]
    rows, mean_iqm = [], {}
    for env in envs:
        cells = []
        vals = {m: et.loc[(env, m), "IQM"] for m in methods if (env, m) in et.index}
        finite = [v for v in vals.values() if not math.isnan(v)]
        best = max(finite) if finite else None
        for m in methods:
            if m not in vals:
                cells.append("—")
                continue
            r = et.loc[(env, m)]
            if r["n"] == 0:
                cells.append(f"failed ({int(r['failed'])}/{int(r['rows'])} rows){marks.cell(env, m)}")
                continue
            v = _num(r["IQM"])
            v = f"**{v}**" if np.isclose(r["IQM"], best, rtol=1e-9, atol=0) else v
            ci_txt = f" [{_num(r['IQM lo'])}, {_num(r['IQM hi'])}]" if r["n"] > 1 else ""
            cells.append(f"{v}{ci_txt} ({int(r['n'])}){marks.cell(env, m)}")
        rows.append([env_title(env)] + cells)
    for m in methods:
        v = [et.loc[(e, m), "IQM"] for e in envs if (e, m) in et.index]
        mean_iqm[m] = float(np.mean(v)) if len(v) == len(envs) else math.nan
    finite = [v for v in mean_iqm.values() if not math.isnan(v)]
    best_mean = max(finite) if finite else None

    def mean_cell(m: str, v: float) -> str:
        if any(marks.all_failed(e, m) for e in envs):
            return f"failed {FAILED_MARK}"
        if math.isnan(v):
            return "—"
        return f"**{_num(v)}**" if np.isclose(v, best_mean, rtol=1e-9, atol=0) else _num(v)

    rows.append(["**Mean IQM**"] + [mean_cell(m, v) for m, v in mean_iqm.items()])
    md.append(_md_table(["Environment"] + methods, rows) + "\n")
    md.append("Mean IQM: the unweighted mean over environments of the per-environment IQM (raw "
              "returns, as in the paper's tables); only for methods run on every environment.\n")
    md += [f"{n}\n" for n in marks.footnotes()]
    return md


def _aggregates_md(scores, ref, envs, methods, marks: Marks, baseline: str, reps: int, seed: int,
                   reference: str | None, fig_dir: str, notes: list[str],
                   figures: list[tuple[str, str, str]]) -> list[str]:
    """The normalised aggregates, P(X > baseline) and performance profiles (figures appended
    to ``figures``); failed rows are left out and counted, all-failed methods shown as failed."""
    mats, ref_envs, mnotes = score_matrices(scores, ref, methods, envs)
    notes += mnotes
    colors = {marks.label(m): c for m, c in method_colors(methods).items()}
    md = ["## Aggregates across environments (normalised scores)\n"]
    if not mats:
        md.append("No normalised aggregates: " + ("; ".join(mnotes) if mnotes else
                  "no environment has a reference score") + ".\n")
        return md
    ref_name = reference or "overlap_jax/conf/reference_scores.yaml"
    md.append("Normalised score = (return − min) / (max − min), per environment, from "
              f"`{ref_name}`:\n")
    md.append(_md_table(["Environment", "min", "max", "min: source", "max: source"], [
        [env_title(e), _num(ref[e]["min"]), _num(ref[e]["max"]), ref[e]["min_source"],
         ref[e]["max_source"]] for e in ref_envs]) + "\n")
    point, interval = aggregate(mats, reps, seed)
    at = aggregate_table(point, interval)
    used = scores["env"].isin(ref_envs)
    n_failed = int((used & scores["failed"]).sum()) if "failed" in scores else 0
    left = (f" {FAILED_MARK} {n_failed} failed row(s) of {int(used.sum())} are left out." if n_failed else "")
    md.append(f"Over {len(ref_envs)} environment(s); stratified-bootstrap 95% CIs in brackets. "
              f"Optimality gap: mean shortfall below a normalised score of 1 (lower is better).{left}\n")
    table = [[marks.label(m), "x".join(str(s) for s in mats[m].shape)] +
             [f"{_num(at.loc[m, n])} [{_num(at.loc[m, n + ' lo'])}, {_num(at.loc[m, n + ' hi'])}]"
              for n in AGGREGATE_NAMES] for m in at.index]
    dead = [m for m in methods if m not in mats and any(marks.all_failed(e, m) for e in ref_envs)]
    table += [[marks.label(m), "—"] + ["failed"] * len(AGGREGATE_NAMES) for m in dead]
    # methods without runs on one of these envs are not in the matrices (score_matrices' notes)
    absent = [marks.label(m) for m in methods if m not in mats and m not in dead]
    if absent:
        table += [[m, "—"] + ["not run on every env"] * len(AGGREGATE_NAMES) for m in absent]
    md.append(_md_table(["Method", "runs x envs"] + list(AGGREGATE_NAMES), table) + "\n")
    md += [f"{n}\n" for n in marks.footnotes()]
    labelled = {marks.label(m): v for m, v in point.items()}
    # what the aggregate figures show: seeds per method on each env, over these envs, and who is missing
    shown = (f"{seeds_text([x.shape[0] for x in mats.values()])} x {len(ref_envs)} env(s) ({', '.join(ref_envs)})"
             + (f"; not shown: {', '.join(absent)} (not run on every env)" if absent else ""))
    figures.append(("aggregates", f"Aggregate metrics with 95% CIs, {shown}." + marks.caption(False),
                    save_figure(plot_aggregates(labelled, {marks.label(m): v for m, v in interval.items()},
                                                colors, seeds=shown), fig_dir, "aggregates")[0]))
    md += _improvement_md(mats, marks, baseline, dead, reps, seed, fig_dir, figures, shown)
    taus, prof, pcis = performance_profiles(mats, reps=min(reps, 2000), seed=seed)
    figures.append(("performance_profiles", f"Performance profiles, {shown}." + marks.caption(False),
                    save_figure(plot_profiles(taus, {marks.label(m): v for m, v in prof.items()},
                                              {marks.label(m): v for m, v in pcis.items()}, colors,
                                              seeds=shown), fig_dir, "performance_profiles")[0]))
    return md


def _improvement_md(mats, marks: Marks, baseline: str, dead: Sequence[str], reps: int, seed: int,
                    fig_dir: str, figures: list, shown: str | None = None) -> list[str]:
    md = [f"### Probability of improvement over {baseline}\n"]
    if baseline in dead:
        return md + [f"Every row of the baseline `{baseline}` failed {FAILED_MARK}: nothing to "
                     "compare against; choose another with `--baseline`.\n"]
    if baseline not in mats:
        return md + [f"The baseline `{baseline}` is not among the aggregated methods "
                     f"({', '.join(mats)}); choose one with `--baseline`.\n"]
    pp, pi = probability_of_improvement(mats, baseline, reps, seed)
    if not pp:
        return md + [f"Only {baseline} is in the aggregates; nothing to compare.\n"]
    md.append(_md_table(["X", f"P(X > {baseline})", "95% CI"], [
        [marks.label(k.split(",")[0]), _num(float(np.ravel(v)[0])),
         f"[{_num(float(np.ravel(pi[k])[0]))}, {_num(float(np.ravel(pi[k])[1]))}]"]
        for k, v in pp.items()]
        + [[marks.label(m), "failed", "—"] for m in dead]) + "\n")
    md.append("P(X > Y): the probability that a run of X on a task scores higher than a "
              "run of Y (Mann-Whitney U statistic), averaged over tasks; failed rows are left "
              "out of both.\n")
    relabel = {k: f"{marks.label(k.split(',')[0])},{marks.label(baseline)}" for k in pp}
    what = f", {shown}" if shown else ""
    figures.append(("probability_of_improvement", f"P(X > {baseline}){what}." + marks.caption(False),
                    save_figure(plot_improvement({relabel[k]: v for k, v in pp.items()},
                                                 {relabel[k]: v for k, v in pi.items()}, seeds=shown), fig_dir,
                                "probability_of_improvement")[0]))
    return md


def _curve_figures(res: Results, methods, marks: Marks, eval: str, fig_dir: str,
                   smooth: int = SMOOTH) -> list[tuple[str, str, str]]:
    """Learning, evaluation, ratio, trust-region and loss curves of the rows that did not fail,
    one line per method (labelled with its markers); the per-update curves smoothed over
    ``smooth`` updates per seed, the evaluation curves (a point every few updates) raw."""
    failed = set(zip(res.scores.loc[res.scores["failed"], "run"], res.scores.loc[res.scores["failed"], "row"]))

    def keep(df):
        df = df[[(a, b) not in failed for a, b in zip(df["run"], df["row"])]].copy()
        df["method"] = df["method"].map(marks.label)
        return df

    colors = {marks.label(m): c for m, c in method_colors(methods).items()}
    note = marks.caption()
    kind = "deterministic" if eval == "det" else "stochastic"
    figs = []
    if len(res.evals):
        figs.append(("eval_curves", f"Evaluation return ({kind}), {BAND}.{note}",
                     save_figure(plot_eval_curves(keep(res.evals), eval, colors), fig_dir, "eval_curves")[0]))
    if not len(res.curves):  # runs committed without metrics.csv: no per-update curves
        return figs
    curves = keep(res.curves)
    band = BAND + (f"; each seed's curve a trailing mean over {smooth} updates (metrics.csv: raw)"
                   if smooth > 1 else "")
    figs.insert(0, ("learning_curves", f"Learning curves: training-episode return, {band}.{note}",
                    save_figure(plot_learning_curves(curves, colors=colors, smooth=smooth), fig_dir,
                                "learning_curves")[0]))
    figs.append(("ratio_diagnostics", "Ratio diagnostics: mean, p99, max (log scale) and min "
                 f"of r = π_θ/π_old per update, {band}.{note}",
                 save_figure(plot_ratio_diagnostics(curves, colors, smooth), fig_dir, "ratio_diagnostics")[0]))
    figs.append(("trust_region", f"Clip fraction, KL(old‖new), BC and H² per update, {band}.{note}",
                 save_figure(plot_trust_region(curves, colors, smooth), fig_dir, "trust_region")[0]))
    figs.append(("losses", f"Policy loss, value loss, entropy and penalty per update, {band}.{note}",
                 save_figure(plot_losses(curves, colors, smooth), fig_dir, "losses")[0]))
    return figs


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m overlap_jax.report",
        description="Markdown report (tables, rliable aggregates, figures) over run directories.")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR",
                   help="run directories (or directories holding run directories)")
    p.add_argument("--out", default=None,
                   help="output directory (default: reports/report-<timestamp>)")
    p.add_argument("--baseline", default="ppo", help="method for P(X > baseline) (default: ppo)")
    p.add_argument("--eval", default="det", choices=("det", "stoch"),
                   help="evaluation return used as the score: deterministic or stochastic policy")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications (default 2000)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    p.add_argument("--reference", default=None,
                   help="reference-score YAML (default: overlap_jax/conf/reference_scores.yaml)")
    p.add_argument("--smooth", type=int, default=SMOOTH,
                   help=f"updates in each seed's trailing mean on the per-update curves (default {SMOOTH}; 1: raw)")
    a = p.parse_args(argv)
    out = a.out or os.path.join("reports", "report-" + _dt.datetime.now().strftime("%Y%m%d-%H%M%S"))
    try:
        write_report(a.runs, out, a.baseline, a.eval, a.reps, a.seed, a.reference, smooth=a.smooth)
    except ConfigError as e:
        print(f"overlap_jax.report: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
