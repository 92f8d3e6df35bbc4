"""experiments/robustness.py: its plan, its cells, and one tiny run end to end (CartPole, 2 lrs x
2 algos x 2 seeds, trpo and one epochs program) that writes the CSV and the six figures."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

from conftest import experiment

rob = experiment("robustness")
notes = experiment("robustness_notes")


def test_plan_programs_and_reuse(tmp_path):
    progs = rob.plan(["cartpole", "acrobot"], rob.Settings(), str(tmp_path))
    names = [q.job.env for q in progs]
    # lr axes (and trpo) first; acrobot's YAML epochs (4) come from its lr program, cartpole's (20)
    # are a fourth point of its epochs axis
    assert names == ["cartpole/lr", "cartpole/trpo", "acrobot/lr", "acrobot/trpo", "cartpole/epochs4",
                     "cartpole/epochs10", "cartpole/epochs30", "acrobot/epochs10", "acrobot/epochs30"]
    lr = progs[0]
    assert lr.job.rows == 4 * 6 * 16 and "sweep.lr=[0.0001,0.0003,0.001,0.003,0.01,0.03]" in lr.job.overrides
    assert [q.also_epochs for q in progs[:4]] == [8, 0, 8, 0]  # the epochs axis' 8 seeds of its 16
    assert "epochs=30" in progs[6].job.overrides and "lr=0.001" in progs[6].job.overrides
    assert progs[6].job.rows == 4 * 8 and "seeds=8" in progs[6].job.overrides
    assert all(q.job.status == "new" for q in progs)


def test_cells_leave_failed_rows_out_and_count_them():
    rows = [{"env": "cartpole", "axis": "lr", "algo": "ppo", "lr": 0.03, "epochs": 20, "steps": 10,
             "score": s, "status": st, "collapsed": c, "threshold": 21.64, "peak_score": p,
             **{k: 2.0 for k in (*rob.RATIO_STATS, "ratio_max_peak")}}
            for s, st, c, p in ((500.0, "ok", False, 500.0), (9.0, "ok", True, 300.0),
                                (400.0, "failed", True, 400.0), (450.0, "ok", False, 480.0))]
    cells = rob.cell_table(pd.DataFrame(rows), reps=50)
    r = cells.iloc[0]
    assert (r["rows"], r["failed"], r["n"], r["collapsed"], r["lost"]) == (4, 1, 3, 2, 2)
    assert np.isclose(r["iqm"], np.mean([500.0, 9.0, 450.0]))  # the failed row's 400 is not in it
    assert rob.wilson(0, 16)[0] == 0.0 and 0.15 < rob.wilson(0, 16)[1] < 0.25


def test_end_to_end_tiny(tmp_path):
    out = str(tmp_path / "rob")
    argv = ["--envs", "cartpole", "--algos", "ppo,bppo", "--lrs", "1e-3,3e-2", "--seeds", "2", "--epoch-seeds", "1", "--epochs", "4",
            "--steps-scale", "0.0256", "--out", out, "--reps", "20", "eval_episodes=2", "progress=false"]
    assert rob.main(argv) == 0
    df = pd.read_csv(os.path.join(out, "scores.csv"))
    # 2 algos x 2 lrs x 2 seeds, trpo x 2 seeds, the epochs=4 program's 2 algos x 1 seed and the
    # lr program's lr=1e-3 rows of its first seed again as the epochs axis' point at the YAML's 20 epochs
    assert len(df) == 8 + 2 + 2 + 2
    assert sorted(df.groupby("axis").size().items()) == [("epochs", 4), ("lr", 8), ("reference", 2)]
    assert df.loc[df["axis"] == "epochs"].groupby("epochs")["seed"].nunique().tolist() == [1, 1]
    assert sorted(set(df.loc[df["axis"] == "epochs", "epochs"])) == [4, 20]
    assert set(df.loc[df["axis"] == "lr", "lr"]) == {1e-3, 3e-2} and set(df["steps"]) == {2560}
    assert df[["score", "ratio_p99", "ratio_max", "kl_exact", "h2_exact"]].notna().all().all()
    assert set(df["status"]) <= {"ok", "failed"} and df["collapsed"].dtype == bool
    for axis in ("lr", "epochs"):
        for kind in ("scores", "collapse", "ratios"):
            assert os.path.getsize(os.path.join(out, f"{axis}_{kind}.png")) > 10_000
    assert "| lr | ppo | 0.03 |" in open(os.path.join(out, "summary.md")).read()
    assert not os.path.exists(os.path.join(out, "notes.md"))  # it reads the four CPU envs, both axes
    # finished programs are read back, not trained again; --summarize rewrites the same CSV
    assert rob.main(argv) == 0 and rob.main(argv + ["--summarize"]) == 0
    pd.testing.assert_frame_equal(pd.read_csv(os.path.join(out, "scores.csv")), df)


def test_titles_state_the_seeds_of_the_cells_shown():
    """A panel states the seeds of what it draws: the range where cells differ, never the
    largest count alone; TRPO's reference line apart where its count is another."""
    def cell(axis, rows):
        return {"env": "cartpole", "axis": axis, "algo": "ppo", "rows": rows, "steps": 99_840}

    plan = rob.ENVS["cartpole"]
    mixed = pd.DataFrame([cell("lr", 8), cell("lr", 16)])
    assert rob.panel_title(plan, mixed) == "CartPole-v1\n99,840 env steps, 8-16 seeds"
    epochs = pd.DataFrame([cell("epochs", 8), cell("epochs", 8), cell("reference", 16)])
    assert rob.panel_title(plan, epochs).endswith("8 seeds a cell, TRPO 16 seeds")
    # the epochs figure's panels read only the epochs cells and the reference, not the lr axis'
    both = pd.concat([epochs, pd.DataFrame([cell("lr", 16)])], ignore_index=True)
    assert set(rob.shown(both, "cartpole", "epochs")["axis"]) == {"epochs", "reference"}
    assert "Seeds per cell: the lr axis 16 seeds, the epochs axis 8 seeds, TRPO 16 seeds." == rob.seeds_line(both)
    assert [rob.report.seeds_text(c) for c in ([16, 16], [8, 16, 8], [1], [])] == [
        "16 seeds", "8-16 seeds", "1 seed", "no seeds"]


def test_collapse_threshold_from_each_envs_own_scale():
    """Halfway from the random policy's return to the env's best final return: MountainCarContinuous'
    do-nothing seeds (0, above its random policy's -33) count as collapsed."""
    rows = pd.DataFrame({"env": "mountain_car_continuous", "score": [0.0, -0.0003, 94.0, 97.0, 99.0],
                         "status": ["ok", "ok", "ok", "ok", "failed"]})
    out = rob.with_collapse(rows)
    lo = rob.ENVS["mountain_car_continuous"].random_score
    assert np.allclose(out["threshold"], lo + 0.5 * (97.0 - lo))  # the failed row's 99 is no best
    assert out["collapsed"].tolist() == [True, True, False, False, True]
    assert rob.threshold_text("mountain_car_continuous", out["threshold"].iloc[0]) == \
        "threshold 31.9: random -33.1, best 97"


@pytest.fixture(scope="module")
def committed():
    """The committed study: scores.csv, its cell table (cells.csv, as --summarize computed it:
    test_committed_cells_are_the_scores_cells checks it against scores.csv) and programs."""
    out = os.path.join(os.path.dirname(os.path.dirname(__file__)), "results", "robustness")
    df = rob.read_csv(os.path.join(out, "scores.csv"))
    progs = rob.plan(list(rob.CPU_ENVS), rob.Settings(), out)
    return out, df, rob.read_cells(os.path.join(out, "cells.csv")), progs


def test_committed_cells_are_the_scores_cells(committed):
    """cells.csv holds what cell_table computes from scores.csv (2000 resamples, seed 0): checked
    exactly on a spread of cells (each cell's bootstrap is seeded alone, so a subset's cells are
    the whole table's), every cell's counts and medians in full."""
    out, df, cells, _ = committed
    pick = cells.groupby(["env", "axis"]).head(2)[["env", "axis", "algo", "value"]]
    value = np.where(df["axis"] == "epochs", df["epochs"], df["lr"])
    sub = df[[any(e == r.env and a == r.axis and g == r.algo and np.isclose(v, r.value) for r in pick.itertuples())
              for e, a, g, v in zip(df["env"], df["axis"], df["algo"], value)]]
    again = rob.cell_table(sub, 2000)
    key = ["env", "axis", "algo", "value"]
    pd.testing.assert_frame_equal(again.sort_values(key).reset_index(drop=True),
                                  cells.merge(pick, on=key).sort_values(key).reset_index(drop=True)[again.columns],
                                  check_dtype=False, rtol=0, atol=0)
    nb = rob.cell_table(df, 10)  # counts and quantiles do not depend on the bootstrap
    cols = [c for c in cells.columns if c not in ("iqm", "lo", "hi")]
    pd.testing.assert_frame_equal(nb[cols].sort_values(key).reset_index(drop=True),
                                  cells[cols].sort_values(key).reset_index(drop=True), check_dtype=False,
                                  rtol=1e-12)


def test_notes_are_written_from_the_committed_data(committed):
    out, df, cells, progs = committed
    assert notes.covers(df)
    with open(os.path.join(out, "notes.md")) as f:
        assert notes.markdown(cells, df, progs) == f.read()


def test_notes_words_follow_the_data(committed):
    """A comparison's words come from the numbers (or the claim is refused), so changed data
    cannot leave a false sentence behind."""
    out, df, cells, progs = committed
    text = " ".join(notes.markdown(cells, df, progs).split())  # the sentences, not notes.md's line breaks
    assert "15 of 16 PPO seeds end below the threshold (the other at 94.1)" in text
    assert "BPPO's and PPO's CIs overlap by 41.7" in text and "in 21 of 24 lr-axis cells" in text
    pend = (cells["env"] == "pendulum") & (cells["axis"] == "lr") & np.isclose(cells["value"], 1e-2)
    moved = cells.copy()
    moved.loc[pend & (moved["algo"] == "ppo"), "hi"] = -230.0  # now wholly below BPPO's [-224, -140]
    text2 = " ".join(notes.markdown(moved, df, progs).split())
    assert "BPPO's and PPO's CIs overlap" not in text2 and "BPPO's CI lies wholly above PPO's" in text2
    mcc = (cells["env"] == "mountain_car_continuous") & (cells["axis"] == "lr") & np.isclose(cells["value"], 1e-2)
    moved = cells.copy()
    moved.loc[mcc & (moved["algo"] == "btrpo"), "kl_exact_med"] = 1e-4  # a smaller step than PPO's
    with pytest.raises(notes.NotesError, match="moves \\*more\\* per update"):
        notes.markdown(moved, df, progs)


def test_log_panels_keep_y_tick_labels():
    """A log axis within one decade gets labelled ticks (matplotlib labels only powers of ten)."""
    import matplotlib.pyplot as plt

    for lo, hi in ((0.12, 0.9), (0.25, 0.34), (2e-3, 0.05)):
        fig, ax = plt.subplots()
        ax.plot([1, 2], [lo, hi])
        ax.set_yscale("log")
        rob._log_yticks(ax)
        fig.canvas.draw()
        y0, y1 = ax.get_ylim()
        shown = [t for t in ax.get_yticklabels() if t.get_text() and y0 <= t.get_position()[1] <= y1]
        assert len(shown) >= 2, (lo, hi, [t.get_text() for t in ax.get_yticklabels()])
        plt.close(fig)
