"""The command line: bad overrides end in one clear line and exit code 2, before compiling;
a tiny real run writes a complete run directory."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from overlap_jax.run import train
from overlap_jax.core.trainer import METRIC_NAMES

from conftest import TINY_NET
from helpers import assert_metrics_match

BAD = [
    (["foo=1"], "foo"),
    (["env=mujoco_ant"], "allowed: ant"),
    (["algo=ppo2"], "allowed:"),
    (["algo=CartPole-v1"], "unknown algo 'CartPole-v1'; allowed: bppo"),
    (["algo=trpo", "recompute_adv=true", "unroll_length=8"], "does not apply; use recompute_adv=false"),
    (["clip_eps=0"], "clip_eps must be > 0"),
    (["clip_eps=-0.1"], "clip_eps must be > 0"),
    (["algo=bppo", "clip_eps=1.5"], "clip_eps must be < 1"),
    (["algo=btrpo", "beta=-1"], "beta must be >= 0"),
    (["minibatches=3", "num_envs=4", "num_steps=128"], "does not divide"),
    (["env=cartpole", "algo=wpo"], "needs continuous actions"),
    (["seeds=0"], "seeds must be"),
    (["lr=abc"], "lr must be a number"),
    (["gamma=1.5"], "gamma must be in"),
    (["num_envs=2.5"], "num_envs must be an integer"),
    (["total_steps=10"], "smaller than one batch"),
    (["env.backend=cuda", "env=ant"], "unknown brax backend"),
    (["network.activation=gelu"], "unknown activation"),
    (["network.init=xavier"], "network.init must be one of orthogonal, lecun_uniform"),
    (["unroll_length=7", "num_steps=128"], "unroll_length must be 0 (whole rollout) or divide"),
    (["recompute_adv=true", "num_envs=4", "num_steps=128", "unroll_length=64", "minibatches=16"],
     "minibatches=16 must divide the 8 segments"),
    (["obs_norm_update=during"], "obs_norm_update must be 'after' or 'before'"),
    (["network.core=rnn"], "network.core must be one of none, gru, lstm"),
    (["network.core=gru", "network.core_size=0"], "network.core_size must be a positive integer"),
    (["sequence_length=8"], "sequence_length applies to recurrent cores (network.core=gru or lstm)"),
    (["network.core=gru", "num_steps=32", "sequence_length=12"],
     "sequence_length must be 0 (the whole rollout) or divide num_steps=32, got 12"),
    (["network.core=gru", "num_envs=4", "num_steps=32", "sequence_length=16", "minibatches=16"],
     "network.core=gru trains on whole sequences: minibatches=16 must divide the 8 sequences"),
    (["network.core=lstm", "recompute_adv=true", "unroll_length=8"],
     "recompute_adv=true is not implemented for network.core=lstm"),
    (["adam_eps=0"], "adam_eps must be > 0"),
    (["entropy=tanh"], "entropy must be one of gaussian, tanh_sample"),
    (["env=mountain_car_continuous", "network.squash=clip", "entropy=tanh_sample"],
     "entropy=tanh_sample estimates the entropy of tanh-squashed actions: it needs network.squash=tanh"),
    (["algo=btrpo_natural", "max_h2=1"], "max_h2 must be in (0, 1), got 1"),
    (["sweep.max_h2=[0.001,2]"], "max_h2 must be in (0, 1)"),
    (["vf_clip=-0.2"], "vf_clip must be >= 0"),
    (["truncation=drop"], "truncation must be one of bootstrap, terminate"),
    (["conventions=cleanrl"], "unknown conventions 'cleanrl'; allowed: brax, default, purejaxrl"),
    (["noequals"], "key=value"),
    # a run_dir with spaces, unquoted in the shell (two words) or with characters Hydra parses
    (["run_dir=my", "run"], "override 'run' is not of the form key=value; if it is part of the value "
                            "before it, quote the whole override for the shell: \"run_dir=my run\""),
    (["run_dir=my run (2)"], "a value with spaces or ( ) [ ] = , characters is quoted for Hydra too: "
                             "\"run_dir='my run (2)'\""),
]


@pytest.mark.parametrize("argv,fragment", BAD)
def test_bad_override_one_line_exit_2(argv, fragment, capsys, tmp_path):
    rc = train.main(argv + [f"runs_root={tmp_path}"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith("overlap_jax: error:")
    assert fragment in err
    assert not os.listdir(tmp_path)  # nothing created


def test_bad_override_subprocess_exit_code(tmp_path):
    """The real entry point: exit status 2 and a single stderr line, within seconds (no compile)."""
    p = subprocess.run([sys.executable, "-m", "overlap_jax.train", "env=nope"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 2
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert lines == [lines[-1]] and "unknown env 'nope'" in lines[-1] and "cartpole" in lines[-1]


def test_refuses_non_empty_run_dir(tmp_path, capsys):
    d = tmp_path / "run"
    d.mkdir()
    (d / "keep.txt").write_text("precious")
    rc = train.main([f"run_dir={d}"])
    assert rc == 2
    assert "already exists" in capsys.readouterr().err
    assert (d / "keep.txt").read_text() == "precious"


def test_unwritable_run_dir(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "f").write_text("x")
    target = ro / "f" / "run"  # a path under a regular file cannot be created
    rc = train.main([f"run_dir={target}"])
    assert rc == 2
    assert "cannot write to run_dir" in capsys.readouterr().err


@pytest.mark.slow
def test_tiny_run_writes_run_directory(tmp_path):
    d = tmp_path / "run"
    rc = train.main([f"run_dir={d}", "total_steps=2048", "seeds=2", "seed=3", "progress=false",
                     "algo=ppo_js", "beta=0.5", "num_envs=4", "num_steps=128", "eval_every=3",
                     "eval_episodes=2", "updates_per_chunk=2", *TINY_NET])
    assert rc == 0
    assert sorted(os.listdir(d)) == ["checkpoints", "config.json", "config.yaml", "eval.csv",
                                     "metrics.csv", "summary.json"]
    assert sorted(os.listdir(d / "checkpoints")) == ["2", "4"]  # ~10% of 4 updates -> every chunk end
    summary = json.loads((d / "summary.json").read_text())
    assert summary["seeds"] == [3, 4] and summary["algo"] == "ppo_js"
    assert len(summary["final_return"]) == 2
    assert summary["rows"] == [{"row": 0, "seed": 3, "hyper": {}}, {"row": 1, "seed": 4, "hyper": {}}]
    assert summary["env_steps_per_seed"] == 4 * 512
    for k in ("final_return_mean", "final_return_iqm", "env_steps_per_sec", "compile_time_s",
              "versions", "device"):
        assert k in summary
    assert summary["versions"]["jax"]
    df = pd.read_csv(d / "metrics.csv")
    assert len(df) == 2 * 4
    assert list(df.columns[:4]) == ["row", "seed", "update", "env_steps"]
    assert (df.seed - df.row).tolist() == [3] * 8 and sorted(df.row) == [0] * 4 + [1] * 4
    assert set(METRIC_NAMES) <= set(df.columns)
    assert df["env_steps"].max() == 2048
    assert (df["beta"] == 0.5).all()
    cfg = json.loads((d / "config.json").read_text())
    assert cfg["static"]["algo"] == "ppo_js" and cfg["hyper"]["beta"] == 0.5
    # evaluations after update 3 (inside the second chunk) and the last update, 4
    ev = pd.read_csv(d / "eval.csv")
    assert list(ev.columns) == ["row", "seed", "update", "env_steps", "return_det", "return_stoch",
                                "length_det", "length_stoch"]
    ev = ev.sort_values(["update", "seed"])
    assert ev["update"].tolist() == [3, 3, 4, 4] and ev["seed"].tolist() == [3, 4, 3, 4]
    last = ev[ev["update"] == 4]
    assert summary["final_eval_return_det"] == pytest.approx(last["return_det"].tolist(), rel=1e-6)
    assert summary["final_eval_return_stoch_mean"] == pytest.approx(last["return_stoch"].mean(), rel=1e-6)
    # the CLI evaluates in a separate program (snapshots of the chunk program): the numbers are
    # those of make_train's in-program evaluation
    import jax

    from overlap_jax.run import config
    from overlap_jax.core.trainer import make_train, seed_keys

    c = config.load(["total_steps=2048", "seeds=2", "seed=3", "algo=ppo_js", "beta=0.5", "num_envs=4",
                     "num_steps=128", "eval_every=3", "eval_episodes=2", *TINY_NET])
    _, m = jax.jit(jax.vmap(make_train(c)))(seed_keys(3, 2))
    # two programs (helpers.py); CartPole's evaluation returns and lengths are step counts, so
    # they are compared exactly
    cols = {"return_det": "eval_return_det", "return_stoch": "eval_return_stoch",
            "length_det": "eval_length_det", "length_stoch": "eval_length_stoch"}
    ref = {col: np.asarray(m[name])[:, [2, 3]].T.reshape(-1) for col, name in cols.items()}  # updates 3, 4; seeds 3, 4
    assert_metrics_match({col: ev[col].to_numpy(np.float32) for col in cols}, ref, cols)
    assert np.isnan(np.asarray(m["eval_return_det"])[:, [0, 1]]).all()


def test_env_aliases_resolve():
    from overlap_jax.run import config

    assert config.load(["env=CartPole-v1"]).static.env == "cartpole"
    assert config.load(["env=FrozenLake-v1", "algo=ppo"]).static.env == "frozen_lake"


def test_the_commit_recorded_is_read_when_the_program_starts(monkeypatch):
    """summary.json's ``commit`` is the code the process runs: git is asked once, at the first
    call (a program's start), so a commit made while a long run trains does not relabel it;
    OVERLAP_JAX_COMMIT (a copy without .git) names it instead."""
    import subprocess

    from overlap_jax.run import runs

    runs._commit.cache_clear()
    monkeypatch.delenv("OVERLAP_JAX_COMMIT", raising=False)
    first = runs.source_commit()
    assert first is None or len(first.split("+")[0]) == 40

    def later(*_, **__):  # what git would say after a new commit
        return subprocess.CompletedProcess([], 0, stdout="f" * 40 + "\n")

    monkeypatch.setattr(subprocess, "run", later)
    assert runs.source_commit() == first
    monkeypatch.setenv("OVERLAP_JAX_COMMIT", "abc123")
    assert runs.source_commit() == "abc123"
    runs._commit.cache_clear()
