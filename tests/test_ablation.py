"""experiments/ablation.py without training: the programs it would run, the paper's numbers,
and the table built from (fake) summaries."""

from __future__ import annotations

import json
import os

import pytest

from conftest import experiment

ablation = experiment("ablation")


def test_full_plan_matches_the_paper_grids():
    args = ablation.parse([])
    assert args.total_steps == 1_000_000 and args.seeds == 4
    progs = ablation.plan(args, "mountain_car_continuous")
    assert [(t.name, a, bs) for t, a, bs, _ in progs] == [
        (t, a, bs) for t, algos in (("clip", ("bppo", "ppo")), ("beta", ("trpo_kl", "btrpo")))
        for a in algos for bs in (8192, 16384, 32768)]
    for table, algo, bs, cfg in progs:
        assert cfg.static.algo == algo and cfg.static.batch_size == bs and cfg.static.num_steps == 256
        assert cfg.static.total_steps == 1_000_000 and cfg.seeds == 4
        assert cfg.sweep == ((table.key, table.values), ("lr", (1e-4, 3e-4, 1e-3)))
    assert len(progs) == 12 and sum(len(c.sweep[0][1]) * 3 * 4 for *_, c in progs) == 6 * 36 + 6 * 60


def test_tables_option_selects_programs():
    progs = ablation.plan(ablation.parse(["--tables", "clip"]), "mountain_car_continuous")
    assert {t.name for t, *_ in progs} == {"clip"} and len(progs) == 6
    with pytest.raises(SystemExit):
        ablation.parse(["--tables", "clip,kl"])


def test_paper_numbers_and_bad_batch():
    clip, beta = ablation.TABLES
    assert ablation.paper_value(clip, "bppo", 0.5, 8192, 3e-4) == -99.6
    assert ablation.paper_value(clip, "ppo", 0.5, 8192, 3e-4) == 92.6
    assert ablation.paper_value(beta, "trpo_kl", 0.0, 16384, 3e-4) == 93.9  # the paper's TRPO column
    assert ablation.paper_value(beta, "btrpo", 0.1, 8192, 1e-4) == 92.4
    assert ablation.paper_value(beta, "btrpo", 0.1, 512, 1e-4) is None
    assert len(clip.paper) == 27 and len(beta.paper) == 45
    assert ablation.main(["--batch-sizes", "1000"]) == 2


def test_table_from_summaries():
    args = ablation.parse(["--clips", "0.2", "--batch-sizes", "8192", "--lrs", "3e-4", "--seeds", "2"])
    clip = ablation.TABLES[0]
    _, _, _, cfg = ablation.plan(args, "mountain_car_continuous")[0]
    recs = []
    for algo, det, train in (("bppo", [90.0, 50.0], [80.0, 40.0]), ("ppo", [-10.0, -20.0], [-12.0, -22.0])):
        summary = {"rows": [{"row": i, "seed": i, "hyper": {"clip_eps": 0.2, "lr": 3e-4}} for i in range(2)],
                   "final_eval_return_det": det, "final_eval_return_stoch": det, "final_return": train}
        recs += ablation.records(clip, algo, 8192, cfg, summary)
    md = ablation.table_markdown(recs, clip, args, "MountainCarContinuous-v0").splitlines()
    assert md[-1] == "| 0.2 | 8192 | 3e-4 | 70.0 | 60.0 | 21.1 | -15.0 | -17.0 | -15.1 |"
    # without evaluation the training return is the score
    recs[0]["final_eval_return_det"] = None
    assert ablation.score(recs[0]) == 80.0


def _fake_records(table, args, values=(90.0, 50.0)):
    recs = []
    for i, (t, algo, bs, cfg) in enumerate(p for p in ablation.plan(args, "mountain_car_continuous")
                                           if p[0].name == table.name):
        summary = {"rows": [{"row": r, "seed": r, "hyper": {table.key: v, "lr": lr}}
                            for r, (v, lr) in enumerate((v, lr) for v in table.values for lr in args.lrs)],
                   "run_dir": f"/x/{algo}-bs{bs}"}
        n = len(summary["rows"])
        summary.update(final_eval_return_det=[values[i % 2] + r for r in range(n)],
                       final_eval_return_stoch=[None] * n, final_return=[1.5 * r for r in range(n)])
        recs += ablation.records(t, algo, bs, cfg, summary)
    return recs


def _meta(args, per_table):
    return {"per_table": per_table,
            "settings": {**ablation.settings(args, ablation.plan(args, "mountain_car_continuous")[0][3]),
                         "tables": list(per_table)}}


def _settings(args):
    return ablation.settings(args, ablation.plan(args, "mountain_car_continuous")[0][3])


@pytest.mark.slow
def test_merge_keeps_other_tables_with_their_provenance(tmp_path, capsys):
    """--tables beta --merge: the clip table already in --out is kept (records round-trip through
    scores.csv with their types), beside the new beta table, each with its own command; another
    budget is refused before anything runs."""
    clip, beta = ablation.TABLES
    small = ["--batch-sizes", "8192", "--lrs", "3e-4", "--seeds", "1"]
    out = str(tmp_path / "res")
    a_clip = ablation.parse(small + ["--tables", "clip"])
    clip_recs = _fake_records(clip, a_clip)
    prov = {"command": "python experiments/ablation.py --tables clip", "wall_time_s": 60.0,
            "program_time_s": 50.0, "programs": 2, "rows": len(clip_recs), "finished": "2026-12-13T06:06:37",
            "machine": {"host": "h", "cpu": "c", "cpu_count": 2, "platform": "cpu", "devices": ["cpu:0"]}}
    ablation.write_outputs(out, "MountainCarContinuous-v0", clip_recs, a_clip, _meta(a_clip, {"clip": prov}))

    a_beta = ablation.parse(small + ["--tables", "beta", "--merge"])
    kept, kept_prov = ablation.previous(out, a_beta, _settings(a_beta))
    assert kept == clip_recs and kept_prov == {"clip": prov}
    beta_recs = _fake_records(beta, a_beta, (-20.0, 10.0))
    prov_b = {**prov, "command": "python experiments/ablation.py --tables beta --merge", "read_back": 2}
    ablation.write_outputs(out, "MountainCarContinuous-v0", kept + beta_recs, a_beta,
                           _meta(a_beta, {"clip": prov, "beta": prov_b}))
    md = open(os.path.join(out, "tables.md")).read()
    assert clip.caption in md and beta.caption in md
    assert "Table clip: command `python experiments/ablation.py --tables clip`" in md
    assert "Table beta: command `python experiments/ablation.py --tables beta --merge`" in md
    assert "2 of its programs were read back" in md
    assert os.path.getsize(os.path.join(out, "heatmap_clip.png")) > 0
    assert os.path.getsize(os.path.join(out, "heatmap_beta.png")) > 0
    assert len(ablation.read_scores(os.path.join(out, "scores.csv"))) == len(clip_recs) + len(beta_recs)
    # the beta rows are replaced, not duplicated, when beta runs again (even with other betas)
    again, _ = ablation.previous(out, ablation.parse(small + ["--tables", "beta", "--betas", "3"]),
                                 _settings(ablation.parse(small + ["--tables", "beta", "--betas", "3"])))
    assert again == clip_recs
    # kept tables must share the settings: other seeds, clips or extra overrides are refused
    for extra, what in ((["--seeds", "2"], "seeds=1, this run has seeds=2"),
                        (["--clips", "0.3"], "clips="), (["--set", "ent_coef=0"], "ent_coef=0.01")):
        argv = ["--batch-sizes", "8192", "--lrs", "3e-4", "--seeds", "1", *extra, "--tables", "beta",
                "--merge", "--out", out]
        assert ablation.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert what in err and len(err.splitlines()) == 1, err


@pytest.mark.slow
def test_main_merge_end_to_end(tmp_path, monkeypatch):
    """main() with --merge, training replaced by fake summaries: the second invocation keeps the
    first one's table and provenance and records its own, read-back programs included."""
    calls = []

    def fake_train(cfg, run_dir, log):
        calls.append(run_dir)
        table = ablation.TABLES[0] if "/clip/" in run_dir else ablation.TABLES[1]
        rows = [{"row": i, "seed": i % cfg.seeds, "hyper": {table.key: v, "lr": lr}}
                for i, (v, lr) in enumerate((v, lr) for v in cfg.sweep[0][1] for lr in cfg.sweep[1][1]
                                            for _ in range(cfg.seeds))]
        n = len(rows)
        return {"rows": rows, "final_eval_return_det": [float(i) for i in range(n)],
                "final_eval_return_stoch": [0.0] * n, "final_return": [1.0] * n, "run_dir": run_dir,
                "compile_time_s": 1.0, "train_time_s": 2.0, **({"_read_back": True} if "beta" in run_dir else {})}

    monkeypatch.setattr(ablation, "train_program", fake_train)
    out, root = str(tmp_path / "res"), str(tmp_path / "runs")
    base = ["--batch-sizes", "8192", "16384", "--lrs", "3e-4", "--seeds", "2", "--out", out, "--runs-root", root]
    assert ablation.main(base + ["--tables", "clip"]) == 0
    assert ablation.main(base + ["--tables", "beta", "--merge"]) == 0
    assert len(calls) == 8  # 2 algos x 2 batch sizes per table
    meta = json.load(open(os.path.join(out, "metadata.json")))
    assert list(meta["per_table"]) == ["clip", "beta"] and meta["settings"]["tables"] == ["clip", "beta"]
    assert meta["per_table"]["clip"]["command"].endswith("--tables clip")
    assert meta["per_table"]["beta"]["command"].endswith("--tables beta --merge")
    assert meta["per_table"]["beta"]["read_back"] == 4 and meta["per_table"]["clip"].get("read_back") == 0
    assert meta["per_table"]["clip"]["program_time_s"] == 4 * 3.0 and meta["per_table"]["beta"]["programs"] == 4
    recs = ablation.read_scores(os.path.join(out, "scores.csv"))
    assert sum(r["table"] == "clip" for r in recs) == 4 * 3 * 2 and sum(r["table"] == "beta" for r in recs) == 4 * 5 * 2
    assert meta["rows"] == len(recs)
