"""The multi-host path: ``jax.distributed`` with two processes on localhost (one CPU device each),
each training its share of a sweep's rows into its own run directory (``rows.local_rows``:
``row % process_count == process_index``), against the same sweep in one process."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pandas as pd
import pytest

from overlap_jax.run import config, runs, train

from conftest import CARTPOLE_TINY
from helpers import assert_frames_match

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SWEEP = [*CARTPOLE_TINY, "sweep.lr=[1e-3,3e-4]"]  # 2 grid points x 2 seeds = 4 rows
MULTIHOST_TOL = (2e-4, 1e-5)

WORKER = """
import sys
import jax
pid, port, run_dir, overrides = int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4:]
jax.distributed.initialize(coordinator_address=f"127.0.0.1:{port}", num_processes=2, process_id=pid)
assert jax.process_count() == 2 and len(jax.local_devices()) == 1
from overlap_jax.run import config, runs, train
cfg = config.load([*overrides, f"run_dir={run_dir}"])
train.run(cfg, runs.prepare(cfg), log=lambda *a: None)
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow  # two training subprocesses
def test_two_processes_train_their_shares_of_a_sweep_as_one_process_would(tmp_path):
    port = free_port()
    dirs = [str(tmp_path / f"process{i}") for i in range(2)]
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS" or "device_count" not in v}
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, str(i), str(port), dirs[i], *SWEEP],
                              cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for i in range(2)]
    logs = [p.communicate(timeout=420)[0] for p in procs]
    for p, log in zip(procs, logs):
        assert p.returncode == 0, log[-3000:]
    shares = [runs.read_summary(d) for d in dirs]
    assert [[r["row"] for r in s["rows"]] for s in shares] == [[0, 2], [1, 3]]  # round robin

    ref_dir = str(tmp_path / "one")
    os.makedirs(ref_dir)
    train.run(config.load([*SWEEP, f"run_dir={ref_dir}"]), ref_dir, log=lambda *a: None)
    for name in ("metrics.csv", "eval.csv"):
        both = pd.concat([runs.read_metrics(d, name) for d in dirs])
        both = both.sort_values(["row", "update"]).reset_index(drop=True)
        one = runs.read_metrics(ref_dir, name).sort_values(["row", "update"]).reset_index(drop=True)
        # exact columns (episodes, returns, updates) equal; the rest agree to float32 rounding of
        # a 2-row against a 4-row program (measured: at most 4.7e-6 absolute, on logr_min)
        assert_frames_match(both, one, tol=MULTIHOST_TOL)
    ref = runs.read_summary(ref_dir)
    got = {r["row"]: x for s in shares for r, x in zip(s["rows"], s["final_return"])}
    assert [got[i] for i in range(4)] == ref["final_return"]  # from the exact episode returns
