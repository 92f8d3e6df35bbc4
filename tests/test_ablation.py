"""experiments/ablation.py without training: the programs it would run, the paper's numbers,
and the table built from (fake) summaries."""

from __future__ import annotations

import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "experiments"))
import ablation  # noqa: E402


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
