"""Reports: the statistics equal rliable's (and hand computations), figures are written, a
report over two tiny real CartPole runs builds, bad input is one line and exit 2, TensorBoard
event files hold the metrics, and the notebook executes."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from rliable import library, metrics as rl_metrics

from overlap_jax.run import config, runs, tblog, train
from overlap_jax.tools import report
from overlap_jax.run.stats import iqm
from overlap_jax.run.config import ConfigError
from overlap_jax.core.trainer import METRIC_NAMES

from conftest import CARTPOLE_TINY, NOTEBOOK_OVERRIDES

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEEDS = 2  # of conftest.CARTPOLE_TINY


# ---- statistics on fixed arrays ----------------------------------------------------------


def fixed_scores() -> dict[str, np.ndarray]:
    rng = np.random.RandomState(7)
    return {"ppo": rng.uniform(0, 1.2, (5, 3)), "bppo": rng.uniform(0.2, 1.4, (5, 3)),
            "btrpo": rng.uniform(0, 1, (5, 3))}


def test_iqm_by_hand():
    x = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0], [100.0, 0.0]])
    # sorted: 0 1 2 3 10 20 30 100 -> the middle half 2 3 10 20
    assert iqm(x) == pytest.approx((2 + 3 + 10 + 20) / 4, abs=1e-12)
    assert iqm(np.arange(8.0)) == pytest.approx(3.5, abs=1e-12)
    # the package's one IQM (stats.iqm: summaries, evaluate, reports, paper) is rliable's
    from rliable import metrics

    y = np.random.default_rng(0).normal(size=(9, 4))
    assert report.iqm is iqm and not hasattr(runs, "iqm")  # the one function, not a second IQM
    assert iqm(y) == pytest.approx(float(metrics.aggregate_iqm(y)), abs=1e-12)


def test_aggregate_equals_rliable_and_hand():
    scores = fixed_scores()
    before = np.random.get_state()[1].copy()
    point, interval = report.aggregate(scores, reps=300, seed=3)
    assert np.array_equal(np.random.get_state()[1], before)  # caller's RNG state restored

    def func(x):
        return np.array([rl_metrics.aggregate_median(x), rl_metrics.aggregate_iqm(x),
                         rl_metrics.aggregate_mean(x), rl_metrics.aggregate_optimality_gap(x)])

    np.random.seed(3)
    rp, ri = library.get_interval_estimates(scores, func, reps=300)
    assert list(point) == list(rp)
    for m in scores:
        np.testing.assert_array_equal(point[m], rp[m])
        np.testing.assert_array_equal(interval[m], ri[m])
        x = scores[m]
        # hand: IQM = mean of the middle 50% of all 15 values (trim 3 each side, as scipy does)
        mid = np.sort(x.ravel())[3:12]
        assert point[m][1] == pytest.approx(mid.mean(), abs=1e-12)
        assert point[m][2] == pytest.approx(x.mean(), abs=1e-12)
        assert point[m][3] == pytest.approx(1 - np.minimum(x, 1).mean(), abs=1e-12)
        lo, hi = interval[m]
        assert np.all(lo <= point[m] + 1e-12) and np.all(point[m] <= hi + 1e-12)
    # a different seed gives different intervals: the seed is really used
    _, other = report.aggregate(scores, reps=300, seed=4)
    assert not np.array_equal(other["ppo"], interval["ppo"])
    table = report.aggregate_table(point, interval)
    assert table.loc["bppo", "IQM"] == point["bppo"][1]
    assert table.loc["bppo", "Optimality Gap hi"] == interval["bppo"][1, 3]


def test_probability_of_improvement_equals_rliable():
    scores = fixed_scores()
    point, interval = report.probability_of_improvement(scores, "ppo", reps=200, seed=5)
    assert set(point) == {"bppo,ppo", "btrpo,ppo"}
    np.random.seed(5)
    pairs = {"bppo,ppo": (scores["bppo"], scores["ppo"]), "btrpo,ppo": (scores["btrpo"], scores["ppo"])}
    rp, ri = library.get_interval_estimates(
        pairs, lambda x, y: np.array([rl_metrics.probability_of_improvement(x, y)]), reps=200)
    for k in pairs:
        np.testing.assert_array_equal(point[k], rp[k])
        np.testing.assert_array_equal(interval[k], ri[k])
    # hand: every run of x above every run of y on every task -> 1; equal -> 0.5
    x, y = np.full((3, 2), 2.0), np.full((4, 2), 1.0)
    p, _ = report.probability_of_improvement({"a": x, "b": y}, "b", reps=20)
    assert p["a,b"][0] == 1.0
    p, _ = report.probability_of_improvement({"a": y, "b": y}, "b", reps=20)
    assert p["a,b"][0] == 0.5


def test_performance_profiles_equal_rliable():
    scores = fixed_scores()
    taus = np.linspace(0, 1.5, 7)
    t, prof, cis = report.performance_profiles(scores, taus, reps=100, seed=2)
    np.random.seed(2)
    rp, rc = library.create_performance_profile(scores, taus, reps=100)
    for m in scores:
        np.testing.assert_array_equal(prof[m], rp[m])
        np.testing.assert_array_equal(cis[m], rc[m])
        # hand: fraction of the 15 runs x tasks above tau
        np.testing.assert_allclose(prof[m], [(scores[m] > tau).mean() for tau in taus])


def _scores_frame(rows):
    df = pd.DataFrame(rows, columns=["env", "method", "seed", "score"])
    df["run"] = "r"
    return df


def test_score_matrices_normalise_and_notes():
    ref = {"cartpole": {"min": 20.0, "max": 500.0}, "frozen_lake": {"min": 0.0, "max": 1.0}}
    df = _scores_frame([
        ("cartpole", "ppo", 0, 260.0), ("cartpole", "ppo", 1, 500.0), ("cartpole", "ppo", 2, 20.0),
        ("frozen_lake", "ppo", 0, 0.5), ("frozen_lake", "ppo", 1, 1.0),
        ("cartpole", "bppo", 0, 500.0),  # no frozen_lake: left out
        ("mountain_car_continuous", "ppo", 0, 90.0),  # no reference: left out
    ])
    mats, envs, notes = report.score_matrices(df, ref)
    assert envs == ["cartpole", "frozen_lake"]
    assert list(mats) == ["ppo"]
    # 3 cartpole rows vs 2 frozen_lake rows -> the first 2 by seed
    np.testing.assert_allclose(mats["ppo"], [[0.5, 0.5], [1.0, 1.0]])
    text = " ".join(notes)
    assert "mountain_car_continuous" in text and "bppo" in text and "first 2" in text
    # no env with a reference: no matrices, a note, no error (a suite of unreferenced envs)
    mats, envs, notes = report.score_matrices(df[df["env"] == "mountain_car_continuous"], ref)
    assert (mats, envs) == ({}, []) and "mountain_car_continuous" in " ".join(notes)


def test_reference_file_covers_every_env_with_sources():
    from overlap_jax.envs import ENVS

    import yaml

    with open(report.REFERENCE_FILE) as f:
        raw = yaml.safe_load(f)["envs"]
    assert set(raw) == set(ENVS)
    ref = report.load_reference()
    for env, r in ref.items():
        assert (r["max"] == report.BEST_RUN or r["min"] < r["max"]) and r["min_source"] and r["max_source"], env
    assert ref["cartpole"]["max"] == 500
    # a port (Brax's MuJoCo tasks) is never scaled by another env's published score
    ports = [e for e, info in ENVS.items() if info.source == "brax" and e != "inverted_pendulum"]
    assert ports and all(ref[e]["max"] == report.BEST_RUN for e in ports)


def test_best_run_reference_is_the_envs_own_best_scored_row():
    """max: best_run resolves to the best healthy row of that env in the scores (a failed row's
    score does not count), so a port's normalised scores lie in [.., 1] on its own scale; an env
    whose best row does not beat its min is left out."""
    ref = {"ant": {"min": 0.0, "max": report.BEST_RUN, "min_source": "r", "max_source": "none"},
           "hopper": {"min": 100.0, "max": report.BEST_RUN, "min_source": "r", "max_source": "none"},
           "cartpole": {"min": 20.0, "max": 500.0, "min_source": "r", "max_source": "m"}}
    scores = pd.DataFrame({"env": ["ant"] * 3 + ["hopper"], "score": [200.0, 800.0, 5000.0, 50.0],
                           "failed": [False, False, True, False]})
    out = report.resolve_reference(ref, scores)
    assert out["ant"]["max"] == 800.0 and "best seed" in out["ant"]["max_source"]
    assert "hopper" not in out and out["cartpole"]["max"] == 500.0
    mats, envs, _ = report.score_matrices(scores.assign(method="ppo", seed=[0, 1, 2, 0], run="r"), ref, envs=["ant"])
    assert envs == ["ant"] and mats["ppo"].max() == 1.0


def test_reference_file_errors(tmp_path):
    p = tmp_path / "ref.yaml"
    p.write_text("envs:\n  cartpole: {min: 5, max: 1}\n")
    with pytest.raises(ConfigError, match="min < max"):
        report.load_reference(str(p))
    with pytest.raises(ConfigError, match="cannot read"):
        report.load_reference(str(tmp_path / "nope.yaml"))


# ---- two tiny real runs ------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory, cartpole_run):
    """ppo (with TensorBoard logging) and bppo on CartPole, 2 seeds, 32 updates each: bppo is the
    session's cartpole_run (read-only), ppo the same configuration with algo=ppo."""
    d = str(tmp_path_factory.mktemp("runs") / "ppo")
    cfg = config.load(CARTPOLE_TINY + ["algo=ppo", f"run_dir={d}", "logger=tensorboard"])
    train.run(cfg, runs.prepare(cfg), log=lambda *a: None)
    return {"ppo": d, "bppo": cartpole_run[0]}


@pytest.fixture(scope="module")
def built_report(tiny_runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    path = report.write_report([tiny_runs["ppo"], tiny_runs["bppo"]], str(out), reps=200,
                               log=lambda *a: None)
    return str(out), path


def test_report_over_two_real_runs(tiny_runs, built_report):
    out, path = built_report
    text = open(path).read()
    assert "| Environment | ppo | bppo |" in text
    assert "CartPole-v1" in text and "Mean IQM" in text and "Optimality Gap" in text
    assert "P(X > ppo)" in text and "evaluation return, deterministic policy" in text
    res = report.load([tiny_runs["ppo"], tiny_runs["bppo"]])
    assert sorted(res.scores["method"].unique()) == ["bppo", "ppo"]
    assert len(res.scores) == 2 * SEEDS and (res.scores["score_source"] == "eval_det").all()
    table = report.env_table(res.scores, reps=50)
    for algo in ("ppo", "bppo"):
        # the score is the summary's last deterministic evaluation, per seed ...
        final = runs.read_summary(tiny_runs[algo])["final_eval_return_det"]
        got = res.scores[res.scores["algo"] == algo].sort_values("seed")["score"]
        np.testing.assert_allclose(got, final)
        # ... and the table shows their IQM
        v = iqm(np.asarray(final)[:, None])
        assert v == pytest.approx(table.loc[("cartpole", algo), "IQM"])
        assert report._num(v) in text
    assert len(res.evals) and set(res.evals["method"]) == {"ppo", "bppo"}
    scores_csv = pd.read_csv(os.path.join(out, "scores.csv"))
    assert len(scores_csv) == 2 * SEEDS


FIGURES = ["learning_curves", "eval_curves", "aggregates", "probability_of_improvement", "performance_profiles",
           "ratio_diagnostics", "trust_region", "losses"]


def test_figures_written_and_non_empty(built_report):
    out, path = built_report
    text = open(path).read()
    for name in FIGURES:
        png = os.path.join(out, "figures", f"{name}.png")
        svg = os.path.join(out, "figures", f"{name}.svg")
        with open(png, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n", name
        assert os.path.getsize(png) > 5000, name
        assert "<svg" in open(svg).read(2000), name
        assert f"(figures/{name}.png)" in text


def test_curve_figures_draw_every_method(tiny_runs):
    res = report.load([tiny_runs["ppo"], tiny_runs["bppo"]])
    fig = report.plot_ratio_diagnostics(res.curves)
    axes = [a for a in fig.axes if a.get_visible()]
    assert [a.get_title().split(": ")[1] for a in axes] == list(report.RATIO_METRICS)
    for ax in axes:
        assert {ln.get_label() for ln in ax.get_lines()} == {"ppo", "bppo"}
    # the plotted line: across the 2 seeds (IQM of 2 = their mean) of each seed's trailing mean
    # over SMOOTH updates (fewer at the start); with smooth=1 the raw per-update mean
    c = res.curves[res.curves["method"] == "bppo"].sort_values(["row", "update"])
    seeds = [g["ratio_p99"].to_numpy() for _, g in c.groupby("row")]
    for smooth, f in ((report.SMOOTH, fig), (1, report.plot_ratio_diagnostics(res.curves, smooth=1))):
        line = [ln for ln in f.axes[1].get_lines() if ln.get_label() == "bppo"][0]
        want = np.mean([[x[max(0, i - smooth + 1):i + 1].mean() for i in range(len(x))] for x in seeds], axis=0)
        np.testing.assert_allclose(line.get_ydata(), want, rtol=1e-6)
    st = report.method_styles(["a", "b (k=1)", "b (k=2)"])  # colour and marker per algo, line style per variant
    assert [s["ls"] for s in st.values()] == ["-", "-", "--"]
    assert st["b (k=1)"]["color"] == st["b (k=2)"]["color"] != st["a"]["color"]


def _copy_run(src: str, dst: str, eval: bool = True) -> str:
    """A copy of a run directory; ``eval=False`` strips it to the format before evaluation
    episodes existed (no eval.csv, no final_eval_* in summary.json)."""
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("tb"))
    if not eval:
        os.remove(os.path.join(dst, "eval.csv"))
        s = runs.read_summary(dst)
        runs.write_summary(dst, {k: v for k, v in s.items() if not k.startswith("final_eval")})
    return dst


def test_before_evaluation_episodes(tiny_runs, tmp_path):
    """Run directories from before eval.csv: the training return is the score, and the report
    says so."""
    d = _copy_run(tiny_runs["ppo"], str(tmp_path / "old"), eval=False)
    res = report.load([d])
    assert (res.scores["score_source"] == "final_return").all() and res.evals.empty
    np.testing.assert_allclose(res.scores.sort_values("seed")["score"],
                               runs.read_summary(d)["final_return"])
    text = open(report.write_report([d], str(tmp_path / "rep"), reps=50, log=lambda *a: None)).read()
    assert "training-episode return" in text and "no evaluation episodes" in text
    assert not os.path.exists(tmp_path / "rep" / "figures" / "eval_curves.png")


def test_committed_run_without_metrics_csv(tiny_runs, tmp_path):
    """A run committed as results/ commits it (summary.json and eval.csv, no metrics.csv): its
    scores load unchanged and its report has evaluation curves only, saying why; a run with
    neither file is still refused."""
    d = _copy_run(tiny_runs["ppo"], str(tmp_path / "committed"))
    want = report.load([d]).scores
    os.remove(os.path.join(d, "metrics.csv"))
    res = report.load([d])
    pd.testing.assert_frame_equal(res.scores, want)
    assert res.curves.empty and res.runs[0]["curves"] is False
    text = open(report.write_report([d], str(tmp_path / "rep"), reps=50, log=lambda *a: None)).read()
    assert "No per-update curves for" in text and "its metrics.csv is not here" in text
    assert os.path.exists(tmp_path / "rep" / "figures" / "eval_curves.png")
    assert not os.path.exists(tmp_path / "rep" / "figures" / "learning_curves.png")
    os.remove(os.path.join(d, "eval.csv"))
    with pytest.raises(ConfigError, match="metrics.csv: missing"):
        report.load([d])


def test_eval_and_sweep_columns(tiny_runs, tmp_path):
    """After eval.csv and the sweep columns exist (contracts.md): scores come from the last
    evaluation, and swept hyperparameters tell methods apart."""
    d = _copy_run(tiny_runs["bppo"], str(tmp_path / "sweep"), eval=False)
    m = runs.read_metrics(d)
    s = runs.read_summary(d)
    n = SEEDS
    # pretend rows 0..n-1 are the n seeds of lr=0.001 and a copy of them is lr=0.01 (rows n..2n-1)
    rows_a = m.assign(row=m["seed"], hp_lr=0.001)
    rows_b = m.assign(row=m["seed"] + n, hp_lr=0.01)
    sweep = pd.concat([rows_a, rows_b])[["row", "seed", "hp_lr"] + list(m.columns[1:])]
    sweep.to_csv(os.path.join(d, "metrics.csv"), index=False)
    ev = []
    for r in range(2 * n):
        for u in (4, 8):
            ev.append({"row": r, "seed": r % n, "hp_lr": 0.001 if r < n else 0.01, "update": u,
                       "env_steps": u * 256, "return_det": 100.0 * r + u, "return_stoch": 10.0 * r + u,
                       "length_det": 1.0, "length_stoch": 1.0})
    pd.DataFrame(ev).to_csv(os.path.join(d, "eval.csv"), index=False)
    s["rows"] = [{"row": r, "seed": r % n, "hyper": {"lr": 0.001 if r < n else 0.01}} for r in range(2 * n)]
    s["final_return"] = s["final_return"] * 2  # the n seeds' values again for rows n..2n-1
    json.dump(s, open(os.path.join(d, "summary.json"), "w"))

    res = report.load([d])
    sc = res.scores.sort_values("row")
    assert list(sc["method"]) == ["bppo (lr=0.001)"] * n + ["bppo (lr=0.01)"] * n
    # no final_eval_return_* in summary.json: the last eval.csv row per row (update 8)
    assert list(sc["score"]) == [100.0 * r + 8 for r in range(2 * n)]
    assert (sc["score_source"] == "eval_det").all()
    assert list(report.load([d], eval="stoch").scores.sort_values("row")["score"]) == \
        [10.0 * r + 8 for r in range(2 * n)]
    # summary.json's final_eval_return_det wins over eval.csv
    s["final_eval_return_det"] = [7.0] * (2 * n)
    json.dump(s, open(os.path.join(d, "summary.json"), "w"))
    assert (report.load([d]).scores["score"] == 7.0).all()
    assert set(res.curves["method"]) == {"bppo (lr=0.001)", "bppo (lr=0.01)"}
    out = str(tmp_path / "rep")
    old = _copy_run(tiny_runs["ppo"], str(tmp_path / "old_ppo"), eval=False)
    text = open(report.write_report([d, old], out, reps=50, log=lambda *a: None)).read()
    assert "bppo (lr=0.001)" in text and "evaluation return, deterministic" in text
    assert "training returns instead of evaluation returns" in text  # the ppo run has no eval
    assert os.path.getsize(os.path.join(out, "figures", "eval_curves.png")) > 5000


def test_runs_with_different_settings_are_different_methods(tiny_runs, tmp_path):
    d = _copy_run(tiny_runs["ppo"], str(tmp_path / "ppo_eps"))
    c = json.load(open(os.path.join(d, "config.json")))
    c["hyper"]["clip_eps"] = 0.1
    json.dump(c, open(os.path.join(d, "config.json"), "w"))
    methods = set(report.load([tiny_runs["ppo"], d]).scores["method"])
    assert methods == {"ppo (clip_eps=0.1)", "ppo (clip_eps=0.2)"}


# ---- bad input: one line, exit 2, nothing written ------------------------------------------


def _cli(args, tmp_path):
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "overlap_jax.report", *args, "--out", str(out)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(
                           [ROOT] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])})
    return p, out


def test_cli_bad_input(tiny_runs, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    no_metrics = _copy_run(tiny_runs["ppo"], str(tmp_path / "no_metrics"))
    with open(os.path.join(no_metrics, "metrics.csv"), "w") as f:
        f.write("seed,update,env_steps\n")
    no_summary = _copy_run(tiny_runs["ppo"], str(tmp_path / "no_summary"))
    os.remove(os.path.join(no_summary, "summary.json"))
    cases = [([str(tmp_path / "nope")], "no such run directory"),
             ([str(empty)], "no summary.json"),
             ([tiny_runs["ppo"], no_summary], "no summary.json"),
             ([tiny_runs["ppo"], no_metrics], "no rows (empty metrics)"),
             ([tiny_runs["ppo"], "--reference", str(tmp_path / "nope.yaml")], "cannot read reference")]
    out = tmp_path / "out"
    for args, fragment in cases:
        rc = report.main(args + ["--out", str(out)])
        lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        assert rc == 2
        assert len(lines) == 1 and lines[0].startswith("overlap_jax.report: error:"), lines
        assert fragment in lines[0]
        assert not out.exists()  # nothing written
    # the real entry point: exit status 2 and one stderr line
    p, out = _cli([str(empty)], tmp_path)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1 and "no summary.json" in lines[0], p.stderr
    assert not out.exists()


def test_cli_writes_report(tiny_runs, tmp_path):
    p, out = _cli([tiny_runs["ppo"], tiny_runs["bppo"], "--reps", "50", "--baseline", "bppo"],
                  tmp_path)
    assert p.returncode == 0, p.stderr
    text = (out / "report.md").read_text()
    assert "P(X > bppo)" in text and "| ppo |" in text


# ---- TensorBoard ----------------------------------------------------------------------------


def test_tensorboard_event_files(tiny_runs):
    m = runs.read_metrics(tiny_runs["ppo"])
    ev = pd.read_csv(os.path.join(tiny_runs["ppo"], "eval.csv"))
    for seed in range(SEEDS):
        scalars = tblog.read_scalars(os.path.join(tiny_runs["ppo"], "tb", f"seed_{seed}"))
        assert {f"train/{n}" for n in METRIC_NAMES} <= set(scalars)
        ms = m[m["seed"] == seed]
        got = scalars["train/episode_return"]
        assert [s for s, _ in got] == list(ms["env_steps"])
        np.testing.assert_allclose([v for _, v in got], ms["episode_return"], rtol=1e-6)
        es = ev[ev["seed"] == seed]
        got = scalars["eval/return_det"]
        assert [s for s, _ in got] == list(es["env_steps"]) and len(got) >= 2
        np.testing.assert_allclose([v for _, v in got], es["return_det"], rtol=1e-6)
        assert {"eval/return_stoch", "eval/length_det", "eval/length_stoch"} <= set(scalars)
    assert not os.path.exists(os.path.join(tiny_runs["bppo"], "tb"))  # logger=csv: no tb/


def test_gzipped_metrics_read_like_the_csv(cartpole_run, tmp_path):
    """A finished run committed with metrics.csv.gz (results/) reads as the plain CSV would."""
    import gzip
    import shutil

    src, _ = cartpole_run
    d = str(tmp_path / "run")
    shutil.copytree(src, d, ignore=shutil.ignore_patterns("checkpoints"))
    want = runs.read_metrics(d)
    with open(os.path.join(d, "metrics.csv"), "rb") as f, gzip.open(os.path.join(d, "metrics.csv.gz"), "wb") as g:
        shutil.copyfileobj(f, g)
    os.remove(os.path.join(d, "metrics.csv"))
    pd.testing.assert_frame_equal(runs.read_metrics(d), want)
    pd.testing.assert_frame_equal(report._read_csv(os.path.join(d, "metrics.csv"), ("seed", "update")), want)


def test_logger_key_validated():
    with pytest.raises(ConfigError, match=r"logger must be one of csv, tensorboard, wandb or a list of them .*got 'mlflow'"):
        config.load(["logger=mlflow"])


# ---- the notebook -----------------------------------------------------------------------------


@pytest.mark.slow  # a kernel process that compiles its own training program
def test_notebook_executes(tiny_runs, tmp_path):
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(os.path.join(ROOT, "notebooks", "explore_losses.ipynb"), as_version=4)
    env = {"OVERLAP_NB_TOTAL_STEPS": "2048", "OVERLAP_NB_SEEDS": "3", "OVERLAP_NB_REPS": "50",
           "OVERLAP_NB_OVERRIDES": " ".join(NOTEBOOK_OVERRIDES),
           "OVERLAP_RUN_DIRS": os.pathsep.join([tiny_runs["ppo"], tiny_runs["bppo"]])}
    # MPLBACKEND: the kernel picks the inline backend only where it is unset (envpool's import,
    # for one, sets it to Agg in the process that imports it)
    old = {k: os.environ.get(k) for k in list(env) + ["PYTHONPATH", "MPLBACKEND"]}
    os.environ.update(env, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    os.environ.pop("MPLBACKEND", None)
    try:
        NotebookClient(nb, timeout=300, kernel_name="python3",
                       resources={"metadata": {"path": str(tmp_path)}}).execute()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 6  # losses, ratios, trust region, curves, ratios of runs, aggregates
