"""Faults, round four (issue 47): a run inside another run's folders, Procgen modes a game lacks
and env failures inside the host callback, runs that cannot fit, and the small ones. Each case
ends in one line on stderr with the right exit code and loses nothing; none of these tests
compiles a training program (a case that would train before its fix fails at once instead:
``_no_training``)."""

from __future__ import annotations

import contextlib
import io
import os

import pytest

from overlap_jax import checkpoint, config, hostloop, runs, train

# test_errors.py's layout (one compiled program, should a case reach it)
TINY = ["env=cartpole", "total_steps=2048", "num_envs=4", "num_steps=16", "seeds=2",
        "updates_per_chunk=4", "checkpoint_every=8", "eval_every=8", "eval_episodes=2",
        "progress=false"]


def _main(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = train.main(list(argv))
    return rc, out.getvalue(), err.getvalue()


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
