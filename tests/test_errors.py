"""Results that cannot mislead and errors that stay one line (issue 20): failed rows and
interrupted runs are marked wherever a number is shown and never enter a mean; a run whose
every row failed exits 3; third-party tracebacks go to RUN_DIR/error.log; resuming a finished
run changes nothing; malformed, repeated, non-finite and unknown options end in one line."""

from __future__ import annotations

import contextlib
import io
import json
import os
import resource
import shutil

import numpy as np
import pandas as pd
import pytest

from overlap_jax.run import config, hostloop, rows as rows_lib, runs, train
from overlap_jax.tools import report

# the layout of tests/test_checkpoint.py: one compiled program serves both files
TINY = ["env=cartpole", "total_steps=2048", "num_envs=4", "num_steps=16", "seeds=2",
        "updates_per_chunk=4", "checkpoint_every=8", "eval_every=8", "eval_episodes=2",
        "progress=false"]


def _main(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = train.main(list(argv))
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def trio(tmp_path_factory):
    """Three runs of one program: every row failed (lr=1e30), healthy, interrupted after 8 of
    32 updates (lr=5e-4). Returns their directories and the CLI outputs of the first two."""
    root = tmp_path_factory.mktemp("trio")
    failed, ok, stopped = (str(root / n) for n in ("failed", "ok", "stopped"))
    out = {"failed": _main(TINY + ["lr=1e30", f"run_dir={failed}"]),
           "ok": _main(TINY + [f"run_dir={ok}"])}
    cfg = config.load(TINY + ["lr=5e-4", f"run_dir={stopped}"])
    train.run(cfg, runs.prepare(cfg), log=lambda *_: None, stop_after=8)
    return {"failed": failed, "ok": ok, "stopped": stopped, "out": out}


def _copy(src: str, dst) -> str:
    shutil.copytree(src, str(dst))
    return str(dst)


# ---- 2. a run whose every row failed ------------------------------------------------------


def test_all_failed_run_exits_3_with_one_line_and_no_means(trio):
    rc, out, err = trio["out"]["failed"]
    assert rc == 3
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("overlap_jax: error: every row failed (2 of 2") and trio["failed"] in err
    assert "final return mean" not in out  # no mean of failed rows is printed ...
    assert "per seed: " in out and "* (* failed)" in out  # ... and their own numbers are marked
    s = runs.read_summary(trio["failed"])
    assert s["all_failed"] is True and s["scored_rows"] == 0
    for k in ("final_return_mean", "final_return_std", "final_return_iqm",
              "final_eval_return_det_mean", "final_eval_return_det_iqm", "final_eval_return_stoch_mean"):
        assert s[k] is None, k
    assert len(s["final_return"]) == 2  # the per-row values stay, marked by "failed"


def test_healthy_run_unchanged_exit_0(trio):
    rc, out, err = trio["out"]["ok"]
    assert rc == 0 and err == ""
    s = runs.read_summary(trio["ok"])
    assert s["all_failed"] is False and s["scored_rows"] == 2
    assert s["final_return_mean"] == pytest.approx(np.mean(s["final_return"]))


def test_grid_points_leave_failed_rows_out():
    rows = rows_lib.as_rows([0, 1, 0, 1])
    rows = [r._replace(hyper={"lr": lr}) for r, lr in zip(rows, (1e-3, 1e-3, 1e30, 1e30))]
    final, ev = np.array([10.0, 20.0, 30.0, 40.0]), np.array([1.0, 2.0, 3.0, 4.0])
    g = rows_lib.grid_summary(rows, final, ev, failed={1, 2, 3})
    assert g[0]["final_return_mean"] == 10.0 and g[0]["final_eval_return_det_iqm"] == 1.0
    assert g[0]["failed_rows"] == [1]
    assert g[1]["final_return_mean"] is None and g[1]["final_eval_return_det_mean"] is None
    assert g[1]["failed_rows"] == [2, 3]
    lines: list[str] = []
    cfg = config.load(TINY + ["sweep.lr=[1e-3,1e30]"])
    summary = {"rows": [{"row": r.row, "seed": r.seed} for r in rows], "grid": g,
               "failed": [{"row": i, "seed": i % 2} for i in (1, 2, 3)], "scored_rows": 1,
               "final_return_mean": 10.0, "final_return_iqm": 10.0, "final_eval_return_det": [1, 2, 3, 4],
               "final_eval_return_det_mean": 1.0, "final_eval_return_det_iqm": 1.0,
               "env_steps_per_sec": 1.0, "compile_time_s": 1.0, "train_time_s": 1.0}
    hostloop.log_results(summary, cfg, lines.append)
    assert "  lr=1e+30: failed (2/2 rows)" in lines
    assert any(ln.startswith("  lr=0.001: return mean 10.0") and "(1 of 2 rows failed)" in ln for ln in lines)
    assert any("over 1 of 4 rows (3 left out)" in ln for ln in lines)


# ---- 1 and 3. the report marks failed rows and interrupted runs ---------------------------


@pytest.fixture(scope="module")
def built(trio, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("report"))
    report.write_report([trio["failed"], trio["ok"], trio["stopped"]], out, reps=20, log=lambda *_: None)
    with open(os.path.join(out, "report.md")) as f:
        return out, f.read()


def test_report_marks_an_all_failed_method_and_scores_nothing(trio, built):
    out, md = built
    res = report.load([trio["failed"], trio["ok"], trio["stopped"]])
    dead = res.scores.loc[res.scores["run"] == trio["failed"], "method"].iloc[0]
    assert dead.startswith("bppo (lr=1e+30")
    table = md.split("## Final return per environment")[1].split("## Aggregates")[0]
    row = next(ln for ln in table.splitlines() if ln.startswith("| CartPole-v1"))
    assert "failed (2/2 rows) †" in row
    assert f"† {dead} on CartPole-v1 (gymnax): every row failed: not scored" in table
    mean_row = next(ln for ln in table.splitlines() if ln.startswith("| **Mean IQM**"))
    assert "failed †" in mean_row
    agg = md.split("## Aggregates")[1].split("### Probability")[0]
    assert f"| {dead} † | — | failed | failed | failed | failed |" in agg
    assert "† 2 failed row(s) of 6 are left out" in agg
    et = report.env_table(res.scores, reps=20)
    assert et.loc[("cartpole", dead), "n"] == 0 and np.isnan(et.loc[("cartpole", dead), "IQM"])
    # the failed rows' own evaluation returns appear in no table
    ev = runs.read_summary(trio["failed"])["final_eval_return_det"]
    assert all(report._num(v) not in table for v in ev)
    for caption in [ln for ln in md.splitlines() if ln.startswith("### ") and "Probability" not in ln]:
        assert "† 2 failed row(s)" in caption, caption
    assert "2 of 2 rows failed †" in md.split("## Run directories")[1]
    assert pd.read_csv(os.path.join(out, "scores.csv"))["failed"].sum() == 2


def test_report_leaves_some_failed_rows_out(trio, tmp_path):
    d = _copy(trio["ok"], tmp_path / "half")
    s = runs.read_summary(d)
    s["failed"] = [{"row": 0, "seed": 0, "update": 5, "quantity": ["loss"]}]
    runs.write_summary(d, s)
    scores = report.load([d]).scores
    et = report.env_table(scores, reps=20)
    r = et.loc[("cartpole", "bppo")]
    assert r["n"] == 1 and r["failed"] == 1 and r["rows"] == 2
    assert r["IQM"] == pytest.approx(s["final_eval_return_det"][1])  # row 1 alone
    mats, _, _ = report.score_matrices(scores, report.load_reference())
    assert mats["bppo"].shape == (1, 1)
    out = str(tmp_path / "rep")
    report.write_report([d], out, reps=20, log=lambda *_: None)
    md = open(os.path.join(out, "report.md")).read()
    assert "(1) †" in md and "1 of 2 rows failed and are left out of every statistic" in md
    assert "first failure at update 5" in md


def test_score_matrices_and_improvement_leave_failed_rows_out():
    df = pd.DataFrame({"env": "cartpole", "run": "r", "seed": [0, 1, 2, 0, 1, 2],
                       "method": ["ppo"] * 3 + ["bppo"] * 3,
                       "score": [100.0, 200.0, 300.0, 500.0, 500.0, 9999.0],
                       "failed": [False, False, False, False, False, True]})
    ref = {"cartpole": {"min": 0.0, "max": 500.0}}
    mats, _, _ = report.score_matrices(df, ref)
    np.testing.assert_allclose(mats["bppo"][:, 0], [1.0, 1.0])  # 9999 (failed) left out
    df.loc[df.method == "bppo", "failed"] = True
    mats, _, notes = report.score_matrices(df, ref)
    assert "bppo" not in mats and any("bppo: every row failed on cartpole" in n for n in notes)


def test_report_marks_interrupted_run(trio, built):
    _, md = built
    res = report.load([trio["failed"], trio["ok"], trio["stopped"]])
    stopped = res.scores.loc[res.scores["run"] == trio["stopped"], "method"].iloc[0]
    table = md.split("## Final return per environment")[1].split("## Aggregates")[0]
    row = next(ln for ln in table.splitlines() if ln.startswith("| CartPole-v1"))
    assert "(2) ‡" in row
    assert f"‡ {stopped} on CartPole-v1 (gymnax): interrupted run, scored where it stopped (`{trio['stopped']}`: 8/32 updates)" in table
    assert f"| {stopped} ‡ |" in md  # aggregates table
    assert "interrupted at 8/32 updates ‡" in md.split("## Run directories")[1]
    assert f"‡ interrupted run(s): {stopped} `{trio['stopped']}`: 8/32 updates" in md


# ---- 8. bands that stay within the data, LF line endings, the compiling line --------------


def _band_limits(fig) -> tuple[float, float]:
    from matplotlib.collections import PolyCollection

    ys = np.concatenate([p.vertices[:, 1] for ax in fig.axes for c in ax.collections
                         if isinstance(c, PolyCollection) for p in c.get_paths()])
    return float(ys.min()), float(ys.max())


def test_curve_bands_stay_within_physical_limits():
    # three seeds at CartPole's maximum and one far below: mean + std would pass 500
    rows = [{"run": "r", "env": "cartpole", "algo": "ppo", "method": "ppo", "row": i, "seed": i,
             "update": u, "env_steps": 100 * u, "episode_return": 500.0 if i < 3 else 50.0,
             "value_loss": 0.0 if i < 3 else 10.0}
            for i in range(4) for u in range(1, 6)]
    df = pd.DataFrame(rows)
    lo, hi = _band_limits(report.plot_learning_curves(df))
    assert 50.0 <= lo and hi <= 500.0
    lo, hi = _band_limits(report.plot_learning_curves(df, metric="value_loss"))
    assert lo >= 0.0


def test_report_caption_names_the_band(built):
    _, md = built
    assert "IQM across seeds; shaded: interquartile range (25th-75th percentile) across seeds" in md
    assert "mean ± std" not in md


def test_csvs_have_lf_line_endings(trio):
    for f in runs.CSV_FILES:
        with open(os.path.join(trio["ok"], f), "rb") as fh:
            data = fh.read()
        assert b"\n" in data and b"\r\n" not in data, f


def test_appending_to_an_old_crlf_csv_keeps_crlf(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_bytes(b"row,seed,update,env_steps,x\r\n0,0,1,8,1\r\n")
    w = runs.MetricsWriter(str(tmp_path), ["x"])
    w.append([0], 1, 8, {"x": np.array([[2.0]])})
    assert path.read_bytes() == b"row,seed,update,env_steps,x\r\n0,0,1,8,1\r\n0,0,2,16,2\r\n"


def test_compiling_line_before_the_compile(trio):
    _, out, _ = trio["out"]["failed"]
    lines = out.splitlines()
    i = next(i for i, ln in enumerate(lines) if ln.startswith("compiling the init, the 4-update chunk"))
    assert i < next(i for i, ln in enumerate(lines) if "the compiled program uses" in ln)


def test_write_failure_says_what_is_true(tmp_path):
    new = tmp_path / "missing_dir" / "eval_8.json"
    with pytest.raises(runs.StorageError) as e:
        runs.write_text(str(new), "{}")
    assert "it was not created" in str(e.value) and "previous version" not in str(e.value)
    old = tmp_path / "eval_8.json"
    old.write_text("kept")
    (tmp_path / "eval_8.json.tmp").mkdir()  # the temporary file cannot be opened
    with pytest.raises(runs.StorageError) as e:
        runs.write_text(str(old), "{}")
    assert "its previous version is intact" in str(e.value) and old.read_text() == "kept"


def test_evaluate_marks_failed_rows_and_says_what_is_true(trio, tmp_path, capsys):
    from overlap_jax.tools import evaluate

    d = _copy(trio["failed"], tmp_path / "failed")
    lines: list[str] = []
    assert evaluate.main([d, "episodes=1"], log=lines.append) == 0
    assert sum("failed at update 1 (frozen after 0; left out of the IQM)" in ln for ln in lines) == 2
    ev = json.loads(open(os.path.join(d, "eval_32.json")).read())
    assert ev["failed_rows"] == [0, 1] and ev["return_det_iqm"] is None
    os.mkdir(os.path.join(d, "eval_32.json.tmp"))  # as if the directory could not be written
    os.remove(os.path.join(d, "eval_32.json"))
    assert evaluate.main([d, "episodes=1"], log=lambda *_: None) == 1
    err = capsys.readouterr().err
    assert "it was not created" in err and "previous version" not in err


# ---- 4. third-party tracebacks stay out of the one line -----------------------------------


@contextlib.contextmanager
def _file_size_limit(nbytes: int):
    """RLIMIT_FSIZE for this process (Python ignores SIGXFSZ: writes fail with EFBIG)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def test_full_disk_at_the_first_checkpoint_is_one_line(trio, tmp_path):
    """orbax logs the failure through absl (with tracebacks) and tensorstore's callbacks raise
    "Event loop is closed" as unraisable exceptions: all of it goes to error.log."""
    d = str(tmp_path / "full_disk")
    with _file_size_limit(100_000):  # the checkpoint data file (~200 kB) is larger, the rest is not
        rc, out, err = _main(TINY + [f"run_dir={d}"])
    assert rc == 1
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"overlap_jax: error: could not write checkpoint {os.path.abspath(d)}/checkpoints/8: "
                          "File too large (")  # the OS error first, not cut off after 200 characters
    assert err.strip().endswith(f"; full traceback in {d}/error.log")
    log = open(os.path.join(d, "error.log")).read()
    assert "Traceback (most recent call last)" in log and "File too large" in log
    assert "printed meanwhile by third-party libraries" in log and "ERROR:absl:" in log


def test_truncated_checkpoint_resume_is_one_line(trio, tmp_path):
    d = _copy(trio["stopped"], tmp_path / "truncated")  # interrupted after 8 updates
    ck = os.path.join(d, "checkpoints", "8", "state")
    files = [os.path.join(r, f) for r, _, fs in os.walk(ck) for f in fs if "/d/" in os.path.join(r, f)]
    big = max(files, key=os.path.getsize)
    os.truncate(big, 100)
    rc, _, err = _main([f"resume={d}"])
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "checkpoint" in err and "corrupt or unreadable" in err and f"{d}/error.log" in err
    assert "Traceback" in open(os.path.join(d, "error.log")).read()


def test_unexpected_error_in_a_run_dir_is_one_line(tmp_path, capsys):
    def body(edge: runs.Boundary) -> None:
        edge.run_dir = str(tmp_path)
        raise KeyError("boom")

    assert runs.cli_exit(body) == 1
    err = capsys.readouterr().err
    assert err == f"overlap_jax: error: unexpected KeyError: 'boom'; full traceback in {tmp_path}/error.log\n"
    assert "raise KeyError" in (tmp_path / "error.log").read_text()


def test_boundary_restores_logging_and_replays_on_success(capsys):
    import logging
    import sys
    import threading

    before = (logging.getLogger("absl").propagate, sys.unraisablehook, threading.excepthook)

    def body(edge: runs.Boundary) -> None:
        logging.getLogger("absl").warning("held back")
        assert capsys.readouterr().err == ""  # not yet

    assert runs.cli_exit(body) == 0
    assert "WARNING:absl:held back" in capsys.readouterr().err  # printed once the command is done
    assert (logging.getLogger("absl").propagate, sys.unraisablehook, threading.excepthook) == before


# ---- 5. resuming a finished run; repeated keys --------------------------------------------


def _snapshot(d: str) -> dict[str, tuple[bytes, int]]:
    out = {}
    for r, _, fs in os.walk(d):
        for f in fs:
            p = os.path.join(r, f)
            out[p] = (open(p, "rb").read(), os.stat(p).st_mtime_ns)
    return out


def test_resume_of_a_finished_run_changes_nothing(trio, tmp_path):
    d = _copy(trio["ok"], tmp_path / "done")
    before = _snapshot(d)
    rc, out, err = _main([f"resume={d}"])
    assert rc == 0 and err == ""
    assert out == (f"overlap_jax: {d} finished all 32 updates earlier; nothing to resume, nothing "
                   "was changed (train longer with a new run_dir)\n")
    assert _snapshot(d) == before


@pytest.mark.parametrize("argv,fragment", [
    (["resume=a", "resume=b"], "resume is given twice ('resume=a' and 'resume=b'); give each key once"),
    (["lr=1e-3", "lr=1e-4"], "lr is given twice ('lr=1e-3' and 'lr=1e-4')"),
    (["sweep.lr=[1e-3]", "sweep.lr=[1e-4]"], "sweep.lr is given twice"),
])
def test_repeated_keys_refused(argv, fragment, tmp_path):
    rc, out, err = _main(argv + ["total_steps=256", "eval_every=0", f"runs_root={tmp_path}"])
    assert rc == 2 and err == f"overlap_jax: error: {err.partition('error: ')[2]}"
    assert len(err.splitlines()) == 1 and fragment in err
    assert not os.listdir(tmp_path)


def test_evaluate_repeated_key_refused(trio, capsys):
    from overlap_jax.tools import evaluate

    assert evaluate.main([trio["ok"], "episodes=1", "episodes=2"]) == 2
    assert "episodes is given twice" in capsys.readouterr().err


# ---- 6 and 7. validation gaps and Hydra's own messages -------------------------------------

BAD = [
    (["env.episode_length=-5"], "env.episode_length must be a positive integer (steps per episode) or null"),
    (["env.episode_length=0"], "env.episode_length must be a positive integer"),
    (["ent_coef=inf"], "ent_coef must be a finite number >= 0, got inf"),
    (["sweep.lr=[1e-4,inf]"], "sweep.lr: lr must be a finite number > 0, got inf"),
    (["lr=1e400"], "lr must be a finite number > 0, got inf"),
    (["max_grad_norm=-inf"], "max_grad_norm must be a finite number > 0"),
    (["gamma=inf"], "gamma must be a finite number in (0, 1], got inf"),
    (["network.init_std=inf"], "network.init_std must be a finite number > 0"),
    (["memory_limit_mb=inf"], "memory_limit_mb must be a finite number > 0 or null"),
    (["num_envs=inf"], "num_envs must be an integer, got inf"),
    (["seeds=nan"], "seeds must be an integer, got nan"),
    (["ñøß=1"], "unknown key 'ñøß' (keys are ASCII letters, digits, '_' and '.'); allowed keys: env, algo"),
    (["@@!=1"], "unknown key '@@!' (keys are ASCII letters"),
    (["--lr=1e-3"], "'--lr=1e-3': options are key=value without dashes, e.g. lr=1e-3"),
    (["--seeds"], "options are key=value without dashes, e.g. seeds=VALUE"),
    (["=5"], "override '=5' has no key before '='; give key=value"),
    (["foo=1"], "unknown key 'foo'; allowed keys: env, algo, conventions, seeds"),
    (["learning_rate=1e-3"], "unknown key 'learning_rate' (did you mean lr?); allowed keys:"),
    (["entropy_coef=0.1"], "(did you mean ent_coef"),
    (["policy_hidden=[32]"], "(did you mean network.policy_hidden"),
    (["network=3"], "network is a group of keys (network.activation"),
    (["+foo=1"], "'+' / '~' (add or delete a config key) are not supported"),
    (["lr=[1,2"], "cannot parse the value of 'lr=[1,2'"),
]


@pytest.mark.parametrize("argv,fragment", BAD)
def test_bad_input_one_line_exit_2(argv, fragment, tmp_path):
    # one update, should a value slip through (as inf did): the test then fails within seconds
    rc, _, err = _main(argv + ["total_steps=256", "eval_every=0", f"runs_root={tmp_path}"])
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith("overlap_jax: error:") and fragment in err, err
    for leak in ("Exception", "Could not override", "Config group override", "Traceback"):
        assert leak not in err
    assert not os.listdir(tmp_path)


# ---- every consumer: experiments/ablation.py's tables ---------------------------------------


def test_ablation_tables_leave_failed_rows_out():
    from conftest import experiment

    ablation = experiment("ablation")
    args = ablation.parse(["--clips", "0.2", "--batch-sizes", "8192", "--lrs", "3e-4", "--seeds", "2"])
    clip = ablation.TABLES[0]
    _, _, _, cfg = ablation.plan(args, "mountain_car_continuous")[0]
    recs = []
    for algo, failed in (("bppo", [{"row": 1}]), ("ppo", [{"row": 0}, {"row": 1}])):
        summary = {"rows": [{"row": i, "seed": i, "hyper": {"clip_eps": 0.2, "lr": 3e-4}} for i in range(2)],
                   "final_eval_return_det": [90.0, 50.0], "final_eval_return_stoch": [90.0, 50.0],
                   "final_return": [80.0, 40.0], "failed": failed}
        recs += ablation.records(clip, algo, 8192, cfg, summary)
    md = ablation.table_markdown(recs, clip, args, "MountainCarContinuous-v0").splitlines()
    assert md[-3] == "| 0.2 | 8192 | 3e-4 | 90.0 † | 80.0 † | 21.1 | failed † | failed † | -15.1 |"
    assert md[-1].startswith("† 3 of 4 rows of these cells were stopped by the NaN/Inf guard")


# ---- issue 33: a locked run directory, corrupt CSVs, stop requests before training ---------

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _hold_lock(d: str):
    """Another process holding run directory ``d``'s lock (as a training process does)."""
    import subprocess
    import sys

    code = ("import sys, time; from overlap_jax.run import runs; runs.lock_run_dir(sys.argv[1]); "
            "print('held', flush=True); time.sleep(120)")
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-c", code, d], stdout=subprocess.PIPE, text=True, env=env)
    assert p.stdout.readline() == "held\n"
    return p


def test_a_locked_run_dir_is_refused_and_a_dead_holder_taken_over(tmp_path):
    """A second process on a run directory (a new run, overwrite=true, resume=) is refused in
    one line, exit 2, before anything is read, written or removed; once the holder dies by
    SIGKILL its lock file (its pid inside) is stale and taken over; release removes it."""
    d = tmp_path / "run"
    d.mkdir()
    (d / "config.yaml").write_text("precious")
    p = _hold_lock(str(d))
    try:
        for argv in (TINY + [f"run_dir={d}"], TINY + [f"run_dir={d}", "overwrite=true"], [f"resume={d}"]):
            rc, out, err = _main(argv)
            assert rc == 2 and len(err.splitlines()) == 1, err
            assert f"is in use by another overlap_jax process (pid {p.pid} since" in err, err
        assert sorted(os.listdir(d)) == [".lock", "config.yaml"]
        assert (d / "config.yaml").read_text() == "precious"
    finally:
        p.kill()
        p.wait()
    assert f"pid {p.pid} " in (d / ".lock").read_text()  # left by the killed holder
    runs.lock_run_dir(str(d))
    assert f"pid {os.getpid()} " in (d / ".lock").read_text()
    runs.unlock_run_dir(str(d))
    assert sorted(os.listdir(d)) == ["config.yaml"]


HEADER = "row,seed,update,env_steps,episode_return\n"
WHOLE = HEADER + "0,0,1,64,1.5\n1,1,1,64,2.5\n"


def test_a_csv_with_a_second_header_is_one_line(tmp_path):
    """Two processes' lines in one metrics.csv (what an unlocked run directory got): reading it
    and resuming from it say so in one line, instead of a pandas frame of strings or
    ``invalid literal for int() with base 10: 'row'``."""
    (tmp_path / "metrics.csv").write_text(WHOLE + HEADER + "0,1,1,64,9.0\n")
    with pytest.raises(config.ConfigError, match="line 4 repeats its header .two processes wrote"):
        runs.read_metrics(str(tmp_path))
    with pytest.raises(config.ConfigError, match="line 4 repeats its header"):
        runs.truncate_csv(str(tmp_path / "metrics.csv"), 1)
    (tmp_path / "metrics.csv").write_text(WHOLE + "0,0,2,12\n" + "1,1,2,128,3.5\n")
    with pytest.raises(config.ConfigError, match="line 4 has 4 cells, the header 5"):
        runs.read_metrics(str(tmp_path))


def test_a_csv_cut_mid_line_is_read_without_that_line(tmp_path):
    """The last line of a process killed while appending: read without it (a warning says which
    line and update), dropped by a resume's truncation."""
    path = tmp_path / "metrics.csv"
    for cut, where in (("0,0,2,128,1.", "while writing update 2"), ("0,0,2", "after update 1")):
        path.write_text(WHOLE + cut)
        with pytest.warns(UserWarning, match=f"line 4 is cut off mid-line .{where}"):
            df = runs.read_metrics(str(tmp_path))
        assert df["update"].tolist() == [1, 1] and df["episode_return"].tolist() == [1.5, 2.5]
        assert runs.truncate_csv(str(path), 1) == 1 and path.read_text() == WHOLE


def test_report_over_a_cut_csv_says_so_and_not_complete(cartpole_run, tmp_path, capsys):
    d = _copy(cartpole_run[0], tmp_path / "run")
    text = open(os.path.join(d, "metrics.csv")).read()
    n = text.count("\n")
    with open(os.path.join(d, "metrics.csv"), "w") as f:
        f.write(text[:-40])  # the last line (row 1, update 32) cut
    rc = report.main([d, "--out", str(tmp_path / "rep"), "--reps", "20"])
    err = capsys.readouterr().err.strip()
    assert rc == 0 and len(err.splitlines()) == 1, err
    assert f"metrics.csv is truncated: line {n} is cut off mid-line (while writing update 32)" in err
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| complete |" not in md and "not complete: " in md


def test_a_stop_request_before_training_ends_at_once(tmp_path, monkeypatch):
    """SIGTERM while the program is built (here: sent by the stage itself): exit 128 + 15 with
    one line, nothing trained or written, the lock released; before, the run compiled and
    trained a first chunk. The run directory this run made goes too (issue 47: it was left
    empty)."""
    import signal

    start = hostloop.Job.start.__func__

    def start_then_signal(cls, cfg, log):
        job = start(cls, cfg, log)
        signal.raise_signal(signal.SIGTERM)
        return job

    monkeypatch.setattr(hostloop.Job, "start", classmethod(start_then_signal))
    d = tmp_path / "run"
    rc, out, err = _main(TINY + [f"run_dir={d}"])
    assert rc == 128 + signal.SIGTERM, err
    assert err.splitlines() == ["overlap_jax: stopped by SIGTERM while building the program, before "
                                "training started: nothing was trained"]
    assert not d.exists()
