"""Checkpoints, exact resume, SIGTERM, the NaN/Inf guard, determinism and bad input.

One tiny CartPole configuration (conftest.CARTPOLE_TINY: 32 updates, 4 per chunk) is compiled
once per process and shared by every run here (``program.build`` caches it); the reference run
is the session's ``cartpole_run``. The SIGTERM test runs it in a subprocess, which doubles as a
cross-process determinism check (it loads the program from the session's compilation cache).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
import yaml

from overlap_jax.run import checkpoint, config, hostloop, program, resume, runs, train
from overlap_jax.core.trainer import METRIC_NAMES

from conftest import CARTPOLE_TINY as TINY, TINY_NET
from helpers import assert_frames_match
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _run(run_dir, *extra, **kw):
    cfg = config.load(TINY + [f"run_dir={run_dir}", *extra])
    return train.run(cfg, runs.prepare(cfg), log=lambda *_: None, **kw)


def _read(path) -> str:
    with open(path) as f:
        return f.read()


def _rows_upto(csv_text: str, update: int) -> str:
    lines = csv_text.splitlines(keepends=True)
    return "".join([lines[0]] + [ln for ln in lines[1:] if int(ln.split(",")[2]) <= update])


def _assert_same_tree(a, b) -> None:
    """Bit-identical pytrees: for states of the same compiled program on the same inputs (and
    checkpoint round trips); two different programs are compared with helpers.py instead."""
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.fixture(scope="module")
def full(cartpole_run):
    """The uninterrupted reference run (the session's, shared with other test files: read-only)."""
    return cartpole_run


def _copy(full, tmp_path) -> str:
    d = str(tmp_path / "copy")
    shutil.copytree(full[0], d)
    return d


def _unfinished(full, tmp_path) -> str:
    """A copy without summary.json, as if the run crashed before its end: a resume reads its
    checkpoint (a finished run's is left alone)."""
    d = _copy(full, tmp_path)
    os.remove(os.path.join(d, "summary.json"))
    return d


# ---- schedule, contents, retention ---------------------------------------------------------


def test_checkpoint_schedule():
    assert hostloop.checkpoint_updates(32, 4, 8) == [8, 16, 24, 32]
    assert hostloop.checkpoint_updates(30, 3, 7) == [9, 15, 21, 30]  # first chunk end past each multiple
    assert hostloop.checkpoint_updates(32, 4, None) == [4, 8, 12, 16, 20, 24, 28, 32]  # ~10% of the run
    assert hostloop.checkpoint_updates(100, 50, 1) == [50, 100]


def test_checkpoints_hold_the_full_state(full):
    d, summary = full
    assert checkpoint.updates(d) == [16, 24, 32]  # every 8 updates, newest keep_checkpoints=3 kept
    cfg = config.load(TINY + [f"run_dir={d}"])
    abstract = jax.eval_shape(lambda: summary["_state"])
    state, meta = checkpoint.restore(d, cfg, abstract)
    _assert_same_tree(state, summary["_state"])  # params, opt state, normaliser, env, keys, ...
    assert (meta["update"], meta["env"], meta["algo"], meta["rows"]) == (32, "cartpole", "bppo", 2)
    assert meta["static"]["policy_hidden"] == [8]
    assert len(meta["host"]["returns"][0]) == 32
    s = runs.read_summary(d)
    assert s["checkpoint"] == 32 and not s["interrupted"] and s["failed"] == []


# ---- exact resume and determinism ----------------------------------------------------------


def test_resume_after_crash_is_exact(full, tmp_path):
    """Stop at update 12, lose checkpoint 12 (as if the process died after writing the metrics of
    updates 9-12), resume from 8: the metrics rows after 8 are dropped and recomputed, and the run
    ends bit-identical to the uninterrupted one (params, metrics.csv, eval.csv, summary). Exact by
    construction: the resumed run calls the same compiled executables (program.build caches
    them) on the checkpointed state, which round-trips bit for bit."""
    d_full, s_full = full
    d = str(tmp_path / "run")
    s_part = _run(d, stop_after=12)
    assert s_part["interrupted"] and s_part["updates_done"] == 12
    assert checkpoint.updates(d) == [8, 12]
    assert _read(f"{d}/metrics.csv") == _rows_upto(_read(f"{d_full}/metrics.csv"), 12)
    shutil.rmtree(os.path.join(checkpoint.directory(d), "12"))
    assert train.main([f"resume={d}"]) == 0
    for f in ("metrics.csv", "eval.csv"):
        assert _read(f"{d}/{f}") == _read(f"{d_full}/{f}"), f
    cfg = resume.resume_config(d)
    state, _ = checkpoint.restore(d, cfg, jax.eval_shape(lambda: s_full["_state"]))
    _assert_same_tree(state, s_full["_state"])
    s = runs.read_summary(d)
    for k in ("final_return", "final_eval_return_det", "final_eval_return_stoch"):
        assert s[k] == s_full[k], k
    assert s["resumed_from"] == 8 and not s["interrupted"]


def test_same_seed_twice_identical_metrics(full, tmp_path):
    """The same compiled program run twice on the same inputs: bit-exact by construction."""
    d = str(tmp_path / "again")
    _run(d)
    assert _read(f"{d}/metrics.csv") == _read(f"{full[0]}/metrics.csv")
    assert _read(f"{d}/eval.csv") == _read(f"{full[0]}/eval.csv")


@pytest.mark.slow
def test_sigterm_checkpoints_and_exits_0(full, tmp_path):
    """A real process gets SIGTERM while it compiles: it finishes the chunk, checkpoints, writes
    an interrupted summary, prints the resume command and exits 0. Its rows equal the in-process
    run's (same seed, another process); resuming it reproduces the uninterrupted run. Exact: the
    other process runs the same program on the same inputs, compiled to the same executable (XLA
    compiles deterministically; with the test session's compilation cache it loads it)."""
    d = str(tmp_path / "run")
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-u", "-m", "overlap_jax.train", *TINY, f"run_dir={d}"],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=ROOT)
    out = []
    for line in p.stdout:
        out.append(line)
        if line.startswith("run directory:"):
            p.send_signal(signal.SIGTERM)
            break
    out += p.stdout.readlines()
    assert p.wait(timeout=600) == 0, "".join(out)
    text = "".join(out)
    assert f"resume with: python -m overlap_jax.train resume={d}" in text
    s = runs.read_summary(d)
    assert s["interrupted"] and s["updates_done"] < 32
    assert checkpoint.latest(d) == s["updates_done"] == s["checkpoint"]
    assert _read(f"{d}/metrics.csv") == _rows_upto(_read(f"{full[0]}/metrics.csv"), s["updates_done"])
    assert train.main([f"resume={d}"]) == 0
    assert _read(f"{d}/metrics.csv") == _read(f"{full[0]}/metrics.csv")


# ---- NaN / Inf guard -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def guarded():
    """Eight seeds through the CLI's own 8-row programs (program.build: the ones test_sweep's
    grid and the NaN sweep below run, so compiled once): 4 good updates, then 4 updates where seed
    1 alone has lr=1e30 (per-row Hyper), against the same 4 updates with every lr good."""
    from overlap_jax.run import devices, rows as rows_lib

    cfg = config.load(TINY + ["seeds=8"])
    mesh = devices.row_mesh()
    prog = program.build(cfg.static, 4, mesh)
    keys, good = rows_lib.row_inputs(cfg, rows_lib.local_rows(cfg))
    bad = good.replace(lr=good.lr.at[1].set(1e30))
    keys, good, bad = (devices.place(x, mesh) for x in (keys, good, bad))
    compiled = prog.compiled(keys, good, log=lambda *_: None)
    copy = lambda t: jax.tree.map(jnp.copy, t)  # noqa: E731  (the chunk program donates its state)
    state4, _ = prog.chunk(compiled, compiled[0](keys, good), good, 0)
    ok_state, ok_m = prog.chunk(compiled, copy(state4), good, 1)
    bad_state, bad_m = prog.chunk(compiled, copy(state4), bad, 1)
    return state4, ok_state, ok_m, bad_state, bad_m


def test_nonfinite_seed_frozen_others_bit_identical(guarded):
    """Exact by construction: ``ok`` and ``bad`` are the same compiled chunk program, and seeds 0
    and 2-7 get the same inputs in both calls (no operation mixes rows)."""
    state4, ok_state, ok_m, bad_state, bad_m = guarded
    nf = np.asarray(bad_m["nonfinite"])
    assert nf[1, 0] != 0 and nf[1, 1] != 0 and nf[1, 0] & 4  # flagged at update 5: params blew up
    others = [0, 2, 3, 4, 5, 6, 7]
    assert not nf[others].any() and not np.asarray(ok_m["nonfinite"]).any()
    pick = lambda t, i: jax.tree.map(lambda x: x[i], t)  # noqa: E731
    _assert_same_tree(pick(bad_state, 1), pick(state4, 1))  # frozen at its last good state
    assert int(bad_state.update[1]) == 4
    for i in others:
        _assert_same_tree(pick(bad_state, i), pick(ok_state, i))
        for k in bad_m:
            np.testing.assert_array_equal(np.asarray(bad_m[k][i]), np.asarray(ok_m[k][i]), err_msg=k)


def test_report_nonfinite_once_per_seed():
    failures, lines = {}, []
    nf = np.array([[0, 0, 0], [0, 4, 4], [3, 3, 3]])
    hostloop.report_nonfinite(nf, 10, [5, 6, 7], failures, lines.append)
    hostloop.report_nonfinite(nf, 13, [5, 6, 7], failures, lines.append)
    assert failures == {"1": {"row": 1, "seed": 6, "update": 12, "quantity": ["parameters"]},
                        "2": {"row": 2, "seed": 7, "update": 11, "quantity": ["loss", "gradient"]}}
    assert len(lines) == 2 and "seed 6: non-finite parameters at update 12" in lines[0]


def test_nonfinite_run_keeps_finite_checkpoint(tmp_path):
    """An absurd lr makes every seed fail at update 1: they are reported in summary.json, the
    checkpoints hold the finite initial state, and the run still completes."""
    d = str(tmp_path / "nan")
    s = _run(d, "lr=1e30")
    assert [(f["seed"], f["update"]) for f in s["failed"]] == [(0, 1), (1, 1)]
    df = runs.read_metrics(d)
    assert (df["nonfinite"] > 0).all()
    cfg = config.load(TINY + [f"run_dir={d}", "lr=1e30"])
    state, _ = checkpoint.restore(d, cfg, jax.eval_shape(lambda: s["_state"]))
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(state.params))
    assert np.asarray(state.update).tolist() == [0, 0]


# ---- bad input -----------------------------------------------------------------------------


def _main_err(argv, capsys) -> tuple[int, str]:
    rc = train.main(argv)
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("overlap_jax: error:")
    return rc, err


def test_resume_missing_run_dir_config_or_checkpoint(tmp_path, capsys):
    rc, err = _main_err([f"resume={tmp_path / 'nope'}"], capsys)
    assert rc == 2 and "does not exist" in err
    (tmp_path / "empty").mkdir()
    rc, err = _main_err([f"resume={tmp_path / 'empty'}"], capsys)
    assert rc == 2 and "config.yaml is missing" in err
    cfg = config.load(TINY + [f"run_dir={tmp_path / 'nockpt'}"])
    runs.write_config(runs.prepare(cfg), cfg)
    rc, err = _main_err([f"resume={tmp_path / 'nockpt'}"], capsys)
    assert rc == 2 and "no checkpoint in" in err
    rc, err = _main_err([f"resume={tmp_path / 'nockpt'}", "lr=0.1"], capsys)
    assert rc == 2 and "only progress" in err


def test_corrupt_checkpoint_data_and_metadata(full, tmp_path, capsys):
    d = _unfinished(full, tmp_path)
    before = _read(f"{d}/metrics.csv")
    state_dir = os.path.join(checkpoint.directory(d), "32", "state")
    files = [os.path.join(r, f) for r, _, fs in os.walk(state_dir) for f in fs]
    biggest = max(files, key=os.path.getsize)
    with open(biggest, "r+b") as f:  # garble bytes in the middle of the array data
        f.seek(os.path.getsize(biggest) // 2)
        f.write(b"\xff" * 16)
    rc, err = _main_err([f"resume={d}"], capsys)
    assert rc == 2 and "checkpoint" in err and "32" in err and "corrupt" in err
    assert _read(f"{d}/metrics.csv") == before  # nothing truncated
    meta = os.path.join(checkpoint.directory(d), "32", "meta", "metadata")
    with open(meta, "r+") as f:
        f.truncate(os.path.getsize(meta) // 2)
    rc, err = _main_err([f"resume={d}"], capsys)
    assert rc == 2 and "corrupt" in err and "metadata" in err
    assert checkpoint.updates(d) == [16, 24, 32]  # nothing deleted


@pytest.mark.parametrize("key,old,new", [
    ("algo", "algo: bppo", "algo: ppo"),
    ("env", "name: cartpole", "name: frozen_lake"),
    ("policy_hidden", "policy_hidden:\n  - 8\n", "policy_hidden:\n  - 16\n"),
])
def test_checkpoint_from_another_program(full, tmp_path, capsys, key, old, new):
    d = _unfinished(full, tmp_path)
    text = _read(f"{d}/config.yaml")
    assert old in text
    with open(f"{d}/config.yaml", "w") as f:
        f.write(text.replace(old, new))
    rc, err = _main_err([f"resume={d}"], capsys)
    assert rc == 2 and f"written for {key}=" in err


def test_checkpoint_shapes_checked_beyond_metadata(full):
    """Even with matching metadata, a train state of another shape is refused."""
    d, summary = full
    cfg = config.load(TINY + [f"run_dir={d}"])
    abstract = jax.eval_shape(lambda: summary["_state"])
    wrong = abstract.replace(params=jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(x.shape[:-1] + (x.shape[-1] + 1,), x.dtype), abstract.params))
    with pytest.raises(config.ConfigError, match="checkpoint .*32"):
        checkpoint.restore(d, cfg, wrong)


def test_zero_size_arrays_round_trip(full, tmp_path):
    """Brax pipeline states hold zero-size arrays (``act`` of a model without activations, e.g.
    inverted_pendulum), which orbax alone refuses to save: they round-trip, digest included."""
    d, summary = full
    cfg = config.load(TINY + [f"run_dir={d}"])
    rows = summary["_state"].update.shape[0]
    empty = {"act": np.zeros((rows, 4, 0), np.float32), "ids": np.zeros((rows, 0), np.int32)}
    state = summary["_state"].replace(env_state=(summary["_state"].env_state, empty))
    out = str(tmp_path / "run")
    checkpoint.save(out, state, cfg, 32)
    back, meta = checkpoint.restore(out, cfg, jax.eval_shape(lambda: state))
    _assert_same_tree(back, state)
    assert back.env_state[1]["act"].shape == (rows, 4, 0) and back.env_state[1]["ids"].dtype == np.int32
    assert meta["digest"] == checkpoint.digest(state)


def test_unfinished_write_is_not_a_checkpoint(full, tmp_path):
    """orbax writes into <update>.orbax-checkpoint-tmp-* and renames when complete: such a
    directory is never loaded, and the next save removes it."""
    d = _copy(full, tmp_path)
    ck = checkpoint.directory(d)
    shutil.copytree(os.path.join(ck, "32"), os.path.join(ck, "40.orbax-checkpoint-tmp-1234"))
    assert checkpoint.latest(d) == 32
    cfg = config.load(TINY + [f"run_dir={d}"])
    state, meta = checkpoint.restore(d, cfg, jax.eval_shape(lambda: full[1]["_state"]))
    assert meta["update"] == 32
    checkpoint.save(d, state, cfg, 36, keep=5)
    assert sorted(os.listdir(ck)) == ["16", "24", "32", "36"]


class _FullDisk:
    """A file whose write stores half the text and then fails like a full disk."""

    def __init__(self, f):
        self.f = f

    def write(self, text):
        self.f.write(text[: len(text) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __getattr__(self, name):
        return getattr(self.f, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.f.close()


def test_disk_full_while_writing_metrics(full, tmp_path, capsys, monkeypatch):
    d = str(tmp_path / "run")
    calls = {"n": 0}
    real_open = open

    def fake_open(path, mode="r", *a, **kw):
        f = real_open(path, mode, *a, **kw)
        if str(path).endswith("metrics.csv") and "a" in mode:
            calls["n"] += 1
            if calls["n"] == 3:  # the third chunk (updates 9-12)
                return _FullDisk(f)
        return f

    monkeypatch.setattr(runs, "open", fake_open, raising=False)
    rc, err = _main_err(TINY + [f"run_dir={d}"], capsys)
    monkeypatch.undo()
    assert rc == 1 and "No space left on device" in err and "metrics.csv" in err
    assert f"resume with: python -m overlap_jax.train resume={d}" in err
    assert _read(f"{d}/metrics.csv") == _rows_upto(_read(f"{full[0]}/metrics.csv"), 8)  # no partial row
    assert checkpoint.latest(d) == 8
    assert train.main([f"resume={d}"]) == 0  # the same compiled program: exact by construction
    assert _read(f"{d}/metrics.csv") == _read(f"{full[0]}/metrics.csv")


def test_disk_full_while_writing_a_checkpoint(full, tmp_path, capsys, monkeypatch):
    from orbax.checkpoint._src.handlers import json_checkpoint_handler as jch

    d = str(tmp_path / "run")
    real = jch.JsonCheckpointHandler._save_fn
    calls = {"n": 0}

    async def failing(self, *a, **kw):
        calls["n"] += 1
        if calls["n"] == 2:  # the checkpoint at update 16
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return await real(self, *a, **kw)

    monkeypatch.setattr(jch.JsonCheckpointHandler, "_save_fn", failing)
    rc, err = _main_err(TINY + [f"run_dir={d}"], capsys)
    monkeypatch.undo()
    assert rc == 1 and "could not write checkpoint" in err and "checkpoint 8 is intact" in err
    assert sorted(os.listdir(checkpoint.directory(d))) == ["8"]  # no half-written directory
    assert _read(f"{d}/metrics.csv") == _rows_upto(_read(f"{full[0]}/metrics.csv"), 16)
    assert train.main([f"resume={d}"]) == 0  # the same compiled program: exact by construction
    assert _read(f"{d}/metrics.csv") == _read(f"{full[0]}/metrics.csv")


def test_existing_run_dir_and_overwrite(full, tmp_path, capsys):
    d = _copy(full, tmp_path)
    (tmp_path / "copy" / "notes.txt").write_text("mine")
    before = {f: _read(f"{d}/{f}") for f in ("metrics.csv", "summary.json", "config.yaml")}
    rc, err = _main_err(TINY + [f"run_dir={d}"], capsys)
    assert rc == 2 and "already exists" in err and "overwrite=true" in err
    rc, err = _main_err(TINY + [f"run_dir={d}", "overwrite=true", "lr=-1"], capsys)
    assert rc == 2 and "lr must be > 0" in err
    assert {f: _read(f"{d}/{f}") for f in before} == before and checkpoint.updates(d) == [16, 24, 32]
    cfg = config.load(TINY + [f"run_dir={d}", "overwrite=true"])
    assert runs.prepare(cfg) == d
    assert sorted(os.listdir(d)) == [".lock", "notes.txt"]  # only what a run writes was removed;
    runs.unlock_run_dir(d)  # prepare holds the run directory's lock until the run ends
    assert os.listdir(d) == ["notes.txt"]
    other = tmp_path / "not_a_run"
    other.mkdir()
    (other / "data.bin").write_text("x")
    rc, err = _main_err(TINY + [f"run_dir={other}", "overwrite=true"], capsys)
    assert rc == 2 and "not an overlap_jax run directory" in err and (other / "data.bin").exists()


# ---- python -m overlap_jax.evaluate ----------------------------------------------------------


def test_evaluate_and_render_cartpole(full, tmp_path, capsys):
    from PIL import Image

    from overlap_jax.tools import evaluate

    d = _copy(full, tmp_path)
    lines = []
    assert evaluate.main([d, "episodes=3", "render=true", "render_seed=1"], log=lines.append) == 0
    out = json.loads(_read(f"{d}/eval_32.json"))
    assert out["checkpoint"] == 32 and out["seeds"] == [0, 1]
    rd, ld = np.array(out["return_det"]), np.array(out["length_det"])
    assert rd.shape == (2, 3) and np.array(out["return_stoch"]).shape == (2, 3)
    np.testing.assert_array_equal(rd, ld)  # CartPole pays 1 per step
    np.testing.assert_allclose(out["return_det_mean"], rd.mean(axis=1))
    assert any(ln.startswith("     1 |") for ln in lines)  # one table row per seed
    r = out["render"]
    assert r["path"] == f"{d}/render_32_seed1.gif"
    with Image.open(r["path"]) as gif:
        assert gif.n_frames == r["frames"] == r["return"] + 1  # initial frame + one per step
    # the same request again gives the same numbers (deterministic given key)
    assert evaluate.main([d, "episodes=3"], log=lambda *_: None) == 0
    assert json.loads(_read(f"{d}/eval_32.json"))["return_det"] == out["return_det"]
    assert evaluate.main([d, "checkpoint=16", "episodes=2"], log=lambda *_: None) == 0
    assert json.loads(_read(f"{d}/eval_16.json"))["checkpoint"] == 16


@pytest.mark.parametrize("argv,fragment", [
    (["checkpoint=99"], "checkpoint 99 not found"),
    (["episodes=0"], "episodes must be an integer >= 1"),
    (["frames=3"], "unknown key 'frames'"),
    (["render=true", "render_seed=5"], "render_seed=5 is not a seed row"),
])
def test_evaluate_bad_input_one_line(full, capsys, argv, fragment):
    from overlap_jax.tools import evaluate

    rc = evaluate.main([full[0], *argv], log=lambda *_: None)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and fragment in err, err


@pytest.mark.slow  # MJX training, and evaluation in a subprocess
def test_brax_train_checkpoint_evaluate_render(tmp_path):
    """A Brax (MJX) bppo run through both command lines: every metric is finite, its checkpoints
    (zero-size pipeline arrays included) load, and ``render=true`` draws one episode with
    MuJoCo's renderer where OSMesa is installed (MUJOCO_GL chosen by ``evaluate``), else writes
    Brax's HTML viewer. The evaluation runs in a subprocess: MUJOCO_GL is read when MuJoCo is
    first imported (training does not render, so it runs here)."""
    from PIL import Image

    from overlap_jax.tools.evaluate import osmesa_available

    d = str(tmp_path / "ip")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    common = dict(cwd=ROOT, env=env, capture_output=True, text=True, timeout=480)
    assert train.main(["env=inverted_pendulum", "algo=bppo", "seeds=2", "total_steps=1024", "num_envs=8",
                       "num_steps=16", *TINY_NET, "eval_every=0", "progress=false", f"run_dir={d}"]) == 0
    assert checkpoint.latest(d) == 8
    m = runs.read_metrics(d)
    assert len(m) == 2 * 8 and set(METRIC_NAMES) <= set(m.columns)
    assert np.isfinite(m[list(METRIC_NAMES)].to_numpy(float)).all()
    r = subprocess.run([sys.executable, "-m", "overlap_jax.evaluate", d, "episodes=2", "render=true",
                        "render_seed=1"], **common)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(_read(f"{d}/eval_8.json"))
    assert np.array(out["return_det"]).shape == (2, 2) and np.isfinite(out["return_det"]).all()
    rend = out["render"]
    if osmesa_available():
        assert rend["path"] == f"{d}/render_8_seed1.gif", rend
        with Image.open(rend["path"]) as gif:
            assert gif.n_frames == rend["frames"] >= 2 and gif.size == (320, 240)
            gif.seek(gif.n_frames // 2)
            assert np.asarray(gif.convert("RGB")).std() > 1.0  # a drawn scene, not a blank frame
    else:
        assert rend["path"] == f"{d}/render_8_seed1.html" and "MuJoCo renderer unavailable" in r.stdout
        assert os.path.getsize(rend["path"]) > 1000


# ---- sweeps: rows, memory spans, static programs --------------------------------------------

quiet = lambda *a, **k: None  # noqa: E731
CSVS = ("metrics.csv", "eval.csv")


def _frame(run_dir, f="metrics.csv"):
    return runs.read_metrics(run_dir, f).sort_values(["row", "update"]).reset_index(drop=True)


def test_sweep_nonfinite_row_reported_others_unchanged(full, tmp_path, capsys):
    """sweep.lr=[1e-3,1e30] x sweep.clip_eps=[0.2,0.3]: rows 4-7 (lr=1e30) fail at update 1 and
    are reported with their hyperparameters; rows 0 and 1 (lr=1e-3, clip_eps=0.2: the defaults)
    equal the plain run -- the same episodes and counters exactly, every other metric to float32
    rounding (an 8-row and a 2-row program: helpers.py) -- and the summary's mean leaves the
    failed rows out. evaluate lists every row with its lr. (8 rows: test_sweep's grid program.)"""
    from overlap_jax.tools import evaluate

    d = str(tmp_path / "nan_sweep")
    assert train.main(TINY + [f"run_dir={d}", "sweep.lr=[1e-3,1e30]", "sweep.clip_eps=[0.2,0.3]"]) == 0
    out = capsys.readouterr().out
    assert "row 4 (seed 0, lr=1e+30, clip_eps=0.2): non-finite" in out
    assert "row 7 (seed 1, lr=1e+30, clip_eps=0.3)" in out
    s = runs.read_summary(d)
    assert [(f["row"], f["seed"], f["update"], f["hyper"]) for f in s["failed"]] == [
        (4 + i, i % 2, 1, {"lr": 1e30, "clip_eps": ce}) for i, ce in enumerate((0.2, 0.2, 0.3, 0.3))]
    s_full = full[1]
    assert s["final_return"][:2] == s_full["final_return"]  # CartPole: integer-valued
    assert s["final_return_mean"] == pytest.approx(np.mean(s["final_return"][:4]))  # healthy rows only
    assert set(METRIC_NAMES) <= set(_frame(full[0]).columns)
    for f in CSVS:  # every column of the plain run's CSVs: row, seed, update, env_steps, metrics
        mine, ref = _frame(d, f), _frame(full[0], f)
        assert list(mine.columns[:4]) == ["row", "seed", "hp_lr", "hp_clip_eps"]
        good = mine[(mine.hp_lr == 1e-3) & (mine.hp_clip_eps == 0.2)].reset_index(drop=True)
        assert_frames_match(good[list(ref.columns)], ref)
    df = _frame(d)
    assert (df[df.row >= 4].nonfinite > 0).all() and (df[df.row < 4].nonfinite == 0).all()
    lines = []
    assert evaluate.main([d, "episodes=2"], log=lines.append) == 0
    ev = json.loads(_read(f"{d}/eval_32.json"))
    assert ev["seeds"] == [0, 1] * 4 and [r["hyper"]["lr"] for r in ev["rows"]] == [1e-3] * 4 + [1e30] * 4
    assert np.array(ev["return_det"]).shape == (8, 2) and len(ev["grid"]) == 4
    assert any([c.strip() for c in ln.split("|")[:3]] == ["7", "1", "1e+30"] for ln in lines), lines


@pytest.fixture(scope="module")
def spans():
    """seeds=4 with a memory limit that fits two rows per device: two spans of two rows, each
    trained by the very 2-row program of the plain TINY run."""
    from overlap_jax.run import devices, memory
    from overlap_jax.core.trainer import EVAL_NAMES, METRIC_NAMES

    cfg = config.load(TINY)
    per_row = memory.estimate_row_bytes(program.build(cfg.static, 4, devices.row_mesh()).trainer,
                                       cfg.hyper.as_arrays(), 4, len(METRIC_NAMES) + len(EVAL_NAMES))
    return ["seeds=4", f"memory_limit_mb={2.5 * per_row / 2**20}"]


@pytest.mark.slow
def test_memory_spans_checkpoint_and_resume_exact(full, spans, tmp_path):
    """Two spans of two rows: the checkpoints number span 0 as 1..32 and span 1 as 33..64 and
    hold all four rows. Stopped at 40 (span 1, update 8) with checkpoint 40 lost, the run resumes
    from 32 (span 0 finished): span 1's CSV lines are dropped and retrained, and everything ends
    identical to the uninterrupted two-span run, whose span 0 is the plain 2-seed run. All exact
    by construction: every span is trained by the plain run's own 2-row compiled program."""
    d_ref = str(tmp_path / "spans_ref")
    s_ref = _run(d_ref, *spans)
    assert s_ref["memory"]["row_spans"] == 2 and s_ref["memory"]["rows_per_span"] == 2
    assert s_ref["updates_done"] == 64 and checkpoint.updates(d_ref) == [48, 56, 64]
    for f in CSVS:
        ref = _frame(d_ref, f)
        pd.testing.assert_frame_equal(ref[ref.row < 2], _frame(full[0], f))
        assert sorted(set(ref.seed)) == [0, 1, 2, 3]
    _assert_same_tree(jax.tree.map(lambda x: x[:2], s_ref["_state"]), full[1]["_state"])

    d = str(tmp_path / "spans")
    s = _run(d, *spans, stop_after=40)
    assert s["interrupted"] and s["updates_done"] == 40 and checkpoint.updates(d) == [24, 32, 40]
    meta = checkpoint.read_meta(d)
    assert (meta["rows"], meta["host"]["span"], meta["host"]["span_update"]) == (4, 1, 8)
    assert meta["host"]["row_updates"] == [32, 32, 8, 8]
    shutil.rmtree(os.path.join(checkpoint.directory(d), "40"))
    assert train.main([f"resume={d}"]) == 0
    for f in CSVS:
        assert _read(f"{d}/{f}") == _read(f"{d_ref}/{f}"), f
    cfg = resume.resume_config(d)
    state, _ = checkpoint.restore(d, cfg, jax.eval_shape(lambda: s_ref["_state"]))
    _assert_same_tree(state, s_ref["_state"])
    assert runs.read_summary(d)["final_return"] == s_ref["final_return"]
    assert runs.read_summary(d)["resumed_from"] == 32


def test_resume_refuses_another_row_count(full, tmp_path, capsys):
    d = _unfinished(full, tmp_path)
    text = _read(f"{d}/config.yaml")
    with open(f"{d}/config.yaml", "w") as f:
        f.write(text.replace("seeds: 2", "seeds: 3"))
    rc, err = _main_err([f"resume={d}"], capsys)
    assert rc == 2 and "holds 2 seeds/rows but this run has 3" in err


@pytest.mark.parametrize("key,new", [("lr", "0.003"), ("seed", "7")])
def test_resume_refuses_a_hand_edited_traced_value(full, tmp_path, capsys, key, new):
    """config.yaml edited after the run started (a traced value, the seed): the run no longer
    matches its checkpoint, refused in one line before anything compiles (was accepted
    silently)."""
    import re

    d = _unfinished(full, tmp_path)
    text = _read(f"{d}/config.yaml")
    old = re.search(rf"^{key}: (.*)$", text, re.M)
    with open(f"{d}/config.yaml", "w") as f:
        f.write(text.replace(old.group(0), f"{key}: {new}"))
    rc, err = _main_err([f"resume={d}"], capsys)
    was = config.load(TINY).hyper.lr if key == "lr" else 0
    assert rc == 2 and (f"config.yaml of {d} no longer matches its checkpoint 32: {key} is "
                        f"{yaml.safe_load(new)!r} there but the checkpoint was trained with "
                        f"{was!r}") in err, err
    assert checkpoint.updates(d) == [16, 24, 32] and "summary.json" not in os.listdir(d)


@pytest.mark.slow
def test_static_sweep_stop_and_resume(tmp_path):
    """sweep.num_steps=[16,8]: stopped after 8 updates of the first program, the sweep resumes
    from RUN_DIR: program 0 from its checkpoint, program 1 from the start; both end identical
    to the uninterrupted sweep (the same compiled programs: exact by construction). evaluate on
    RUN_DIR evaluates each program."""
    from overlap_jax.tools import evaluate

    argv = TINY + ["sweep.num_steps=[16,8]"]
    ref = tmp_path / "ref"
    assert train.main(argv + [f"run_dir={ref}"]) == 0
    d = tmp_path / "st"
    cfg = config.load(argv + [f"run_dir={d}"])
    out = train.run(cfg, runs.prepare(cfg), log=quiet, stop_after=8)
    meta = json.loads((d / "sweep.json").read_text())
    assert meta["interrupted"] and [p["dir"] for p in meta["programs"]] == ["p00-num_steps=16"]
    assert out["summaries"][0]["interrupted"] and checkpoint.latest(str(d / "p00-num_steps=16")) == 8
    assert train.main([f"resume={d}"]) == 0
    for p in ("p00-num_steps=16", "p01-num_steps=8"):
        for f in CSVS:
            assert _read(f"{d}/{p}/{f}") == _read(f"{ref}/{p}/{f}"), (p, f)
    assert not json.loads((d / "sweep.json").read_text())["interrupted"]
    assert evaluate.main([str(d), "episodes=1"], log=quiet) == 0
    assert (d / "p00-num_steps=16" / "eval_32.json").exists() and (d / "p01-num_steps=8" / "eval_64.json").exists()
