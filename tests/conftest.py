"""Shared fixtures and the settings that keep the suite's compile time down.

XLA compilation is most of the suite's time (a tiny CartPole program set takes tens of seconds
of CPU on the 2-core machine), so each distinct program should be compiled once per pytest run:

- a persistent compilation cache in a temporary directory per pytest run, set before JAX
  compiles anything and exported to the CLI subprocesses (and the notebook's kernel) through
  JAX_COMPILATION_CACHE_DIR: a program compiled by another test or another process is loaded,
  not compiled again. A loaded executable is the very one compiled before, so "the same program
  run twice is bit-exact" stays true with the cache;
- in-process, ``program.build`` keeps compiled executables per configuration, so tests share a
  program by sharing its static configuration (``CARTPOLE_TINY`` below);
- session-scoped runs that several test files read (``cartpole_run``).
"""

from __future__ import annotations

import atexit
import functools
import importlib.metadata
import os
import shutil
import tempfile

# Before jax is imported: jax reads its JAX_* settings from the environment at import, and
# subprocesses started by tests inherit them. Both thresholds off: the suite's programs are
# small, and every one of them is compiled again somewhere. OVERLAP_JAX_TEST_CACHE=0 turns the
# cache off (to measure what it saves, or to rule it out).
# Under pytest-xdist (``-n auto``) the workers inherit the directory from the controller, which made
# it (a worker imports this file after the controller did), so they share one cache; only the
# process that made the directory removes it.
_CACHE_DIR = None
if os.environ.get("OVERLAP_JAX_TEST_CACHE") != "0":
    _CACHE_DIR = os.environ.get("OVERLAP_JAX_TEST_CACHE_DIR")
    if not _CACHE_DIR:
        _CACHE_DIR = tempfile.mkdtemp(prefix="overlap_jax_test_xla_cache_")
        os.environ["OVERLAP_JAX_TEST_CACHE_DIR"] = _CACHE_DIR
        atexit.register(shutil.rmtree, _CACHE_DIR, ignore_errors=True)
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _CACHE_DIR
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "-1"

# Faster XLA:CPU compiles for the suite (set before jax starts; CLI subprocesses and the
# notebook's kernel inherit it): LLVM's optimisation passes off and XLA's elemental emitters
# instead of the fusion emitters, together about a quarter of a tiny training program's default
# compile time on the 2-core machine (measured 11.3 s -> 6.6 s -> 3.1 s); these programs run for
# seconds, so faster machine code would not pay for itself. Only the rounding of a few operations
# and the speed change, not what is computed: every cross-program comparison holds at helpers.py's
# tolerances, except that a partitioned (shard_map) program drifts further from the unpartitioned
# one with the elemental emitters (helpers.SHARDED_TOL). The flags exist in the jaxlib versions
# pyproject allows (an unknown flag would abort XLA, so other versions get none);
# OVERLAP_JAX_TEST_XLA_OPT=1 keeps XLA's defaults, to run the suite as users compile.
_FAST_COMPILE = "--xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false"
if os.environ.get("OVERLAP_JAX_TEST_XLA_OPT") != "1" and \
        "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    try:
        _jaxlib = importlib.metadata.version("jaxlib")
    except importlib.metadata.PackageNotFoundError:
        _jaxlib = ""
    if _jaxlib.startswith(("0.10.", "0.11.")):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _FAST_COMPILE).strip()

import jax  # noqa: E402
import pytest  # noqa: E402

import overlap_jax  # noqa: E402,F401  (sets the XLA:CPU flag before JAX initialises)
from overlap_jax.run import config  # noqa: E402

if _CACHE_DIR is not None:  # in case jax was imported before this file: the same, set directly
    jax.config.update("jax_compilation_cache_dir", _CACHE_DIR)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)

# The learning tests compile with XLA's defaults (tests/learning.py: USER_OPTIMISATION), as a
# user's run does: they run long enough for machine-code speed to matter.

# One hidden layer of 8 units: compiling a program costs per layer, not per unit, and no test
# of the host side (checkpoints, sweeps, reports, evaluation) depends on the width.
TINY_NET = ["network.policy_hidden=[8]", "network.value_hidden=[8]"]

# The notebook's in-notebook task in test_report (cartpole, bppo, 3 seeds, 2048 steps and these
# overrides, through train.run) and test_trainer's vmapped 3-seed run use the same layout.
NOTEBOOK_OVERRIDES = ["num_envs=4", "num_steps=128", *TINY_NET]

# The tiny CartPole configuration most run-level tests share (one compiled program set per
# row count): 32 updates of 4 envs x 16 steps, 4 updates per compiled call, a checkpoint every
# 8 updates and an evaluation (2 episodes) every 8.
CARTPOLE_TINY = ["env=cartpole", "algo=bppo", "total_steps=2048", "num_envs=4", "num_steps=16",
                 *TINY_NET, "seeds=2", "updates_per_chunk=4", "checkpoint_every=8",
                 "eval_every=8", "eval_episodes=2", "progress=false"]


@functools.lru_cache(maxsize=None)
def experiment(name: str):
    """A script of ``experiments/`` imported as a module."""
    import importlib
    import pathlib
    import sys

    path = str(pathlib.Path(__file__).parents[1] / "experiments")
    if path not in sys.path:
        sys.path.insert(0, path)
    return importlib.import_module(name)


def load(*overrides: str) -> config.Config:
    return config.load(list(overrides))


@pytest.fixture(scope="session")
def cpu() -> None:
    assert jax.devices()[0].platform == "cpu"


@pytest.fixture(scope="session")
def cartpole_run(tmp_path_factory) -> tuple[str, dict]:
    """``(run_dir, summary)`` of one uninterrupted ``CARTPOLE_TINY`` run (bppo, seeds 0 and 1),
    read by the checkpoint, resume, evaluate, render, sweep and report tests. Read-only: a test
    that changes a run directory works on a copy."""
    from overlap_jax.run import runs, train

    d = str(tmp_path_factory.mktemp("cartpole_run") / "run")
    cfg = config.load(CARTPOLE_TINY + [f"run_dir={d}"])
    return d, train.run(cfg, runs.prepare(cfg), log=lambda *_: None)


# Module fixtures that train several runs (a report's or an error test's trio, algo rows): the
# tests that read them are ``slow`` as well, so the quick tier (``-m "not slow"``) builds none.
SLOW_FIXTURES = frozenset({"tiny_runs", "trio", "cartpole_algo_rows"})


def _fixtures(item) -> dict:
    defs = getattr(item, "_fixtureinfo", None)
    return defs.name2fixturedefs if defs else {}


def _group_by_module_fixtures(items) -> None:
    """Under pytest-xdist's ``--dist loadgroup`` (pyproject's addopts), the tests that share a
    module-scoped fixture, directly or through another, run on one worker (``xdist_group``), so the
    fixture is built once, not once per worker (measured: a 30 s fixture built twice); the
    other tests go to whichever worker is free."""
    parent: dict = {}

    def find(x):
        while parent.setdefault(x, x) != x:
            x = parent[x]
        return x

    shared = {}
    for item in items:
        names = [(item.module.__name__, n) for n, fd in _fixtures(item).items()
                 if any(d.scope in ("module", "class", "package") for d in fd)]
        for a in names[1:]:
            parent[find(a)] = find(names[0])
        if names:
            shared[id(item)] = names[0]
    for item in items:
        if id(item) in shared:
            module, name = find(shared[id(item)])
            item.add_marker(pytest.mark.xdist_group(f"{module}:{name}"))


@pytest.hookimpl(tryfirst=True)  # before ``-m`` deselects by marker
def pytest_collection_modifyitems(items):
    """Marks the readers of ``SLOW_FIXTURES`` ``slow``; then puts the longest tests first: the
    ``slow`` tests that use no module-scoped fixture (moving
    those would split a module's tests around a fixture set up twice; session-scoped ones live
    for the whole run anyway). Under pytest-xdist (``-n auto``) both workers then start on them,
    and the run does not end waiting for one long test that happened to come last."""
    for item in items:
        if SLOW_FIXTURES & set(_fixtures(item)):
            item.add_marker(pytest.mark.slow)
    _group_by_module_fixtures(items)

    def alone(item) -> bool:
        scopes = {d.scope for fd in _fixtures(item).values() for d in fd}
        return item.get_closest_marker("slow") is not None and scopes <= {"function", "session"}
    moved = {id(i) for i in items if alone(i)}
    first = [i for i in items if id(i) in moved]
    # longest first (measured: the learning tests, then the MJX / brax runs); xdist hands the
    # first tests out in turn, so the two learning tests go to different workers
    order = ("learn_cartpole", "learns_cartpole", "brax_train_checkpoint", "dmc_tiny", "parity_tiny", "mujoco_tiny")
    first.sort(key=lambda i: next((k for k, n in enumerate(order) if n in i.name), len(order)))
    items[:] = first + [i for i in items if id(i) not in moved]
