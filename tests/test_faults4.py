"""Faults, round four (issue 47): a run inside another run's folders, Procgen modes a game lacks
and env failures inside the host callback, runs that cannot fit, and the small ones. Each case
ends in one line on stderr with the right exit code and loses nothing. Most tests compile
nothing (a case that would have trained before its fix fails at once instead: ``_no_training``);
the few that train reuse the session's CartPole program (``cartpole_run``) or a small
LunarLander one."""

from __future__ import annotations

import math
import os
import re

import numpy as np
import pytest

from overlap_jax.run import checkpoint, config, hostloop, overrides as overrides_lib, runs, train

# test_errors.py's layout and CLI runner (one compiled program, should a case reach it)
from test_errors import TINY, _main  # noqa: E402


@pytest.fixture
def _no_training(monkeypatch):
    """Building a program fails the test at once (before a fix, these cases went on to train)."""
    def refuse(cls, cfg, log):
        raise AssertionError("training started")

    monkeypatch.setattr(hostloop.Job, "start", classmethod(refuse))


def _run_dir(path, *extra: str) -> str:
    """A run directory as a new run leaves it before its first checkpoint: config.yaml/.json."""
    path = str(path)
    os.makedirs(path, exist_ok=True)
    runs.write_config(path, config.load(TINY + list(extra) + [f"run_dir='{path}'"]))
    return path


def _one_line(err: str) -> str:
    assert err.startswith("overlap_jax: error: ") and err.count("\n") == 1, err
    return err


def _files(d) -> dict[str, bytes]:
    return {os.path.join(r, f): open(os.path.join(r, f), "rb").read()
            for r, _, fs in os.walk(d) for f in fs}


# ---- 1. a run inside another run's managed folders ----------------------------------------


@pytest.mark.parametrize("sub", ["checkpoints/1", "checkpoints", "checkpoints/1/deeper", "tb/x", "wandb"])
def test_a_run_dir_inside_a_run_directorys_folders_is_refused(sub, tmp_path, _no_training):
    """run_dir=tB/checkpoints/1 trained, and a later resume=tB pruned it away (config, metrics,
    summary); now refused in one line, exit 2, nothing created."""
    parent = _run_dir(tmp_path / "tB")
    before = _files(parent)
    rc, _, err = _main(TINY + [f"run_dir={parent}/{sub}"])
    assert rc == 2 and f"run_dir '{parent}/{sub}' is within {parent}/{sub.split('/')[0]}, which the run " \
                       f"directory {parent} manages" in _one_line(err)
    assert "choose a run_dir outside it" in err
    assert _files(parent) == before and sorted(os.listdir(parent)) == ["config.json", "config.yaml"]


def test_a_runs_root_inside_a_run_directory_is_refused(tmp_path, _no_training):
    parent = _run_dir(tmp_path / "tB")
    rc, _, err = _main(TINY + [f"runs_root={parent}/checkpoints"])
    assert rc == 2 and f"is within {parent}/checkpoints" in _one_line(err)
    assert not os.path.exists(f"{parent}/checkpoints")


def test_a_run_dir_beside_a_runs_folders_is_allowed(tmp_path):
    """Only what a run directory owns is refused: a folder of the user's beside them is not."""
    parent = _run_dir(tmp_path / "tB")
    assert runs.enclosing_run(f"{parent}/notes/run") is None
    assert runs.enclosing_run(f"{parent}/checkpoints/1") == (parent, "checkpoints")
    assert runs.enclosing_run(f"{tmp_path}/other/checkpoints/1") is None  # no run directory above


def test_a_run_nested_in_checkpoints_is_never_pruned_nor_loaded(tmp_path, _no_training):
    """A run made inside tB/checkpoints/ before the refusal existed: resume=tB (which prunes old
    checkpoints) and overwrite=true are refused in one line naming it, so nothing of it is lost;
    resuming the nested run itself is refused too; it is never taken for a checkpoint (resume=tA
    with tA/checkpoints/9999 said "checkpoint .../9999 is incomplete")."""
    parent = _run_dir(tmp_path / "tB")
    nested = _run_dir(f"{parent}/checkpoints/9999")
    before = _files(nested)
    assert checkpoint.updates(parent) == [] and checkpoint.latest(parent) is None
    rc, _, err = _main([f"resume={parent}"])
    assert rc == 2 and err == (f"overlap_jax: error: {nested} is a run directory inside {parent}'s checkpoints/ "
                               f"folder, which resuming it (old checkpoints are pruned) would delete; move it "
                               f"out of {parent} first\n")
    rc, _, err = _main(TINY + [f"run_dir={parent}", "overwrite=true"])
    assert rc == 2 and f"{nested} is a run directory inside {parent}'s checkpoints/ folder, which " \
                       f"overwrite=true would delete" in _one_line(err)
    rc, _, err = _main([f"resume={nested}"])
    assert rc == 2 and f"resume={nested}: it lies inside {parent}/checkpoints, which resuming or overwriting " \
                       f"the run directory {parent} deletes" in _one_line(err)
    assert _files(nested) == before


def test_a_run_nested_in_a_static_sweep_programs_checkpoints_is_found(tmp_path):
    sweep_dir = _run_dir(tmp_path / "sweep")
    nested = _run_dir(f"{sweep_dir}/p00-num_envs_4/checkpoints/3")
    with pytest.raises(config.ConfigError, match=f"inside {sweep_dir}'s p00-num_envs_4/checkpoints/ folder"):
        runs.check_not_nested(sweep_dir, "resuming it")
    assert runs.nested_runs(sweep_dir) == [nested]


# ---- 5. resume= read by the rules run_dir= follows -----------------------------------------


@pytest.mark.parametrize("value", ["", "''"])
def test_an_empty_resume_is_refused(value, tmp_path, _no_training):
    """resume= (empty) started a fresh default run under runs/."""
    rc, _, err = _main([f"resume={value}", f"runs_root={tmp_path}"])
    assert rc == 2 and "resume= is empty; give the run directory to continue" in _one_line(err)
    assert not os.listdir(tmp_path)


def test_resume_takes_hydra_quoting_as_run_dir_does(tmp_path, monkeypatch, _no_training):
    """run_dir='my run (2)' needs Hydra's quotes and resume= took its value raw: one rule."""
    monkeypatch.chdir(tmp_path)
    rc, _, err = _main(["resume=my run (2)"])
    assert rc == 2 and "a value with spaces or ( ) [ ] = , characters is quoted for Hydra too: " \
                       "\"resume='my run (2)'\"" in _one_line(err)
    _run_dir(tmp_path / "my run (2)")
    rc, _, err = _main(["resume='my run (2)'"])  # read as the directory: its (missing) checkpoint
    assert rc == 2 and "no checkpoint in" in _one_line(err) and "my run (2)/checkpoints" in err
    rc, _, err = _main(["resume=null", "total_steps=10"])  # null: no resume, a new run's checks
    assert rc == 2 and "smaller than one batch" in err


# ---- 2. Procgen modes a game lacks; env failures inside the host callback ------------------


class _FakeProcgen:
    """``ProcgenGym3Env`` as far as procgen 0.10.7's constructor checks its arguments
    (procgen/env.py: an exploration level exists for some games only, and sets the levels)."""

    def __init__(self, num, env_name, distribution_mode="hard", rand_seed=None, num_threads=4, **levels):
        if distribution_mode == "exploration":
            assert env_name in ("coinrun", "caveflyer", "leaper", "jumper", "maze", "heist", "climber", "ninja"), \
                f"{env_name} does not support exploration mode"
            assert "num_levels" not in levels, "exploration mode overrides num_levels"
        self.num = num

    def observe(self):
        return (np.zeros(self.num, np.float32), {"rgb": np.zeros((self.num, 64, 64, 3), np.uint8)},
                np.zeros(self.num, bool))

    def act(self, actions) -> None:
        pass

    def close(self) -> None:
        pass


@pytest.fixture
def fake_procgen(monkeypatch):
    from overlap_jax.envs import procgen

    monkeypatch.setattr(procgen, "_env_class", lambda: _FakeProcgen)
    return procgen


@pytest.mark.parametrize("game,mode,modes", [
    ("bigfish", "memory", "easy, hard"),  # was: compiled, then procgen's fassert exited the process (1)
    ("starpilot", "exploration", "easy, hard, extreme"),  # was: a CpuCallback error after compiling
    ("coinrun", "extreme", "easy, hard, exploration"),
    ("miner", "exploration", "easy, hard, memory"),
])
def test_a_procgen_mode_the_game_lacks_is_refused_before_compiling(game, mode, modes, fake_procgen, tmp_path,
                                                                   _no_training):
    d = tmp_path / "run"
    rc, _, err = _main([f"env=procgen:{game}", f"env.distribution_mode={mode}", f"run_dir={d}"])
    assert rc == 2 and err == (f"overlap_jax: error: env.distribution_mode={mode}: procgen's {game} has no "
                               f"{mode} mode; its modes: {modes}\n")
    assert not d.exists()


def test_procgen_exploration_mode_sets_its_own_level(fake_procgen, tmp_path, _no_training):
    """Exploration mode is one level procgen picks: its envs get no num_levels / start_level
    (procgen asserts that: the mode failed in every game), and giving them is refused."""
    batch = fake_procgen.ProcgenBatch("coinrun", 2, 3, "exploration", 200, 0)
    assert batch.reset(np.arange(6)).shape == (6, 64, 64, 3)
    assert "num_levels" not in batch._kwargs and "start_level" not in batch._kwargs
    assert fake_procgen.ProcgenBatch("coinrun", 1, 2, "hard", 200, 5)._kwargs["start_level"] == 5
    rc, _, err = _main(["env=procgen:coinrun", "env.distribution_mode=exploration", "env.start_level=3",
                        f"run_dir={tmp_path / 'run'}"])
    assert rc == 2 and "exploration plays the one level procgen fixes for coinrun" in _one_line(err)


def test_the_procgen_modes_table_matches_the_installed_procgen():
    """Where procgen is installed: the games with an exploration level are procgen's own list
    (extreme / memory are checked in its C++, by an fassert that ends the process)."""
    from overlap_jax.envs import procgen

    try:
        procgen.require()
    except ValueError:
        pytest.skip("procgen is not installed here: python -m overlap_jax.install procgen")
    from procgen import env as procgen_env

    assert sorted(g for g, m in procgen.GAME_MODES.items() if "exploration" in m) == \
        sorted(procgen_env.EXPLORATION_LEVEL_SEEDS)
    assert set(procgen.GAMES) == set(procgen_env.ENV_NAMES)


class _Failing:
    """A ``HostBatch`` whose ``fail`` call raises, as an env's own error would."""

    def __init__(self, n: int, fail: str = "reset"):
        self.n, self.fail = n, fail

    def reset(self, seeds):
        if self.fail == "reset":
            raise AssertionError("starpilot does not support exploration mode")
        return np.zeros((self.n, 4), np.float32)

    def step(self, actions):
        raise RuntimeError("the simulator exploded\nsecond line")

    def close(self) -> None:
        pass


def _failing(n: int) -> _Failing:  # picklable for a spawned worker
    return _Failing(n, "step")


def test_an_env_error_inside_the_host_callback_is_recorded_with_its_cause():
    """What reaches the training loop is JAX's "CpuCallback error"; the recorded failure says
    what the envs raised, in one phrase (``take_failure``, as for a dead worker)."""
    from overlap_jax.envs import host
    from overlap_jax.envs.base import EnvSpec

    spec = EnvSpec("fake", 4, True, 2, 10)
    env = host.HostVecEnv(spec, 2, lambda rows, n, limit: _Failing(rows * n), "fake")
    host.take_failure()
    with pytest.raises(AssertionError):
        env._host_reset(np.zeros((1, 2), np.uint32), np.zeros(1, np.int32))
    assert host.take_failure() == ("the envs failed in reset: AssertionError (starpilot does not support "
                                   "exploration mode)")
    pool = host.ProcessBatch(_failing, 2, 1)  # a worker's error: answered, not printed by the worker
    try:
        with pytest.raises(host.EnvFailed, match=r"^env worker 1 of 1: RuntimeError \(the simulator exploded\)$"):
            pool.step(np.zeros(2, np.int32))
        assert pool._procs[0].is_alive()
    finally:
        pool.close()
    host.close_all()


def test_an_env_error_while_training_is_one_line_with_its_cause(tmp_path, monkeypatch):
    """An env that raises inside the callback, after the first checkpoint: exit 1 with the
    cause in the one stderr line (was: "unexpected JaxRuntimeError: INTERNAL: CpuCallback
    error", the cause only in error.log), the lock released, the traceback in error.log, the
    run's metrics and checkpoint kept. (A small LunarLander program: ~5 s on 2 cores.)"""
    from overlap_jax.envs import gymnasium as gym_source

    from conftest import TINY_NET

    step, calls = gym_source.GymnasiumBatch.step, []

    def step_then_fail(self, actions):
        calls.append(1)
        if len(calls) > 40:  # after the first chunk (2 updates x 16 steps) and its checkpoint
            raise RuntimeError("the simulator exploded\nsecond line")
        return step(self, actions)

    monkeypatch.setattr(gym_source.GymnasiumBatch, "step", step_then_fail)
    d = tmp_path / "run"
    rc, _, err = _main(["env=lunar_lander", "num_envs=2", "num_steps=16", "epochs=1", "minibatches=1",
                        "total_steps=256", "seeds=1", "updates_per_chunk=2", "checkpoint_every=2", "eval_every=0",
                        "progress=false", *TINY_NET, f"run_dir={d}"])
    assert rc == 1 and err == (
        "overlap_jax: error: the envs failed in step: RuntimeError (the simulator exploded) while training "
        f"lunar_lander; checkpoint 2 is intact; resume with: python -m overlap_jax.train resume={d}; "
        f"full traceback in {d}/error.log\n")
    assert not (d / runs.LOCK_FILE).exists() and not runs._HELD
    assert "the simulator exploded" in (d / "error.log").read_text()
    assert checkpoint.updates(str(d)) == [2] and len(runs.read_metrics(str(d))) == 2


# ---- 4. runs that cannot fit ------------------------------------------------------------------


def test_a_batch_beyond_the_programs_int32_indices_is_refused(tmp_path, _no_training):
    """num_envs=100000000: the planner said "trying anyway", then "unexpected OverflowError:
    Python integer 3200000000 out of bounds for int32" while tracing."""
    rc, _, err = _main(["num_envs=100000000", "total_steps=4000000000", f"runs_root={tmp_path}"])
    assert rc == 2 and err == ("overlap_jax: error: num_envs*num_steps=100000000*32=3,200,000,000 steps per "
                               "batch is more than the compiled program's int32 indices reach (2,147,483,647); "
                               "lower num_envs or num_steps\n")
    rc, _, err = _main(["num_envs=1", "num_steps=1", "minibatches=1", "total_steps=3000000000",
                        f"runs_root={tmp_path}"])
    assert rc == 2 and "3,000,000,000 updates of 1 steps, more than the program's int32 update counter" in err
    assert not os.listdir(tmp_path)


def test_a_row_that_cannot_fit_is_refused_before_compiling(tmp_path):
    """num_envs=2000000, one row: estimated 94,490 MiB against an 18,708 MiB budget, it
    compiled (87,814 MiB) and failed with RESOURCE_EXHAUSTED; now refused with both numbers
    before the compile (here: a budget smaller than one tiny row)."""
    d = tmp_path / "run"
    rc, out, err = _main(TINY + ["memory_limit_mb=0.01", f"run_dir={d}"])
    assert rc == 2 and "compiling" not in out and "trying anyway" not in out
    assert "overlap_jax: error: one row needs ~" in _one_line(err)
    assert "MiB per device (estimated from shapes) but the budget is 0 MiB per device (memory_limit_mb), " \
           "and a row cannot be split: lower num_envs, num_steps or the network sizes" in err
    assert not os.path.exists(d) or os.listdir(d) == []


def test_a_compiled_row_over_the_budget_is_refused_before_it_runs():
    """The estimate can be short (the CPU's conv as patches, MJX's contact buffers): the
    compiled figure of a one-row-per-device chunk over the budget is refused too."""
    from overlap_jax.run import memory

    fits = memory.plan(1, 100 * 2**20, 200 * 2**20, 1, "memory_limit_mb")
    memory.check_fits(fits, 1, used=150 * 2**20)
    with pytest.raises(config.ConfigError, match=r"^one row needs ~300 MiB per device \(measured on the "
                       r"compiled program\) but the budget is 200 MiB per device \(memory_limit_mb\)"):
        memory.check_fits(fits, 1, used=300 * 2**20)
    two = memory.plan(2, 100 * 2**20, 250 * 2**20, 1, "memory_limit_mb")  # 2 rows per device: replanned instead
    memory.check_fits(two, 1, used=300 * 2**20)


def test_an_estimate_far_too_long_is_replanned_to_fewer_spans():
    """DM Control's humanoid_walk on an H100 (2026-12-24): 18 rows estimated at 10,012 MiB each
    against a 48,648 MiB budget made 5 spans of 4 rows, whose compiled program used 10,821 MiB
    (2,705 a row): with 10% on top 16 rows fit, so 2 spans of 9. An estimate within ``LONG``
    of the compiled figure stands, a single span is never regrown, and a regrown plan
    (``grow=False``) only shrinks."""
    from overlap_jax.run import memory

    mib = 2**20
    p = memory.plan(18, 10_012 * mib, 48_648 * mib, 1, "gpu memory_stats")
    assert (p.n_spans, p.rows_per_span) == (5, 4)
    new = memory.replan(p, 18, 1, used=10_821 * mib)
    assert (new.n_spans, new.rows_per_span, new.spans) == (2, 9, [(0, 9), (9, 18)])
    assert new.per_row_bytes == math.ceil(1.1 * 10_821 * mib / 4) and new.basis.startswith("measured")
    assert memory.replan(p, 18, 1, used=int(4 * 10_012 * mib / 1.9)) is None  # within 2x: stands
    assert memory.replan(p, 18, 1, used=10_821 * mib, grow=False) is None
    assert memory.replan(memory.plan(4, 100 * mib, 1000 * mib, 1), 4, 1, used=10 * mib) is None
    shrink = memory.replan(new, 18, 1, used=60_000 * mib, grow=False)  # the larger span did not fit
    assert shrink.rows_per_span < 9


# ---- 5. the small ones -------------------------------------------------------------------------


def test_evaluate_refuses_a_render_it_cannot_do_before_evaluating(tmp_path, capsys):
    """evaluate RUN render=true on Breakout-MinAtar evaluated, then exited 2 "rendering is not
    implemented" without writing its eval json: refused first (here before the checkpoint is
    even looked for: the directory has none)."""
    from overlap_jax.tools import evaluate

    d = _run_dir(tmp_path / "breakout", "env=gymnax:Breakout-MinAtar")
    assert evaluate.main([d, "render=true"]) == 2
    err = capsys.readouterr().err
    assert err == ("overlap_jax: error: render=true: rendering is not implemented for env=gymnax:Breakout-MinAtar "
                   "(gymnax envs drawn: cartpole, mountain_car_continuous, frozen_lake, memory_chain); evaluate without render\n")
    d = _run_dir(tmp_path / "cartpole")
    assert evaluate.main([d, "render=true", "render_seed=2"]) == 2
    assert "render_seed=2 is not a seed row of this run (rows 0..1)" in _one_line(capsys.readouterr().err)


def test_a_failed_render_keeps_the_evaluation(cartpole_run, tmp_path, monkeypatch, capsys):
    import shutil

    from overlap_jax.tools import evaluate

    d = str(tmp_path / "run")
    shutil.copytree(cartpole_run[0], d)

    def no_gl(*a, **k):
        raise config.ConfigError("MuJoCo rendering failed (no GL)")

    monkeypatch.setattr(evaluate, "render", no_gl)
    assert evaluate.main([d, "episodes=1", "render=true"], log=lambda *_: None) == 2
    assert "rendering failed" in _one_line(capsys.readouterr().err)
    assert os.path.isfile(os.path.join(d, "eval_32.json"))  # the evaluation's result stays


@pytest.mark.parametrize("name", ["my run (3)", "it's here", "plain-dir"])
def test_resume_hints_paste_into_a_shell(name, tmp_path):
    """The interrupt hint printed "resume=my run (3)", a shell syntax error when pasted."""
    import shlex

    d = str(tmp_path / name)
    cmd = runs.resume_command(d)
    words = shlex.split(cmd)
    assert words[:3] == ["python", "-m", "overlap_jax.train"] and len(words) == 4
    assert overrides_lib.override_value(words[3]) == d  # what the shell passes, Hydra's rules read back
    if name == "my run (3)":
        assert cmd.endswith(f"\"resume='{d}'\"")
    stop = hostloop.StopRequest()
    stop.signal = "SIGTERM"
    with pytest.raises(runs.Interrupted, match="resume with: " + re.escape(cmd) + "$"):
        stop.check("while compiling", d, resume=True)


def test_a_missing_metrics_csv_on_resume_is_one_warning_and_recorded(cartpole_run, tmp_path):
    """metrics.csv deleted before a resume: exit 0, no notice, the new file began at update 25;
    now one warning line per missing CSV, and summary.json's csv_gaps records the gap."""
    import shutil

    from overlap_jax.run import resume

    d = str(tmp_path / "run")
    shutil.copytree(cartpole_run[0], d)
    for gone in ("summary.json", "metrics.csv", "eval.csv"):
        os.remove(os.path.join(d, gone))
    shutil.rmtree(os.path.join(d, "checkpoints", "32"))  # unfinished: latest checkpoint 24
    lines: list[str] = []
    summary = train.run(resume.resume_config(d), d, log=lines.append, resume=True)
    warned = [ln for ln in lines if "warning" in ln]
    assert warned == [f"overlap_jax: warning: {d}/{f} is missing (deleted?): its lines up to checkpoint 24 are "
                      "lost; the resumed run writes the later ones (summary.json's csv_gaps records the gap)"
                      for f in ("metrics.csv", "eval.csv")]
    assert summary["csv_gaps"] == {"metrics.csv": 24, "eval.csv": 24}
    assert runs.read_summary(d)["csv_gaps"] == {"metrics.csv": 24, "eval.csv": 24}
    assert runs.read_metrics(d)["update"].min() == 25
    # the report marks the gap where it lists the run
    from overlap_jax.tools import report

    md = open(report.write_report([d], str(tmp_path / "rep"), reps=10, log=lambda *_: None)).read()
    row = next(ln for ln in md.splitlines() if ln.startswith(f"| `{d}`"))
    assert "eval.csv lacks updates 1-24 (missing when resumed); metrics.csv lacks updates 1-24" in row


def test_a_second_ctrl_c_while_compiling_leaves_no_run_dir(tmp_path, monkeypatch):
    """A second Ctrl-C during compile: exit 130 and a directory with config.yaml but no
    summary.json, not marked interrupted; now nothing is left, and the line says so."""
    def second_ctrl_c(self, record, resume):
        raise KeyboardInterrupt

    monkeypatch.setattr(hostloop.Job, "compile", second_ctrl_c)
    d = tmp_path / "run"
    rc, _, err = _main(TINY + [f"run_dir={d}"])
    assert rc == 130 and err == "overlap_jax: stopped by SIGINT at once, before training started: nothing was trained\n"
    assert not d.exists()
    d.mkdir()  # a directory the user made: kept, as it was
    rc, _, err = _main(TINY + [f"run_dir={d}"])
    assert rc == 130 and os.listdir(d) == []


def test_a_second_ctrl_c_while_training_marks_the_run_interrupted(cartpole_run, tmp_path, monkeypatch):
    """After training started, a second Ctrl-C leaves summary.json marked interrupted where the
    run stands (its checkpoint named), and the run resumes to the end."""
    from overlap_jax.run import program

    from conftest import CARTPOLE_TINY

    chunk, calls = program.Program.chunk, []

    def ctrl_c_at_the_third(self, *a):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return chunk(self, *a)

    monkeypatch.setattr(program.Program, "chunk", ctrl_c_at_the_third)
    d = str(tmp_path / "run")
    rc, _, err = _main(CARTPOLE_TINY + [f"run_dir={d}"])
    assert rc == 130 and err == f"overlap_jax: stopped by SIGINT at once; what was written is in {d}\n"
    s = runs.read_summary(d)
    assert s["interrupted"] is True and s["updates_done"] == 8 and s["checkpoint"] == 8
    assert 0 < s["env_steps_per_sec"] < 1e9 and not runs.finished(d)
    monkeypatch.setattr(program.Program, "chunk", chunk)
    rc, _, err = _main([f"resume={d}"])
    assert rc == 0 and runs.finished(d), err


def test_a_run_killed_in_its_first_checkpoint_says_what_can_be_done(tmp_path):
    """After a SIGKILL during the first checkpoint write, a new run was refused with "resume it
    with resume=ck" while the resume said "no checkpoint"."""
    d = _run_dir(tmp_path / "ck")
    (tmp_path / "ck" / "metrics.csv").write_text("row,seed,update,env_steps,x\n0,0,1,64,1.0\n")
    os.makedirs(tmp_path / "ck" / "checkpoints" / "8.orbax-checkpoint-tmp-1700000000")
    before = _files(d)
    rc, _, err = _main(TINY + [f"run_dir={d}"])
    assert rc == 2 and "resume it with" not in err and "with no checkpoint to resume from" in _one_line(err)
    assert "pass overwrite=true to train there again" in err
    rc, _, err = _main([f"resume={d}"])
    assert rc == 2 and err == (f"overlap_jax: error: no checkpoint in {d}/checkpoints: the run stopped before its "
                               "first checkpoint was complete, so there is nothing to resume; train it again with: "
                               f"python -m overlap_jax.train run_dir={d} overwrite=true (and its other options)\n")
    assert _files(d) == before


@pytest.mark.parametrize("pool,ok", [(64, False), (32, False), (16, True), (8, True)])
def test_a_frame_pool_that_leaves_the_impala_torso_nothing_is_refused(pool, ok, fake_procgen):
    """network.torso=impala network.frame_pool=64 on 64x64 frames (1x1: its 3x3 convs see one
    pixel in padding) was accepted (a null torso picks the small CNN there, refused already)."""
    overrides = ["env=procgen:coinrun", "network.torso=impala", f"network.frame_pool={pool}"]
    if ok:
        assert config.load(overrides).static.frame_pool == pool
        return
    side = 64 // pool
    with pytest.raises(config.ConfigError, match=f"^network.torso=impala needs frames of at least 3x3 .its 3x3 "
                       f"convs.; procgen:coinrun's are {side}x{side} after network.frame_pool={pool}: use a "
                       "smaller network.frame_pool$"):
        config.load(overrides)


def test_an_unknown_key_in_a_runs_config_is_refused_on_resume(tmp_path, capsys):
    """A key added by hand to config.yaml was accepted (and ignored) on resume; refused as a
    hand-edited value is, by evaluate too."""
    from overlap_jax.tools import evaluate

    d = _run_dir(tmp_path / "run")
    with open(os.path.join(d, "config.yaml"), "a") as f:
        f.write("learning_rat: 0.1\n")
    rc, _, err = _main([f"resume={d}"])
    assert rc == 2 and err == (f"overlap_jax: error: {d}/config.yaml has the unknown key 'learning_rat' (did you "
                               "mean lr?), which no run writes (added by hand?); a resume continues the run as it "
                               "was: remove it, or train a new run_dir with the option you meant\n")
    assert evaluate.main([d]) == 2 and "unknown key 'learning_rat'" in capsys.readouterr().err
