"""``python -m overlap_jax.paper``: the plan of each suite, one-line errors, the claim verdicts on
hand-made estimates, and a tiny run of each suite end to end (CPU, tiny layouts via overrides)."""

from __future__ import annotations

import dataclasses
import math
import os
import re

import numpy as np
import pandas as pd
import pytest

from overlap_jax.tools import paper
from overlap_jax.run import runs
from overlap_jax.run.stats import iqm
from overlap_jax.tools.paper import FAILS, HOLDS, NOT_RUN, OPEN, Claim, Estimate

TINY = ["num_envs=4", "num_steps=8", "epochs=2", "minibatches=2", "network.policy_hidden=[16]",
        "network.value_hidden=[16]", "eval_episodes=2", "progress=false"]


@pytest.mark.slow
def test_dry_run_prints_every_suites_plan(capsys, tmp_path):
    """mujoco: six envs of 4 algos x 9 seeds at 10M steps; classic: wpo only where actions are
    continuous, each algo with the beta of the paper's table, two entropies x 16 seeds; CartPole at
    40,960 steps and, as the alias key cartpole_200k, at the YAML's 200k with its fixed 4 seeds."""
    assert paper.main(["mujoco", "--dry-run", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for env in paper.MUJOCO.envs:
        assert f"  {env}: 4 algos x 9 seeds = 36 rows x 10,000,000 steps = 360,000,000 env steps [new]" in out
    assert "sweep.algo=[ppo,trpo_kl,btrpo,bppo]" in out
    assert out.startswith("MuJoCo (Brax, MJX backend): 6 env(s), one program each (gpu)")
    # the committed results hold envs split in two programs each: more programs than envs
    assert paper.main(["mujoco", "--dry-run"]) == 0
    head = re.match(r"MuJoCo \(Brax, MJX backend\): 6 env\(s\), (\d+) programs \(gpu\)", capsys.readouterr().out)
    assert head and int(head.group(1)) > 6
    assert paper.main(["classic", "--dry-run", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "cartpole: 12 algos x 2 entropies x 16 seeds = 384 rows x 40,960 steps" in out
    assert "cartpole_200k: 12 algos x 2 entropies x 4 seeds = 96 rows x 200,000 steps" in out
    assert "env=cartpole seeds=4 total_steps=200000 " in out
    assert "mountain_car_continuous: 13 algos x 2 entropies x 16 seeds = 416 rows" in out
    assert "algo_hyper.btrpo.beta=2 " in out and "algo_hyper.trpo_kl.beta=0.1 " in out
    assert "sweep.ent_coef=[0,0.01]" in out
    assert not os.listdir(tmp_path)  # a dry run writes nothing


def test_mujoco_v5_dry_run_prints_no_mujoco_deprecation(capfd, tmp_path):
    """MuJoCo's compiler warned on stderr (C, not Python warnings) that Gymnasium's HalfCheetah
    model uses the deprecated settotalmass, each time the env was made; other MuJoCo warnings
    still print. The suite's envs (envpool's ports) and Gymnasium's own env both stay quiet."""
    from overlap_jax import envs
    from overlap_jax.envs import gymnasium as gym_source

    gym_source.probe.cache_clear()  # the envs are made again here, not read from an earlier probe
    envs.env_info.cache_clear()
    try:
        assert paper.main(["mujoco_v5", "--dry-run", "--out", str(tmp_path)]) == 0
        envs.check_available("gymnasium:HalfCheetah-v5")  # makes Gymnasium's env
    finally:
        gym_source.probe.cache_clear()
        envs.env_info.cache_clear()
    out, err = capfd.readouterr()
    assert "halfcheetah_v5: 4 algos x 9 seeds" in out
    assert "deprecated" not in err and "WARNING" not in err, err
    import mujoco

    mujoco.get_mju_user_warning()("Nan, Inf or huge value in QACC")
    assert capfd.readouterr().err == "WARNING: Nan, Inf or huge value in QACC\n"


@pytest.mark.parametrize("args, message", [
    (["atari"], "unknown suite 'atari'; allowed: mujoco, dmc, classic"),
    (["mujoco", "--envs", "pong"], "the mujoco suite has no env 'pong'"),
    (["dmc", "--algos", "ppo,wpo"], "the dmc suite has no algo 'wpo'"),
    (["classic", "--budget-scale", "0"], "--budget-scale must be a positive number"),
    (["classic", "--seeds", "0"], "--seeds must be >= 1"),
    (["classic", "--reps", "5"], "--reps must be >= 10"),
    (["classic", "--envs", "cartpole", "lr=-1"], "lr must be > 0"),
])
def test_bad_arguments_end_in_one_line(capsys, args, message):
    assert paper.main(args + ["--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


# ---- verdicts ---------------------------------------------------------------------------------


def _e(iqm: float, half: float, n: int = 9) -> Estimate:
    return Estimate(iqm, iqm - half, iqm + half, n)


def test_verdicts_follow_the_confidence_intervals():
    est = {"hopper": {"ppo": _e(600, 50), "bppo": _e(1300, 100), "btrpo": _e(900, 50)},
           "ant": {"ppo": _e(1400, 100), "bppo": _e(1300, 150), "btrpo": _e(800, 50)}}
    best_hopper = Claim("", "best", "bppo", envs=("hopper",))
    assert paper.verdict(best_hopper, est, {}, ["hopper", "ant"])[0] == HOLDS
    assert paper.verdict(Claim("", "best", "ppo", envs=("hopper",)), est, {}, [])[0] == FAILS
    assert paper.verdict(Claim("", "best", "bppo", envs=("ant",)), est, {}, [])[0] == OPEN  # CIs overlap
    # gt on several envs: holds only if it holds on each; one reversal decides against it
    assert paper.verdict(Claim("", "gt", "bppo", "btrpo", ("hopper", "ant")), est, {}, [])[0] == HOLDS
    assert paper.verdict(Claim("", "gt", "bppo", "ppo", ("hopper", "ant")), est, {}, [])[0] == OPEN
    assert paper.verdict(Claim("", "gt", "btrpo", "ppo", ()), est, {}, ["hopper", "ant"])[0] == FAILS
    assert paper.verdict(Claim("", "gt", "bppo", "ppo", ("walker2d",)), est, {}, [])[0] == NOT_RUN
    # the Mean IQM claim reads the means
    means = {"ppo": _e(1000, 30), "bppo": _e(1300, 40)}
    v, why = paper.verdict(Claim("", "best", "bppo"), est, means, [])
    assert v == HOLDS and "bppo 1300.0 [1260.0, 1340.0]" in why
    # ... but a mean over some of the suite's envs is not the claim's mean: not decided, and said
    v, why = paper.verdict(Claim("", "best", "bppo"), est, means, ["hopper", "ant", "walker2d"])
    assert v == "not decided (2 of 3 envs run)" and why.startswith("over hopper, ant only: ")
    # a "best" claim with a rival not yet run is not decided, unless a rival that ran wins
    expected = {"hopper": ["ppo", "bppo", "btrpo", "trpo_kl"], "ant": ["ppo", "bppo", "btrpo", "trpo_kl"]}
    v, why = paper.verdict(best_hopper, est, {}, ["hopper", "ant"], expected=expected)
    assert v == "not decided (3 of 4 methods run)" and why.endswith("; not run: trpo_kl"), why
    assert paper.verdict(Claim("", "best", "ppo", envs=("hopper",)), est, {}, [], expected=expected)[0] == FAILS
    # one seed: no CI, so nothing separates
    assert paper.verdict(best_hopper, {"hopper": {"bppo": Estimate(5, math.nan, math.nan, 1),
                                                  "ppo": Estimate(1, math.nan, math.nan, 1)}}, {}, [])[0] == OPEN


def test_a_verdict_says_how_many_seeds_it_rests_on():
    """The fewest healthy seeds among the estimates a claim reads, shown beside its verdict."""
    est = {"hopper": {"bppo": _e(1300, 40, n=16), "ppo": _e(900, 40, n=14)}, "ant": {"bppo": _e(1, 1, n=3)}}
    suite = dataclasses.replace(paper.MUJOCO, claims=(Claim("b beats p", "gt", "bppo", "ppo", ("hopper",)),
                                                      Claim("b best", "best", "bppo", envs=("ant",)),
                                                      Claim("w best", "best", "wpo", envs=("walker2d",))))
    assert paper.claim_seeds(suite.claims[0], est, {}, suite.envs) == 14
    rows = [r for r in paper.claims_section(suite, est, {}) if r.startswith("| b") or r.startswith("| w")]
    assert "**holds at our budget** (14 seeds)" in rows[0]
    assert "**not run** |" in rows[2] and "seeds)" not in rows[2]


def test_mean_iqm_is_the_mean_of_per_env_iqms_with_a_bootstrap_ci():
    rng = np.random.default_rng(0)
    recs = [{"env": env, "method": m, "score": float(rng.normal(loc, 1.0)), "status": "ok"}
            for env, shift in (("a", 0.0), ("b", 100.0)) for m, loc in (("ppo", 10 + shift), ("bppo", 20 + shift))
            for _ in range(8)]
    recs.append({"env": "a", "method": "bppo", "score": 1e6, "status": "failed"})  # left out, counted
    scores = pd.DataFrame(recs)
    means = paper.mean_iqm(scores, ["a", "b"], reps=200)
    for m in ("ppo", "bppo"):
        ok = scores[(scores.method == m) & (scores.status == "ok")]
        want = np.mean([iqm(ok[ok.env == e].score.to_numpy()) for e in ("a", "b")])
        assert means[m].iqm == pytest.approx(want)
        assert means[m].lo < means[m].iqm < means[m].hi and means[m].hi - means[m].lo < 5
    assert means["bppo"].failed == 1 and means["ppo"].failed == 0
    assert means["ppo"].n == 8  # seeds per env, not summed over envs
    # an env split over two programs is listed twice by the jobs: it still counts once
    assert paper.mean_iqm(scores, ["a", "a", "b"], reps=200)["ppo"] == means["ppo"]
    assert "(1 failed row left out)" in means["bppo"].text()


def test_the_mean_over_envs_leaves_out_an_env_some_methods_have_not_run():
    """halfcheetah with ppo, trpo_kl and btrpo finished but not bppo: the mean (and the mean
    claim) cover only the envs every method has run; a second column adds the partial env for
    the methods that have it, and the line above the table names what is missing."""
    suite = dataclasses.replace(paper.MUJOCO, envs=("hopper", "halfcheetah"))
    means = {m: _e(v, 10) for m, v in (("ppo", 300), ("trpo_kl", 200), ("btrpo", 250), ("bppo", 400))}
    wider = {m: _e(v, 10) for m, v in (("ppo", 900), ("trpo_kl", 800), ("btrpo", 850))}
    lines = paper.mean_section(suite, ["hopper"], means, {"halfcheetah": ["bppo"]}, wider)
    text = "\n".join(lines)
    assert "Over hopper (halfcheetah left out: bppo not run there yet; the paper's mean is over all 2)." in text
    assert "| ours with halfcheetah added (2 envs) |" in text
    assert "| bppo | 400.0 [390.0, 410.0] | not run on halfcheetah |" in text
    assert "| ppo | 300.0 [290.0, 310.0] | 900.0 [890.0, 910.0] |" in text
    # no partial env: one column, as before
    assert "added" not in "\n".join(paper.mean_section(suite, ["hopper", "halfcheetah"], means))
    # the mean claim is not decided while an env is left out of the mean, and says why
    est = {"hopper": {m: e for m, e in means.items()}, "halfcheetah": wider}
    v, why = paper.verdict(Claim("", "best", "bppo"), est, means, suite.envs, mean_envs=["hopper"])
    assert v == "not decided (1 of 2 envs run)", v
    assert why.startswith("over hopper only (halfcheetah: not every method run yet): "), why


def test_an_env_split_over_programs_is_planned_as_its_parts(tmp_path):
    """`--algos` splits an env over calls (run-ppo+bppo, run-trpo_kl+btrpo); the whole suite's
    command then reads those back instead of planning the env's whole program again, and where
    some algos are trained it plans one program of the rest (never a second copy of an algo)."""
    out = str(tmp_path)
    one = paper.plan(paper.MUJOCO, out, ["humanoid"], ["ppo", "bppo"])
    assert [os.path.basename(j.run_dir) for j in one] == ["run-ppo+bppo"]
    for algos in ("ppo+bppo", "trpo_kl+btrpo"):
        d = tmp_path / "humanoid" / f"run-{algos}"
        d.mkdir(parents=True)
        (d / "summary.json").write_text('{"interrupted": false}')
        whole = paper.plan(paper.MUJOCO, out, ["humanoid"])
        if algos == "ppo+bppo":  # half of the algos trained: a program of the other half is planned
            assert [(os.path.basename(j.run_dir), j.algos, j.status) for j in whole] == [
                ("run-ppo+bppo", ("ppo", "bppo"), "finished"), ("run-trpo_kl+btrpo", ("trpo_kl", "btrpo"), "new")]
    assert [(os.path.basename(j.run_dir), j.algos, j.status) for j in whole] == [
        ("run-ppo+bppo", ("ppo", "bppo"), "finished"), ("run-trpo_kl+btrpo", ("trpo_kl", "btrpo"), "finished")]


# ---- tiny runs of each suite ------------------------------------------------------------------


def _tiny(suite: str, env: str, scale: float, out: str, *more: str) -> int:
    # 50 bootstrap resamples: rliable's bootstrap is most of a report's time at the default 2000
    return paper.main([suite, "--envs", env, "--algos", "ppo,bppo", "--seeds", "2", "--out", out,
                       "--budget-scale", str(scale), "--reps", "50", *TINY, *more])


def _check_outputs(out: str, suite: paper.Suite, env: str) -> str:
    scores = pd.read_csv(os.path.join(out, "scores.csv"))
    assert set(scores.algo) == {"ppo", "bppo"} and (scores.status == "ok").all()
    assert len(scores) == 2 * 2 * max(1, len(suite.ent_coefs)) and scores.eval_det.notna().all()
    assert os.path.isfile(os.path.join(out, "report", "report.md"))
    text = open(os.path.join(out, "RESULTS.md")).read()
    for other in suite.envs:
        assert f"### {other}" in text
    assert text.count("not run: no finished run under --out yet") >= len(suite.envs) - 1
    assert "(rliable, 50 resamples)" in text
    assert "## The paper's claims" in text and "| claim (the paper) | verdict | our numbers |" in text
    return text


@pytest.mark.slow
def test_classic_tiny_run_writes_results_and_resumes(tmp_path, capsys):
    out = str(tmp_path / "classic")
    assert _tiny("classic", "cartpole", 0.005, out) == 0
    text = _check_outputs(out, paper.CLASSIC, "cartpole")
    s = runs.read_summary(os.path.join(out, "cartpole", "run-bppo+ppo"))
    row = next(line for line in text.splitlines() if line.startswith("| bppo (ent_coef=0.01) |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2] == "2" and cells[-1] == "448.21"  # ours (2 seeds) beside the paper's number
    assert cells[1].startswith(f"{np.mean(s['final_eval_return_det'][2:4]):.1f}")  # rows 2, 3: bppo at ent 0.01
    # the last-5-evaluations and stochastic columns beside the declared one
    assert "| last 5 evals: IQM [95% CI] | stochastic eval: IQM [95% CI] |" in text
    assert cells[4].startswith(f"{np.mean(s['final_eval_return_stoch'][2:4]):.1f}")
    capsys.readouterr()
    # other settings are refused, not mixed in
    assert _tiny("classic", "cartpole", 0.005, out, "lr=1e-2") == 2
    err = capsys.readouterr().err
    assert "was trained with other settings (" in err and "algo_hyper" in err
    # again, with the alias key: the finished env is read back, nothing trains; the alias,
    # CartPole again at another budget, trains its fixed 4 seeds whatever --seeds says, scored
    # under its own key (not as more cartpole seeds), with its own report and section
    assert _tiny("classic", "cartpole,cartpole_200k", 0.005, out) == 0
    assert "cartpole: finished, read back from" in capsys.readouterr().out
    scores = pd.read_csv(os.path.join(out, "scores.csv"))
    assert scores.groupby("env").size().to_dict() == {"cartpole": 8, "cartpole_200k": 16}
    assert os.path.isfile(os.path.join(out, "report", "cartpole_200k", "report.md"))
    text = open(os.path.join(out, "RESULTS.md")).read()
    assert "so this budget ranks nothing" in text and "a claim can hold only where every seed" in text
    alias = text[text.index("### cartpole_200k"):text.index("### mountain_car_continuous")]
    assert "| bppo (ent_coef=0.01) |" in alias and alias.count("| 4 | ") == 4  # its 4 seeds per method


@pytest.mark.slow
def test_mujoco_tiny_run(tmp_path):
    out = str(tmp_path / "mujoco")
    # 64 steps: 2 updates; Brax's spring backend compiles in about half MJX's time, and nothing
    # the suite does depends on the backend (MJX training: test_checkpoint's Brax CLI test)
    assert _tiny("mujoco", "inverted_pendulum", 6.4e-6, out, "env.backend=spring") == 0
    _check_outputs(out, paper.MUJOCO, "inverted_pendulum")


@pytest.mark.slow
def test_dmc_tiny_run(tmp_path):
    out = str(tmp_path / "dmc")
    assert _tiny("dmc", "cartpole_swingup", 6.4e-6, out) == 0
    _check_outputs(out, paper.DMC, "cartpole_swingup")


def test_pairwise_claims_carry_the_probability_of_improvement():
    """A "beats" claim's row shows P(a > b) per env: the fraction of (a run, b run) pairs that a
    wins, ties counting half (here 6 of 9 pairs), with a bootstrap CI inside [0, 1]; a "best"
    claim shows none."""
    scores = pd.DataFrame({"env": "cartpole", "method": ["x"] * 3 + ["y"] * 3,
                           "score": [1.0, 3.0, 5.0, 2.0, 2.0, 2.0], "status": "ok"})
    gt = paper.Claim("x beats y", "gt", "x", "y", ("cartpole",))
    text = paper.claim_poi(gt, scores, ("cartpole",), reps=200)
    assert text.startswith("cartpole: 0.67 [")
    lo, hi = (float(v) for v in text.split("[")[1].rstrip("]").split(", "))
    assert 0.0 <= lo <= 0.67 <= hi <= 1.0
    assert paper.claim_poi(paper.Claim("x is best", "best", "x", envs=("cartpole",)), scores, ("cartpole",)) == ""


def test_procgen_table_is_the_papers_mean_and_std_beside_ours(capsys, tmp_path):
    """The paper's Procgen table is mean ± std across 3 seeds; BTRPO-BC is our btrpo (SPEC)."""
    s = paper.PROCGEN
    assert s.envs == ("coinrun", "heist", "jumper", "ninja") and s.seeds == 3
    assert s.algos == ("ppo", "trpo_kl", "btrpo", "bppo") and set(s.steps.values()) == {25_000_000}
    assert paper._paper_cell(s, "coinrun", "btrpo") == "4.87 ± 4.69"
    assert paper._paper_cell(s, "jumper", "bppo") == "5.87 ± 1.8"
    df = pd.DataFrame({"env": ["coinrun"] * 4, "method": ["ppo"] * 3 + ["bppo"],
                       "score": [1.0, 2.0, 3.0, 7.0], "status": ["ok", "ok", "ok", "ok"]})
    sp = paper.spreads(df)
    assert sp["coinrun"]["ppo"] == (2.0, 1.0) and math.isnan(sp["coinrun"]["bppo"][1])
    lines = paper.env_section(s, "coinrun", [], {}, "later", sp["coinrun"])
    assert lines[-2].startswith("not run: later")  # no finished job: no table yet
    try:
        from overlap_jax.envs import procgen
        procgen.require()
    except ValueError:
        return  # the plan composes each program's config, which needs procgen importable
    assert paper.main(["procgen", "--dry-run", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for env in s.envs:
        assert f"  {env}: 4 algos x 3 seeds = 12 rows x 25,000,000 steps = 300,000,000 env steps [new]" in out
    assert "updates_per_chunk=25" in out and not os.listdir(tmp_path)


def _committed_copy(suite: str, dst, envs: tuple[str, ...] | None = None) -> str:
    """The committed files of results/paper/<suite> (git ls-files: no metrics.csv, no
    checkpoints), copied to ``dst``: what a fresh clone holds (``envs``: only their run
    directories, the rest of the suite's files all)."""
    import shutil
    import subprocess
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    src = os.path.join("results", "paper", suite)
    files = subprocess.run(["git", "-C", root, "ls-files", src], capture_output=True, text=True,
                           check=True).stdout.split()
    if not files:
        pytest.skip(f"{src} is not in a git checkout here")
    for f in files:
        rel = os.path.relpath(f, src)
        if envs is not None and os.sep in rel and rel.split(os.sep)[0] not in envs + ("report",):
            continue
        target = os.path.join(str(dst), rel)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        shutil.copy(os.path.join(root, f), target)
    return str(dst)


@pytest.mark.slow
def test_mujoco_summarize_works_on_the_committed_results_alone(tmp_path, monkeypatch):
    """A fresh clone's `paper mujoco --summarize`: from summary.json, eval.csv and curves.csv.gz
    alone it writes every table and figure (the ratio figure of each env with curves, humanoid's
    committed mechanistic figure kept); and a failure while writing leaves the outputs as they
    were (everything is built aside, then moved into place)."""
    # ant (curves.csv.gz committed) and humanoid (merged before it: its figure kept), not the
    # rest: the same paths at half the time
    out = _committed_copy("mujoco", tmp_path / "mujoco", ("ant", "humanoid"))
    assert not any(f == "metrics.csv" for _, _, fs in os.walk(out) for f in fs)
    assert paper.main(["mujoco", "--summarize", "--out", out, "--reps", "10"]) == 0
    text = open(os.path.join(out, "RESULTS.md")).read()
    scores = pd.read_csv(os.path.join(out, "scores.csv"))
    finished = sorted(set(scores.env))
    assert finished == ["ant", "humanoid"]
    assert (scores.groupby(["env", "algo"]).size() == 9).all()  # 9 seeds of every cell
    for env in finished:
        sec = text[text.index(f"### {env}"):]
        assert "| last 5 evals: IQM [95% CI] | stochastic eval: IQM [95% CI] |" in sec.split("###")[1]
        if os.path.isfile(os.path.join(out, f"ratios_{env}.png")):
            assert f"![ratios_{env}.png](ratios_{env}.png)" in text
    assert os.path.isfile(os.path.join(out, "ratios_ant.png"))
    assert "![humanoid_ratios.png](humanoid_ratios.png)" in text
    report_md = open(os.path.join(out, "report", "report.md")).read()
    assert "ratio_diagnostics.png" in report_md  # curves from curves.csv.gz, not dropped
    for link in [x.split(")")[0] for x in report_md.split("](figures/")[1:]]:
        assert os.path.isfile(os.path.join(out, "report", "figures", link)), link
    before = {p: open(os.path.join(out, p), "rb").read() for p in ("RESULTS.md", "scores.csv", "report/report.md")}

    def boom(*a, **k):
        raise OSError("disk full (test)")

    # the failure comes after scores.csv is written aside and before anything else is: the
    # report (most of the time) is not built a second time
    monkeypatch.setattr(paper.report, "write_report", boom)
    with pytest.raises(OSError):
        paper.summarize(paper.MUJOCO, paper.discover(paper.MUJOCO, out), out, "test", "not run", reps=10)
    assert {p: open(os.path.join(out, p), "rb").read() for p in before} == before
    assert not [x for x in os.listdir(out) if x.startswith(".summarize-")]


def test_a_call_that_cannot_fit_is_refused_before_training(tmp_path):
    """--call-limit: ant's 36 rows x 10M at the measured 734,646 steps/s need ~550 s with compile,
    over 0.9 of a 560 s call; one 18-row half (~305 s) fits. halfcheetah's 18-row half at the
    measured 221,008 steps/s (~874 s) cannot, one algo (~467 s) can; an env without a measured
    throughput (DM Control's cartpole_swingup) passes."""
    out = str(tmp_path)
    whole = paper.plan(paper.MUJOCO, out, ["ant"])
    est = paper.estimate_s(paper.MUJOCO, whole[0])
    assert est == pytest.approx(36 * 10_000_000 / 734_646 + paper.COMPILE_S)
    with pytest.raises(paper.ConfigError, match=r"need ~550 s .* call limit of 560 s"):
        paper.check_call_limit(paper.MUJOCO, whole, 560)
    paper.check_call_limit(paper.MUJOCO, paper.plan(paper.MUJOCO, out, ["ant"], ["ppo", "bppo"]), 560)
    with pytest.raises(paper.ConfigError, match=r"need ~874 s"):
        paper.check_call_limit(paper.MUJOCO, paper.plan(paper.MUJOCO, out, ["halfcheetah"], ["ppo", "bppo"]), 560)
    paper.check_call_limit(paper.MUJOCO, paper.plan(paper.MUJOCO, out, ["halfcheetah"], ["ppo"]), 560)
    paper.check_call_limit(paper.DMC, paper.plan(paper.DMC, out, ["cartpole_swingup"]), 560)
    assert paper.main(["mujoco", "--envs", "ant", "--out", out, "--dry-run", "--call-limit", "560"]) == 2


def test_the_v5_table_is_set_beside_the_brax_tables_ordering():
    """Hand-made IQMs: here bppo > btrpo > ppo > trpo_kl, there ppo > bppo > trpo_kl > btrpo:
    of the 6 pairs 3 keep their order and 3 flip (tau 0); here 4 pairs separate (btrpo's wide CI
    overlaps bppo's and ppo's), there 1 (ppo > btrpo), and none in both. An env without a twin
    result is left out."""
    here = {"hopper_v5": {"ppo": _e(1000, 50), "bppo": _e(2000, 50), "btrpo": _e(1500, 600), "trpo_kl": _e(500, 50)},
            "ant_v5": {"ppo": _e(1000, 50)}}
    there = {"hopper": {"ppo": _e(348, 10), "bppo": _e(341, 140), "trpo_kl": _e(331, 15), "btrpo": _e(276, 40)}}
    lines = paper.ordering_section(paper.MUJOCO_V5, here, there=there)
    assert lines[0] == "## Against the MuJoCo (Brax, MJX backend) table"
    rows = [x for x in lines if x.startswith("| hopper_v5")]
    assert rows == ["| hopper_v5 / hopper | bppo > btrpo > ppo > trpo_kl | ppo > bppo > trpo_kl > btrpo | +0.00 | "
                    "4 / 1 / 0 / 0 |"]
    assert not any(x.startswith("| ant_v5") for x in lines)
    # ties (every seed at the ceiling) are shown as ties and count 0, not as an agreeing order
    tied = {"hopper_v5": {m: _e(1000, 0) for m in ("ppo", "trpo_kl", "btrpo", "bppo")}}
    row = next(x for x in paper.ordering_section(paper.MUJOCO_V5, tied, there=there) if x.startswith("| hopper_v5"))
    assert row.startswith("| hopper_v5 / hopper | ppo = trpo_kl = btrpo = bppo | ppo > bppo > trpo_kl > btrpo | +0.00 |")
    assert paper.ordering_section(paper.MUJOCO, here, there=there) == []


def test_a_difference_within_the_practical_margin_is_equal_in_practice():
    """MountainCarContinuous at its ceiling: bppo 93.4 against ppo 93.9 with separated CIs is
    not "does not hold" but "equal in practice" where the margin (1% of the range: ~1.3) covers
    both CIs; a narrower margin still fails; a margin of 0 keeps the plain rule."""
    est = {"mcc": {"bppo": Estimate(93.4, 93.3, 93.5, 16), "ppo": Estimate(93.9, 93.8, 94.0, 16),
                   "trpo_kl": Estimate(80.0, 79.0, 81.0, 16)}}
    best = Claim("", "best", "bppo", envs=("mcc",))
    v, why = paper.verdict(best, est, {}, ["mcc"], {"mcc": 1.33})
    assert v == paper.EQUAL and "within the practical margin (1.33) of bppo: ppo" in why
    assert paper.verdict(best, est, {}, ["mcc"], {"mcc": 0.3})[0] == FAILS
    assert paper.verdict(best, est, {}, ["mcc"])[0] == FAILS
    assert paper.verdict(Claim("", "gt", "bppo", "ppo", ("mcc",)), est, {}, [], {"mcc": 1.33})[0] == paper.EQUAL
    assert paper.verdict(Claim("", "gt", "bppo", "trpo_kl", ("mcc",)), est, {}, [], {"mcc": 1.33})[0] == HOLDS
    # overlapping CIs: equal in practice only where both are narrow enough, else inconclusive
    near = {"mcc": {"bppo": Estimate(93.4, 93.0, 93.8, 16), "ppo": Estimate(93.5, 93.1, 94.0, 16)}}
    assert paper.verdict(Claim("", "gt", "bppo", "ppo", ("mcc",)), near, {}, [], {"mcc": 1.33})[0] == paper.EQUAL
    wide = {"mcc": {"bppo": Estimate(93.4, 60.0, 99.0, 16), "ppo": Estimate(93.5, 61.0, 99.5, 16)}}
    assert paper.verdict(Claim("", "gt", "bppo", "ppo", ("mcc",)), wide, {}, [], {"mcc": 1.33})[0] == OPEN


def test_the_probability_of_improvement_reading_says_which_method_it_favours():
    c = Claim("", "gt", "bppo", "ppo", ("humanoid", "mcc"))
    assert paper.poi_reading(c, [("humanoid", 0.78, 0.52, 0.98), ("mcc", 0.25, 0.09, 0.44)]) == (
        "humanoid: P(a > b) favours bppo; mcc: P(a > b) favours ppo")
    assert paper.poi_reading(c, [("humanoid", 0.6, 0.4, 0.8)]) == ""
