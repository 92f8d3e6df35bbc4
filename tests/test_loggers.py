"""overlap_jax.run.loggers: the one Logger interface over csv, tensorboard and wandb.

Fake metrics only (nothing compiles): a chunk is a dict name -> [rows, K] like the host loop's.
The wandb tests use a recording stand-in for the ``wandb`` module (always run), and one real
offline run set (skipped without the wandb package) whose .wandb files are read back.
"""

from __future__ import annotations

import glob
import json
import os
import struct
import sys
import time
import types

import numpy as np
import pytest

from overlap_jax.run import loggers, runs, tblog
from overlap_jax.run.config import ConfigError
from overlap_jax.run.rows import Row

METRICS = ["episode_return", "policy_loss", "nonfinite"]
EVALS = ["eval_return_det", "eval_return_stoch"]
BATCH = 64
K = 4  # updates per chunk
EVAL_AT = [1, 3]  # chunk-relative updates that carry an evaluation
CONFIG = {"static": {"env": "CartPole-v1", "algo": "ppo", "hidden": [64, 64]},
          "hyper": {"lr": 3e-4, "clip": 0.2}, "seed": 0, "seeds": 2, "logger": ["csv", "wandb"]}
HP_KEYS = ["lr"]
ROWS = [Row(g * 2 + k, k, {"lr": lr}) for g, lr in enumerate([1e-3, 3e-4]) for k in range(2)]


def chunk(rows, c: int) -> dict[str, np.ndarray]:
    """Distinct values per (metric, row, update); evaluations NaN off EVAL_AT, as train.py's."""
    n = len(rows)
    base = np.array([r.row for r in rows], np.float32)[:, None] * 100 + c * K + np.arange(K)
    out = {m: (base + i * 0.125).astype(np.float32) for i, m in enumerate(METRICS)}
    for i, m in enumerate(EVALS):
        a = np.full((n, K), np.nan, np.float32)
        a[:, EVAL_AT] = base[:, EVAL_AT] + 1000 * (i + 1)
        out[m] = a
    return out


def feed(log, spans=((0, 2), (2, 4)), chunks=2):
    """What hostloop.train_program does: spans of rows one after the other, chunks of K updates each."""
    for a, b in spans:
        for c in range(chunks):
            m = chunk(ROWS[a:b], c)
            log.append(ROWS[a:b], c * K, BATCH, m, runs.eval_rows(m, EVALS))


# ---- csv ------------------------------------------------------------------------------------


def test_fanout_writes_the_same_csvs_as_the_writers(tmp_path):
    ref, new = tmp_path / "ref", tmp_path / "new"
    ref.mkdir(), new.mkdir()
    w = runs.MetricsWriter(str(ref), METRICS, hp_keys=HP_KEYS)
    e = runs.EvalWriter(str(ref), EVALS, hp_keys=HP_KEYS)
    for a, b in ((0, 2), (2, 4)):
        for c in range(2):
            m = chunk(ROWS[a:b], c)
            w.append(ROWS[a:b], c * K, BATCH, m)
            e.append(ROWS[a:b], c * K, BATCH, m, runs.eval_rows(m, EVALS))
    with loggers.open_loggers(("csv",), str(new), ROWS, METRICS, EVALS, CONFIG, HP_KEYS) as log:
        assert [type(x) for x in log.loggers] == [loggers.CsvLogger]
        feed(log)
    for f in runs.CSV_FILES:
        assert (new / f).read_bytes() == (ref / f).read_bytes(), f
    assert sorted(os.listdir(new)) == sorted(runs.CSV_FILES)  # nothing else (no tb/, no wandb/)
    text = (new / "eval.csv").read_text().splitlines()
    assert text[0] == "row,seed,hp_lr,update,env_steps,return_det,return_stoch"
    assert len(text) == 1 + len(ROWS) * 2 * len(EVAL_AT)


def test_csv_is_written_even_when_not_named(tmp_path):
    with loggers.open_loggers("tensorboard", str(tmp_path), ROWS, METRICS, EVALS, CONFIG, HP_KEYS) as log:
        assert [type(x) for x in log.loggers] == [loggers.CsvLogger, loggers.TensorBoardLogger]
        feed(log)
    assert (tmp_path / "metrics.csv").exists() and (tmp_path / "eval.csv").exists()


def test_names_are_checked_in_one_line(tmp_path):
    with pytest.raises(ConfigError) as e:
        loggers.open_loggers(("csv", "mlflow"), str(tmp_path), ROWS, METRICS, EVALS, CONFIG)
    assert str(e.value) == "unknown logger 'mlflow'; choose from csv, tensorboard, wandb"
    assert os.listdir(tmp_path) == []  # checked before anything is opened
    assert loggers.logger_names("csv,wandb,csv") == ("csv", "wandb")
    assert loggers.logger_names(["tensorboard"]) == ("tensorboard",)


def test_no_run_dir_no_loggers():
    log = loggers.open_loggers(("csv", "tensorboard", "wandb"), None, ROWS, METRICS, EVALS, CONFIG)
    assert not log and log.loggers == []
    feed(log)
    log.close()


def test_close_closes_every_logger_then_raises_the_first_failure():
    closed = []

    class Bad:
        def append(self, *a): ...

        def close(self):
            closed.append("bad")
            raise OSError("disk")

    class Good:
        def append(self, *a): ...

        def close(self):
            closed.append("good")

    assert isinstance(Good(), loggers.Logger)
    with pytest.raises(OSError):
        loggers.Loggers([Bad(), Good()]).close()
    assert closed == ["bad", "good"]


# ---- tensorboard ----------------------------------------------------------------------------


def test_tensorboard_through_the_interface(tmp_path):
    with loggers.open_loggers(("csv", "tensorboard"), str(tmp_path), ROWS, METRICS, EVALS,
                              CONFIG, HP_KEYS) as log:
        feed(log)
        m = chunk(ROWS[::3], 2)  # a non-contiguous chunk of rows 0 and 3 (chunk 2: updates 9-12)
        log.append(ROWS[::3], 2 * K, BATCH, m, runs.eval_rows(m, EVALS))
    names = sorted(os.listdir(tmp_path / "tb"))
    assert names == [f"row_{r.row}_seed_{r.seed}" for r in ROWS]  # seeds repeat: row names
    for r in ROWS:
        s = tblog.read_scalars(str(tmp_path / "tb" / f"row_{r.row}_seed_{r.seed}"))
        n_upd = 3 * K if r.row in (0, 3) else 2 * K
        got = s["train/policy_loss"]
        assert [st for st, _ in got] == [u * BATCH for u in range(1, n_upd + 1)]
        assert [v for _, v in got] == [r.row * 100 + u - 1 + 0.125 for u in range(1, n_upd + 1)]
        ev = s["eval/return_stoch"]
        assert [st for st, _ in ev] == [(c * K + j + 1) * BATCH for c in range(n_upd // K) for j in EVAL_AT]
        assert [v for _, v in ev] == [r.row * 100 + c * K + j + 2000 for c in range(n_upd // K) for j in EVAL_AT]


def test_tensorboard_names_are_seeds_without_a_sweep(tmp_path):
    rows = [Row(k, 10 + k, {}) for k in range(2)]
    log = loggers.open_loggers("tensorboard", str(tmp_path), rows, METRICS, EVALS, CONFIG)
    log.close()
    assert sorted(os.listdir(tmp_path / "tb")) == ["seed_10", "seed_11"]  # as tblog.row_names(seeds)


# ---- wandb: a recording stand-in --------------------------------------------------------------


class FakeRun:
    def __init__(self, kw, n):
        self.kw, self.id, self.logged, self.finished = kw, kw.get("id") or f"id{n}", [], False
        self.starting_step = 0

    def log(self, data, step):
        assert not self.finished
        self.logged.append((step, dict(data)))

    def finish(self):
        self.finished = True


@pytest.fixture
def fake_wandb(monkeypatch):
    mod = types.ModuleType("wandb")
    mod.runs = []

    def init(**kw):
        if mod.__dict__.get("fail"):
            raise RuntimeError("api_key not configured (no-tty)\nmore text")
        mod.runs.append(FakeRun(kw, len(mod.runs)))
        if kw.get("id"):  # a resumed run: W&B's next step
            mod.runs[-1].starting_step = mod.resume_step
        return mod.runs[-1]

    mod.init = init
    mod.Settings = lambda **kw: kw
    monkeypatch.setitem(sys.modules, "wandb", mod)
    monkeypatch.delenv("WANDB_PROJECT", raising=False)
    return mod


def test_wandb_one_run_per_row(tmp_path, fake_wandb):
    run_dir = tmp_path / "CartPole-ppo-1"
    with loggers.open_loggers(("csv", "wandb"), str(run_dir), ROWS, METRICS, EVALS, CONFIG, HP_KEYS) as log:
        assert len(fake_wandb.runs) == len(ROWS)  # opened up front: a login problem shows at once
        feed(log)
    assert all(r.finished for r in fake_wandb.runs)
    for r, run in zip(ROWS, fake_wandb.runs):
        kw = run.kw
        assert kw["name"] == f"CartPole-ppo-1/row{r.row}-seed{r.seed}"
        assert kw["group"] == "CartPole-ppo-1" and kw["project"] == "overlap_jax"
        assert kw["dir"] == str(run_dir) and kw["reinit"] == "create_new"
        cfg = kw["config"]
        assert cfg["seed"] == r.seed and cfg["row"] == r.row
        assert cfg["hp_lr"] == r.hyper["lr"] and cfg["hyper"]["lr"] == r.hyper["lr"]
        assert cfg["hyper"]["clip"] == 0.2 and cfg["static"] == CONFIG["static"]
        steps = [s for s, _ in run.logged]
        assert steps == [u * BATCH for u in range(1, 2 * K + 1)]
        for s, data in run.logged:
            u = s // BATCH
            assert data["update"] == u
            assert data["train/episode_return"] == r.row * 100 + u - 1
            assert data["train/nonfinite"] == r.row * 100 + u - 1 + 0.25
            has_eval = (u - 1) % K in EVAL_AT
            assert ("eval/return_det" in data) == has_eval
            if has_eval:
                assert data["eval/return_det"] == r.row * 100 + u - 1 + 1000
                assert data["eval/return_stoch"] == r.row * 100 + u - 1 + 2000
    assert CONFIG["hyper"]["lr"] == 3e-4 and "row" not in CONFIG  # the caller's dict untouched
    ids = json.loads((run_dir / "wandb" / "run_ids.json").read_text())
    assert ids == {str(r.row): f"id{i}" for i, r in enumerate(ROWS)}


def test_wandb_project_group_and_resume(tmp_path, fake_wandb):
    log = loggers.open_loggers("wandb", str(tmp_path), ROWS[:2], METRICS, EVALS, CONFIG, HP_KEYS,
                               project="proj", group="grid-a")
    log.close()
    assert {r.kw["project"] for r in fake_wandb.runs} == {"proj"}
    assert {r.kw["group"] for r in fake_wandb.runs} == {"grid-a"}
    assert [r.kw["resume"] for r in fake_wandb.runs] == [None, None]
    fake_wandb.runs.clear()
    fake_wandb.resume_step = 3 * BATCH + 1  # the W&B runs have updates 1..3 already
    log = loggers.open_loggers("wandb", str(tmp_path), ROWS[:2], METRICS, EVALS, CONFIG, HP_KEYS,
                               resume=True)
    assert [(r.kw["id"], r.kw["resume"]) for r in fake_wandb.runs] == [("id0", "allow"), ("id1", "allow")]
    m = chunk(ROWS[:2], 0)
    log.append(ROWS[:2], 0, BATCH, m, runs.eval_rows(m, EVALS))  # updates 1..4 again
    log.close()
    assert [[s for s, _ in r.logged] for r in fake_wandb.runs] == [[4 * BATCH], [4 * BATCH]]
    fake_wandb.runs.clear()  # resume without an ids file (wandb/ removed): new runs
    os.remove(tmp_path / "wandb" / "run_ids.json")
    loggers.open_loggers("wandb", str(tmp_path), ROWS[:1], METRICS, EVALS, CONFIG, resume=True).close()
    assert fake_wandb.runs[0].kw["id"] is None and fake_wandb.runs[0].kw["resume"] is None


def test_wandb_static_sweep_programs_share_a_group(tmp_path, fake_wandb):
    cfg = {**CONFIG, "program": {"algo": "ppo"}}
    sub = tmp_path / "sweep-1" / "p00-algo=ppo"
    rows = [Row(k, k, {"algo": "ppo"}) for k in range(2)]  # a program's rows carry its values
    loggers.open_loggers("wandb", str(sub), rows, METRICS, EVALS, cfg, ["algo"]).close()
    assert [r.kw["name"] for r in fake_wandb.runs] == [f"sweep-1/p00-algo=ppo/row{k}-seed{k}" for k in range(2)]
    assert {r.kw["group"] for r in fake_wandb.runs} == {"sweep-1"}
    c = fake_wandb.runs[0].kw["config"]
    assert c["hp_algo"] == "ppo" and c["static"]["algo"] == "ppo"
    loggers.open_loggers("wandb", str(sub), rows, METRICS, EVALS, cfg, ["algo"], group="g").close()
    assert fake_wandb.runs[-1].kw["group"] == "g"


def test_wandb_init_failure_is_one_line(tmp_path, fake_wandb):
    fake_wandb.fail = True
    with pytest.raises(ConfigError) as e:
        loggers.open_loggers(("csv", "wandb"), str(tmp_path), ROWS, METRICS, EVALS, CONFIG)
    assert str(e.value) == ("logger=wandb could not start a W&B run: api_key not configured "
                            "(no-tty) (log in with `wandb login`, or set WANDB_MODE=offline)")


def test_wandb_without_network_fails_fast_in_one_line(tmp_path, monkeypatch, capsys):
    """No network: wandb.init is given a bounded init_timeout (15 s, or $WANDB_INIT_TIMEOUT),
    the line says so, and what wandb printed meanwhile goes with the traceback (RUN_DIR/error.log),
    not to the terminal; before, init retried for ~98 s (wandb's 90 s default)."""
    wandb = pytest.importorskip("wandb")
    monkeypatch.setenv("WANDB_MODE", "online")
    monkeypatch.setenv("WANDB_API_KEY", "a" * 40)
    monkeypatch.setenv("WANDB_BASE_URL", "http://127.0.0.1:9")  # nothing listens: no network here
    monkeypatch.setenv("WANDB_INIT_TIMEOUT", "3")
    for v in ("WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR"):  # not the home directory
        monkeypatch.setenv(v, str(tmp_path / v.lower()))
    import time

    t = time.perf_counter()
    try:
        with pytest.raises(ConfigError) as e:
            loggers.open_loggers(("csv", "wandb"), str(tmp_path / "run"), ROWS[:1], METRICS, EVALS, CONFIG)
    finally:
        wandb.teardown()  # wandb's process-wide settings (online, this URL) would outlive the test
    assert time.perf_counter() - t < 15
    msg = str(e.value)
    assert msg.startswith("logger=wandb could not start a W&B run within 3 s (WANDB_INIT_TIMEOUT="
                          "<seconds> waits longer): ") and "\n" not in msg, msg
    assert msg.endswith("(log in with `wandb login`, or set WANDB_MODE=offline)")
    out, err = capsys.readouterr()
    assert "wandb:" not in err, err


def test_missing_wandb_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "wandb", None)  # `import wandb` raises ImportError
    with pytest.raises(ConfigError) as e:
        loggers.open_loggers(("csv", "wandb"), str(tmp_path), ROWS, METRICS, EVALS, CONFIG)
    assert str(e.value) == "logger=wandb needs the wandb package: pip install 'overlap_jax[wandb]'"
    assert "\n" not in str(e.value)


# ---- wandb: a real offline run -----------------------------------------------------------------


def wandb_records(path: str):
    """The protobuf records of a .wandb file (a LevelDB-style log: a 7-byte file header, then
    32 KiB blocks of records, each with a 7-byte header crc32 / length / type, a record split
    over blocks as FIRST, MIDDLE..., LAST)."""
    from wandb.proto import wandb_internal_pb2 as pb

    with open(path, "rb") as f:
        data = f.read()
    assert data[:4] == b":W&B", "not a .wandb file (its format changed?)"
    pos, buf, block = 7, b"", 32768
    while pos + 7 <= len(data):
        left = block - pos % block
        if left < 7:  # the block's tail is padding
            pos += left
            continue
        _, n, typ = struct.unpack("<IHB", data[pos:pos + 7])
        if n == 0 and typ == 0:
            pos += left
            continue
        if pos + 7 + n > len(data):  # still being written
            return
        part, pos = data[pos + 7:pos + 7 + n], pos + 7 + n
        buf = part if typ in (1, 2) else buf + part
        if typ in (1, 4):  # FULL, LAST
            rec = pb.Record()
            rec.ParseFromString(buf)
            yield rec


def read_offline_run(run_dir: str) -> dict:
    # wandb's service process may still be writing the file when finish() returned (seen on a
    # loaded machine): wait for the run's last record
    t_end = time.monotonic() + 20
    while True:
        recs = list(wandb_records(glob.glob(os.path.join(run_dir, "*.wandb"))[0]))
        if any(r.WhichOneof("record_type") == "exit" for r in recs) or time.monotonic() > t_end:
            break
        time.sleep(0.1)
    run = next(r.run for r in recs if r.WhichOneof("record_type") == "run")

    def key(item):  # "train/x" comes as nested_key ["train", "x"]
        return item.key or "/".join(item.nested_key)

    config = {key(u): json.loads(u.value_json) for u in run.config.update if key(u) != "_wandb"}
    history = [{key(i): json.loads(i.value_json) for i in r.history.item}
               for r in recs if r.WhichOneof("record_type") == "history"]
    return {"name": run.display_name, "group": run.run_group, "config": config, "history": history}


def test_wandb_offline_runs(tmp_path, monkeypatch):
    pytest.importorskip("wandb")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.delenv("WANDB_PROJECT", raising=False)
    for v in ("WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR"):  # not the home directory
        monkeypatch.setenv(v, str(tmp_path / v.lower()))
    run_dir = tmp_path / "CartPole-ppo-2"
    rows = ROWS[1:3]  # seeds 1 and 0, lr 1e-3 and 3e-4
    with loggers.open_loggers(("csv", "wandb"), str(run_dir), rows, METRICS, EVALS, CONFIG, HP_KEYS) as log:
        for c in range(2):
            m = chunk(rows, c)
            log.append(rows, c * K, BATCH, m, runs.eval_rows(m, EVALS))
    dirs = sorted(glob.glob(str(run_dir / "wandb" / "offline-run-*")))
    assert len(dirs) == len(rows)
    got = sorted((read_offline_run(d) for d in dirs), key=lambda x: x["name"])
    for r, g in zip(rows, got):
        assert g["name"] == f"CartPole-ppo-2/row{r.row}-seed{r.seed}" and g["group"] == "CartPole-ppo-2"
        assert g["config"]["seed"] == r.seed and g["config"]["hp_lr"] == pytest.approx(r.hyper["lr"])
        assert g["config"]["hyper"]["lr"] == pytest.approx(r.hyper["lr"])
        h = g["history"]
        assert [x["_step"] for x in h] == [u * BATCH for u in range(1, 2 * K + 1)]
        assert [x["train/policy_loss"] for x in h] == [r.row * 100 + u + 0.125 for u in range(2 * K)]
        ev = [(x["_step"], x["eval/return_det"]) for x in h if "eval/return_det" in x]
        assert ev == [((c * K + j + 1) * BATCH, r.row * 100 + c * K + j + 1000)
                      for c in range(2) for j in EVAL_AT]


def test_overwrite_removes_the_wandb_directory(tmp_path):
    (tmp_path / "config.yaml").write_text("{}")
    (tmp_path / "wandb" / "offline-run-x").mkdir(parents=True)
    (tmp_path / "notes.txt").write_text("mine")
    runs.prepare(types.SimpleNamespace(run_dir=str(tmp_path), overwrite=True))
    runs.unlock_run_dir(str(tmp_path))  # prepare holds the run directory's lock until the run ends
    assert os.listdir(tmp_path) == ["notes.txt"]  # wandb/ is the run's, notes.txt is not
