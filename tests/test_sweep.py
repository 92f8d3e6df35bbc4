"""Sweeps: a vmapped grid x seeds equals the configurations run one by one, sharding over
devices and splitting into memory chunks change nothing, rows carry their hyperparameters, bad
sweeps end in one line, static keys loop over programs."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pandas as pd
import pytest

from overlap_jax.run import config, devices, memory, program, rows as rows_lib, runs, sweep, train
from overlap_jax.core.trainer import METRIC_NAMES

from conftest import CARTPOLE_TINY
from helpers import SHARDED_TOL, assert_close, assert_frames_match, assert_trees_close

# conftest's tiny CartPole (32 updates of 4 envs x 16 steps, 4 per compiled call), seeds 5 and 6.
# Every program below is one of two shapes (8 rows, 2 rows), compiled once per process
# (train.run caches them): the 2-row one is the session's cartpole_run program, the 8-row one
# also trains test_checkpoint's NaN sweep.
TINY = CARTPOLE_TINY + ["seed=5"]
GRID = ["sweep.lr=[1e-4,1e-3]", "sweep.clip_eps=[0.1,0.3]"]
POINTS = [(1e-4, 0.1), (1e-4, 0.3), (1e-3, 0.1), (1e-3, 0.3)]  # row order: first key slowest
quiet = lambda *a, **k: None  # noqa: E731


@pytest.fixture(scope="module")
def grid_run(tmp_path_factory):
    d = str(tmp_path_factory.mktemp("sweep") / "run")
    cfg = config.load(TINY + GRID + [f"run_dir={d}"])
    return d, train.run(cfg, runs.prepare(cfg), log=quiet)


@pytest.fixture(scope="module")
def separate_runs(tmp_path_factory):
    """The four grid points, each as a plain run with seeds=2 (one compiled program)."""
    out = []
    for i, (lr, ce) in enumerate(POINTS):
        d = str(tmp_path_factory.mktemp("single") / f"run{i}")
        cfg = config.load(TINY + [f"lr={lr}", f"clip_eps={ce}", f"run_dir={d}"])
        out.append(train.run(cfg, runs.prepare(cfg), log=quiet))
    return out


def _by_row(df: pd.DataFrame) -> pd.DataFrame:
    return df.sort_values(["row", "update"]).reset_index(drop=True)


def test_grid_equals_separate_runs(grid_run, separate_runs):
    """Row 2g+k of the 2x2 x 2-seed sweep is seed 5+k of grid point g run alone (each row is
    vmapped independently): the same episodes, counters and evaluation returns exactly, every
    other metric and the parameters to float32 rounding (helpers.py: an 8-row and a 2-row program
    are two programs; on an AMD EPYC, after 32 updates, up to 2e-6 apart on value_loss and
    grad_norm, 4e-7 on explained_var; bit-exactness between two programs depends on the CPU)."""
    d, summary = grid_run
    df = _by_row(runs.read_metrics(d))
    assert len(df) == 8 * 32
    cols = ["seed", "update", "env_steps", *METRIC_NAMES]
    for g, one in enumerate(separate_runs):
        np.testing.assert_array_equal(summary["final_return"][2 * g:2 * g + 2], one["final_return"])
        assert_trees_close(jax.tree.map(lambda x: np.asarray(x)[2 * g:2 * g + 2], summary["_state"]),
                           one["_state"])
        alone = _by_row(runs.read_metrics(one["run_dir"]))
        mine = df[df.row.isin([2 * g, 2 * g + 1])].reset_index(drop=True)
        assert_frames_match(mine[cols], alone[cols])
        ev, ev1 = (_by_row(runs.read_metrics(x, "eval.csv")) for x in (d, one["run_dir"]))
        ecols = ["seed", "update", "return_det", "return_stoch", "length_det", "length_stoch"]
        assert_frames_match(ev[ev.row.isin([2 * g, 2 * g + 1])].reset_index(drop=True)[ecols], ev1[ecols])
        assert summary["final_eval_return_det"][2 * g:2 * g + 2] == one["final_eval_return_det"]
    # the grid points really differ (the hyperparameters reached the program)
    assert not np.array_equal(summary["final_return"][0:2], summary["final_return"][4:6])


def test_rows_carry_hyperparameters(grid_run):
    d, summary = grid_run
    df = runs.read_metrics(d)
    assert list(df.columns[:6]) == ["row", "seed", "hp_lr", "hp_clip_eps", "update", "env_steps"]
    assert set(METRIC_NAMES) <= set(df.columns)
    first = df[df["update"] == 1].sort_values("row")
    assert first.row.tolist() == list(range(8))
    assert first.seed.tolist() == [5, 6] * 4
    assert first.hp_lr.tolist() == pytest.approx([p[0] for p in POINTS for _ in (0, 1)])
    assert first.hp_clip_eps.tolist() == pytest.approx([p[1] for p in POINTS for _ in (0, 1)])
    # the lr each row actually trained with (annealed: update u uses lr * (1 - (u-1)/32))
    for u in (1, 9):
        at = df[df["update"] == u]
        np.testing.assert_allclose(at.lr, at.hp_lr * (1 - (u - 1) / 32), rtol=1e-6)
    assert summary["rows"] == [{"row": i, "seed": 5 + i % 2,
                                "hyper": {"lr": POINTS[i // 2][0], "clip_eps": POINTS[i // 2][1]}}
                               for i in range(8)]
    assert len(summary["final_return"]) == 8
    grid = summary["grid"]
    assert [(g["hyper"]["lr"], g["hyper"]["clip_eps"]) for g in grid] == POINTS
    assert grid[3]["rows"] == [6, 7] and grid[3]["seeds"] == [5, 6]
    assert grid[3]["final_return_mean"] == pytest.approx(np.mean(summary["final_return"][6:8]))
    assert grid[3]["final_eval_return_det_mean"] == pytest.approx(np.mean(summary["final_eval_return_det"][6:8]))
    ev = runs.read_metrics(d, "eval.csv")
    assert list(ev.columns[:6]) == ["row", "seed", "hp_lr", "hp_clip_eps", "update", "env_steps"]
    last = ev[ev["update"] == 32].sort_values("row")
    assert last.hp_lr.tolist() == first.hp_lr.tolist() and last.seed.tolist() == first.seed.tolist()
    np.testing.assert_allclose(last.return_det, summary["final_eval_return_det"], rtol=1e-6)
    disk = runs.read_summary(d)
    assert disk["rows"] == summary["rows"] and "_state" not in disk
    cfg_json = json.loads(open(os.path.join(d, "config.json")).read())
    assert cfg_json["sweep"] == {"lr": [1e-4, 1e-3], "clip_eps": [0.1, 0.3]}


def test_memory_split_gives_same_results(grid_run, separate_runs):
    """A memory limit that fits two rows per device trains the 8 rows as 4 sequential spans
    (the 2-row program) and writes the same numbers as the one-program sweep: the same returns
    exactly, the states to float32 rounding (two programs: helpers.py)."""
    d, summary = grid_run
    cfg = config.load(TINY + GRID)
    k = program.chunk_size(cfg.static.num_updates, cfg.updates_per_chunk)
    per_row = memory.estimate_row_bytes(program.build(cfg.static, k, devices.row_mesh()).trainer,
                                       cfg.hyper.as_arrays(), k, len(METRIC_NAMES))
    limit = 2.5 * per_row / 2**20
    split = train.run(config.load(TINY + GRID + [f"memory_limit_mb={limit}"]), log=quiet)
    assert split["memory"]["row_spans"] == 4 and split["memory"]["rows_per_span"] == 2
    assert split["rows"] == summary["rows"]
    np.testing.assert_array_equal(split["final_return"], summary["final_return"])  # CartPole: integer-valued
    assert_trees_close(split["_state"], summary["_state"])


def test_a_far_too_long_estimate_is_regrown_into_one_program(grid_run, monkeypatch):
    """An estimate 8x the real row (as DM Control's was 3.7x on an H100) plans 4 spans of 2
    rows under a limit the real rows fit all at once; the compiled 2-row program's own figure
    replans to one span of 8, compiled and checked in turn, and the run is the one-program
    sweep's: the same returns and states exactly (the same program)."""
    d, summary = grid_run
    cfg = config.load(TINY + GRID)
    k = program.chunk_size(cfg.static.num_updates, cfg.updates_per_chunk)
    per_row = memory.estimate_row_bytes(program.build(cfg.static, k, devices.row_mesh()).trainer,
                                       cfg.hyper.as_arrays(), k, len(METRIC_NAMES))
    real = memory.estimate_row_bytes
    monkeypatch.setattr(memory, "estimate_row_bytes", lambda *a: 8 * real(*a))
    said = []
    grown = train.run(config.load(TINY + GRID + [f"memory_limit_mb={2.5 * 8 * per_row / 2**20}"]), log=said.append)
    assert any("-> 4 sequential spans of 2 rows" in x for x in said), said
    assert grown["memory"]["row_spans"] == 1 and grown["memory"]["rows_per_span"] == 8
    assert grown["memory"]["basis"] == "measured on the compiled program, +10%"
    np.testing.assert_array_equal(grown["final_return"], summary["final_return"])
    for x, y in zip(jax.tree.leaves(grown["_state"]), jax.tree.leaves(summary["_state"])):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


# In a 4-device process: the CLI run of the 2x2 grid, then (same compiled program: 2 rows per
# device) a 6-row sweep padded to 8, saved for comparison.
_SHARDED = """
import sys, jax, numpy as np
from overlap_jax.run import config, train
assert jax.local_device_count() == 4, jax.devices()
out, grid, padded = sys.argv[1], sys.argv[2].split(), sys.argv[3].split()
assert train.main(grid) == 0
s = train.run(config.load(padded), log=lambda *a: None)
assert s["memory"]["rows_per_span"] == 8, s["memory"]
np.savez(out, final=np.asarray(s["final_return"]), n=len(s["rows"]),
         w=np.asarray(jax.tree.leaves(s["_state"].params)[0]))
"""


@pytest.fixture(scope="module")
def sharded_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sharded")
    env = dict(os.environ, PYTHONPATH=os.getcwd() + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    # clip_eps over 3 values at lr=1e-3: its rows 0..3 are rows 4..7 of the 2x2 sweep
    padded = TINY + ["lr=1e-3", "sweep.clip_eps=[0.1,0.3,0.2]"]
    p = subprocess.run([sys.executable, "-c", _SHARDED, str(tmp / "padded.npz"),
                        " ".join(TINY + GRID + [f"run_dir={tmp / 'run'}"]), " ".join(padded)],
                       env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "device=cpu x4" in p.stdout
    return str(tmp / "run"), np.load(tmp / "padded.npz")


@pytest.mark.slow  # a 4-device subprocess compiles its own programs
def test_sharded_equals_unsharded(grid_run, sharded_runs):
    """Four XLA:CPU devices, 2 rows each, against the one-device sweep. The rows follow the same
    trajectories (every episode identical), and every metric agrees to float32 rounding, not
    bit for bit: XLA:CPU compiles the partitioned (shard_map) body with different fusions than
    the same 2-row program unpartitioned (measured with XLA's default emitters: <= 6e-6 absolute on
    metrics of scale 1-10 after 16 updates of 64x64 networks on an Intel Xeon, <= 1e-6 after these
    32 on an AMD EPYC; with the suite's elemental emitters up to 2e-4: ``SHARDED_TOL``)."""
    d, summary = grid_run
    out, _ = sharded_runs
    sharded = runs.read_summary(out)
    assert sharded["devices"] == 4 and sharded["rows"] == summary["rows"]
    np.testing.assert_array_equal(sharded["final_return"], summary["final_return"])  # CartPole: integer-valued
    assert_frames_match(_by_row(runs.read_metrics(out)), _by_row(runs.read_metrics(d)), tol=SHARDED_TOL)


@pytest.mark.slow
def test_sharded_padding_is_dropped(grid_run, sharded_runs):
    """6 rows on 4 devices run padded to 8 with copies of the last row; the outputs have 6 rows,
    equal to the matching rows of the 8-row sweep (episodes exactly, parameters to rounding)."""
    _, summary = grid_run
    _, r = sharded_runs
    assert int(r["n"]) == 6 and r["final"].shape == (6,) and r["w"].shape[0] == 6
    np.testing.assert_array_equal(r["final"][:4], summary["final_return"][4:8])  # CartPole: integer-valued
    w8 = np.asarray(jax.tree.leaves(summary["_state"].params)[0])
    assert_close(r["w"][:4], w8[4:8], tol=SHARDED_TOL)


# ---- pure pieces (no compilation) ---------------------------------------------------------


@pytest.mark.parametrize("overrides", [["env=cartpole"], ["env=mountain_car_continuous", "algo=wpo"],
                                       ["env=memory_chain", "network.core=gru", "sequence_length=8"],
                                       ["env=cartpole", "network.core=lstm", "truncation=terminate"]])
def test_memory_estimate_traces_no_env_step_and_counts_the_rollout(overrides):
    """The memory planner's transition (policy only, no env step traced) has the shapes and
    dtypes of one step of the real rollout (a recurrent one's too)."""
    from overlap_jax.core.rollout import rollout
    from overlap_jax.core.trainer import Trainer

    cfg = config.load(overrides)
    tr, s = Trainer(cfg.static), cfg.static
    st = jax.eval_shape(tr.init, jax.random.PRNGKey(0), cfg.hyper.as_arrays())
    if tr.recurrent:
        real = jax.eval_shape(lambda st: tr._recurrent_rollout(st.params, st.obs_stats, st.env_state, st.core,
                                                               st.key)[2], st)
        assert memory.core_bytes(tr) > 0
    else:
        real = jax.eval_shape(lambda st: rollout(tr.model.apply, tr.head, tr.env, st.params, st.obs_stats,
                                                 s.normalize_obs, st.env_state, st.key, s.num_steps)[1], st)
    one = jax.eval_shape(lambda st: memory.transition_shapes(tr, st), st)
    assert jax.tree.structure(real) == jax.tree.structure(one)
    assert [(x.shape[1:], x.dtype) for x in jax.tree.leaves(real)] == [(x.shape, x.dtype) for x in jax.tree.leaves(one)]
    assert s.num_steps * memory.tree_bytes(one) == memory.tree_bytes(real)


def test_rows_order_and_keys():
    cfg = config.load(["seeds=3", "seed=2", "sweep.lr=[1e-4,1e-3]", "sweep.gamma=[0.9,0.99]"])
    r = rows_lib.rows(cfg)
    assert [x.row for x in r] == list(range(12))
    assert [x.seed for x in r] == [2, 3, 4] * 4
    assert [x.hyper for x in r[::3]] == [{"lr": 1e-4, "gamma": 0.9}, {"lr": 1e-4, "gamma": 0.99},
                                         {"lr": 1e-3, "gamma": 0.9}, {"lr": 1e-3, "gamma": 0.99}]
    keys, hyper = rows_lib.row_inputs(cfg, r)
    np.testing.assert_array_equal(keys[4], jax.random.PRNGKey(3))  # a plain run with seed=3
    np.testing.assert_allclose(hyper.gamma, [0.9] * 3 + [0.99] * 3 + [0.9] * 3 + [0.99] * 3)
    assert np.all(np.asarray(hyper.clip_eps) == np.float32(cfg.hyper.clip_eps))  # unswept
    plain = rows_lib.rows(config.load(["seeds=2"]))
    assert plain == [rows_lib.Row(0, 0, {}), rows_lib.Row(1, 1, {})]


def test_plan_spans():
    mib = 2**20
    one = memory.plan(10, mib, 100 * mib, 1)
    assert one.spans == [(0, 10)] and one.rows_per_span == 10
    # 4 devices, 10 rows -> 3 per device, padded to 12
    assert memory.plan(10, mib, 100 * mib, 4).rows_per_span == 12
    # 2 rows fit per device: 3 per device needs 2 spans of 2 per device (8 rows each)
    p = memory.plan(10, mib, 2 * mib, 4)
    assert p.spans == [(0, 8), (8, 10)] and p.rows_per_span == 8
    # balanced spans: 9 rows, 4 fit -> 3 spans of 3, not 4 + 4 + 1
    assert memory.plan(9, mib, 4 * mib, 1).spans == [(0, 3), (3, 6), (6, 9)]
    # not even one row fits: one row per device at a time
    assert memory.plan(3, 10 * mib, mib, 1).spans == [(0, 1), (1, 2), (2, 3)]
    # a checkpoint's record round-trips, and one written before the rename (rows_per_chunk) reads
    assert memory.plan_from_record(memory.plan_record(p)) == p._replace(basis=p.basis)
    old = {k: v for k, v in memory.plan_record(p).items() if k != "rows_per_span"}
    assert memory.plan_from_record({**old, "rows_per_chunk": 8}) == p
    assert "-> 2 sequential spans of 8 rows" in memory.describe(p, 10, 4)


def test_replan_from_compiled_figure():
    mib = 2**20
    p = memory.plan(8, mib, 100 * mib, 1)  # the estimate says all 8 rows fit
    assert memory.replan(p, 8, 1, 90 * mib) is None  # and they do
    assert memory.replan(p, 8, 1, None) is None  # backend reports nothing
    q = memory.replan(p, 8, 1, 240 * mib)  # measured 30 MiB per row: 33 with the margin, 3 fit
    assert q.spans == [(0, 3), (3, 6), (6, 8)] and q.per_row_bytes == 33 * mib
    assert "measured" in memory.describe(q, 8, 1)
    one = memory.plan(2, mib, 100 * mib, 2)  # one row per device cannot be split further
    assert memory.replan(one, 2, 2, 500 * mib) is None


def test_pad_unpad_and_process_share():
    x = {"a": np.arange(3.0), "b": np.arange(6).reshape(3, 2)}
    p = devices.pad_rows(x, 4)
    np.testing.assert_array_equal(p["a"], [0, 1, 2, 2])
    np.testing.assert_array_equal(p["b"][3], [4, 5])
    np.testing.assert_array_equal(devices.unpad(p, 3)["b"], x["b"])
    r = rows_lib.rows(config.load(["seeds=5"]))
    shares = [rows_lib.process_share(r, i, 2) for i in range(2)]
    assert [x.row for x in shares[0]] == [0, 2, 4] and [x.row for x in shares[1]] == [1, 3]


def test_static_sweep_programs_compose_like_the_command_line():
    """A static key splits programs; the swept algos are rows of each (issue 21), each row with
    the traced values its YAML gives, as ``algo=<id>`` would."""
    cfg = config.load(["env=cartpole", "sweep.algo=[ppo,btrpo]", "sweep.network.policy_hidden=[[32],[16,16]]",
                       "sweep.lr=[1e-3,3e-3]"])
    progs = sweep.programs(cfg)
    assert [(p.static.algo, p.static.policy_hidden) for p in progs] == [
        ("ppo+btrpo", (32,)), ("ppo+btrpo", (16, 16))]
    per_algo = dict(progs[1].algo_hyper)
    assert per_algo["btrpo"].beta == 1.0  # algo/btrpo.yaml's default, as algo=btrpo brings it
    assert per_algo["ppo"].beta == config.load(["algo=ppo"]).hyper.beta
    assert all(dict(p.sweep)["lr"] == (1e-3, 3e-3) and not p.static_sweep for p in progs)
    assert progs[1].program == (("network.policy_hidden", (16, 16)),)
    assert sweep.program_dirname(1, progs[1].program) == "p01-policy_hidden=16x16"
    algos = [r.hyper["algo"] for r in rows_lib.rows(progs[1])]  # algo x lr x seeds
    assert len(algos) == 2 * 2 * cfg.seeds and algos.count("btrpo") == len(algos) // 2


BAD = [
    (["sweep.foo=[1,2]"], "sweep.foo cannot be swept; sweepable: algo, lr"),
    (["sweep.seeds=[1,2]"], "sweep.seeds cannot be swept"),
    (["sweep.lr=[]"], "sweep.lr is an empty list"),
    (["sweep.lr=3e-4"], "sweep.lr must be a list"),
    (["sweep.lr=[abc,1]"], "sweep.lr values must be numbers, got 'abc'"),
    (["sweep.lr=[true]"], "sweep.lr values must be numbers"),
    (["sweep.lr=[1e-3,1e-3]"], "repeats a value"),
    (["sweep.lr=[1e-3]", "sweep.lr=[3e-3]"], "sweep.lr is given twice"),
    (["sweep.lr=[1e-3,-1]"], "lr must be > 0, got -1.0"),
    (["algo=bppo", "sweep.clip_eps=[0.2,1.5]"], "clip_eps must be < 1 for bppo"),
    (["sweep.algo=[ppo,nope]"], "unknown algo 'nope'"),
    (["num_envs=4", "num_steps=16", "sweep.minibatches=[4,3]"], "does not divide"),
    (["sweep.algo=[ppo,bppo]", "sweep.clip_eps=[0.5,1.5]"], "clip_eps must be < 1 for bppo"),
    (["sweep.lr=[1,,2]"], "cannot parse"),
    (["memory_limit_mb=0"], "memory_limit_mb must be > 0"),
]


@pytest.mark.parametrize("argv,fragment", BAD)
def test_bad_sweep_one_line_exit_2(argv, fragment, capsys, tmp_path):
    rc = train.main(argv + [f"runs_root={tmp_path}"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith("overlap_jax: error:") and fragment in err, err
    assert not os.listdir(tmp_path)


@pytest.mark.slow  # two programs, one per static value
def test_static_sweep_runs_programs(tmp_path, separate_runs):
    """sweep.num_steps=[16,8]: two programs, two run directories; the first is the plain
    configuration (equal to the separate run), every line carries hp_num_steps and hp_lr."""
    d = tmp_path / "static"
    rc = train.main(TINY + ["sweep.num_steps=[16,8]", "sweep.lr=[1e-4]", "clip_eps=0.1", f"run_dir={d}"])
    assert rc == 0
    meta = json.loads((d / "sweep.json").read_text())
    dirs = [p["dir"] for p in meta["programs"]]
    assert dirs == ["p00-num_steps=16", "p01-num_steps=8"]
    assert [p["program"] for p in meta["programs"]] == [{"num_steps": 16}, {"num_steps": 8}]
    s0, s1 = (runs.read_summary(str(d / x)) for x in dirs)
    # p00 is the static configuration of the separate runs with the same 2 rows: the very same
    # compiled program (program.build caches it), so equal bit for bit by construction
    np.testing.assert_array_equal(s0["final_return"], separate_runs[0]["final_return"])
    assert s1["rows"][1] == {"row": 1, "seed": 6, "hyper": {"num_steps": 8, "lr": 1e-4}}
    df = runs.read_metrics(str(d / dirs[1]))
    assert list(df.columns[:6]) == ["row", "seed", "hp_num_steps", "hp_lr", "update", "env_steps"]
    assert (df.hp_num_steps == 8).all() and df["update"].max() == 2048 // (4 * 8)
    assert df.env_steps.max() == 2048


def test_row_keys_are_the_per_row_keys():
    """``rows.prng_keys`` (one vectorised call) gives ``PRNGKey(seed)`` of each row bit for bit,
    also for seeds past 2**31 and 2**32."""
    from overlap_jax.run import rows

    seeds = [0, 1, 7, 2**31 - 1, 2**31, 2**32 - 1, 2**32 + 5, 10**12]
    old = np.stack([np.asarray(jax.random.PRNGKey(s)) for s in seeds])
    np.testing.assert_array_equal(np.asarray(rows.prng_keys(seeds)), old)
    cfg = config.load(["seeds=3", "seed=11", "sweep.lr=[1e-4,1e-3]", "sweep.algo=[bppo,ppo]"])
    r = rows.rows(cfg)
    keys, hyper = rows.row_inputs(cfg, r)
    np.testing.assert_array_equal(np.asarray(keys), np.stack([jax.random.PRNGKey(x.seed) for x in r]))
    assert np.asarray(hyper.lr).tolist() == [np.float32(x.hyper["lr"]) for x in r]
    assert np.asarray(hyper.algo_index).tolist() == [("bppo", "ppo").index(x.hyper["algo"]) for x in r]


def test_100000_rows_plan_in_seconds():
    """100,000 rows: their inputs and the memory plan line in seconds (stacking one key per row
    took minutes: quadratic)."""
    import time

    from overlap_jax.run import memory
    from overlap_jax.run.hostloop import Job

    cfg = config.load(TINY[:1] + ["seeds=100000", "total_steps=128", "num_envs=4", "num_steps=32",
                                  "network.policy_hidden=[8]", "network.value_hidden=[8]"])
    t = time.perf_counter()
    job = Job.start(cfg, quiet)
    line = memory.describe(job.fresh().plan, job.num_rows, job.prog.devices)
    assert time.perf_counter() - t < 10
    assert job.keys.shape == (100000, 2) and "100000 rows on 1 device(s)" in line


def test_a_static_sweep_over_a_source_id_env_composes_its_programs():
    """env=<source>:<id> with a shape-changing sweep: each program is composed again from the
    recorded overrides (env=source/<source>, env.name=...), which load() takes as they are."""
    from overlap_jax.run import config, sweep

    cfg = config.load(["env=gymnax:Pendulum-v1", "sweep.num_envs=[4,8]", "num_steps=8"])
    progs = sweep.programs(cfg)
    assert [p.program for p in progs] == [(("num_envs", 4),), (("num_envs", 8),)]
    assert {p.static.env for p in progs} == {"gymnax:Pendulum-v1"}


def test_a_static_sweeps_programs_keep_the_per_algo_values():
    """algo_hyper.btrpo.beta=2.0 beside sweep.algo and a static sweep: every program's btrpo rows
    start from beta 2.0, as the top-level config's do (the programs had lost it: 1.0)."""
    cfg = config.load(["env=cartpole", "sweep.algo=[ppo,btrpo]", "algo_hyper.btrpo.beta=2.0", "sweep.num_envs=[4,8]"])
    progs = sweep.programs(cfg)
    assert [p.static.num_envs for p in progs] == [4, 8]
    assert [dict(p.algo_hyper)["btrpo"].beta for p in [cfg, *progs]] == [2.0, 2.0, 2.0]
