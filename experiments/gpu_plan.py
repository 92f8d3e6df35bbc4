"""The GPU plan: every device call still to make, as data (issue 49), with its status read from
the results on disk and its time estimated from the measured throughputs (``paper.estimate_s``).

    python experiments/gpu_plan.py          # each call: done / to make, and its estimate
    python experiments/gpu_plan.py --next   # the first call to make: the device tool's command

A paper call is one ``experiments/gpu_chain.sh`` run of one or more jobs ``suite:env:algos``
(each an ``overlap_jax.paper`` program, packed back as ``$OUT/paper_<suite>.tgz``); it is done
when every job's run directory under ``results/paper/<suite>`` has finished. ``--next`` refuses
(one line, exit 2) while tracked files are uncommitted (the device runs a copy of the working
tree, and summary.json records ``OVERLAP_JAX_COMMIT``), or where the carry (the tracked tree and
the wheel directory) would pass the tool's 64 MiB. Merge what comes back as gpu_paper.sh says:
``tar xzf paper_<suite>.tgz``, check each summary.json (device, versions, commit, every update
done, nothing failed), ``python -m overlap_jax.paper <suite> --summarize``, commit.

The calls made and merged are in git's history and in the suites' RESULTS.md; only what is
left is listed here. Not in it yet: Procgen (experiments/gpu_procgen.sh; its wheel set, 58 MB,
and the tracked tree pass the carry limit together) and brax.training's PPO on ant at 10M.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from overlap_jax.tools import paper  # noqa: E402

CALL_S = 555  # gpu_chain.sh's DEADLINE: a call's commands, inside the tool's 600 s
CARRY_MIB = 64


@dataclasses.dataclass(frozen=True)
class Call:
    """One device call: ``jobs`` for gpu_chain.sh, with the wheels of ``wheels`` carried."""

    name: str
    jobs: tuple[str, ...]
    wheels: str = ".whl"
    note: str = ""


def _dmc(env: str, halves: bool = True) -> tuple[Call, ...]:
    groups = (("ppo", "bppo"), ("trpo_kl", "btrpo")) if halves else tuple((a,) for a in paper.PAPER_ALGOS)
    rows = 9 * len(groups[0])
    return tuple(Call(f"dmc-{env}-{'+'.join(g)}", (f"dmc:{env}:{','.join(g)}",), ".whl_dmc",
                      f"throughput unmeasured at {rows} rows: the env's first call measures it")
                 for g in groups)


HALFCHEETAH = "9 rows: ppo, trpo_kl and btrpo each took 463-494 s of a call on an H100 (221k env steps/s)"

CALLS: tuple[Call, ...] = (
    # halfcheetah: an 18-row half needs ~600 s of training (more than a call): one algo a call
    *(Call(f"mujoco-halfcheetah-{a}", (f"mujoco:halfcheetah:{a}",), note=HALFCHEETAH) for a in paper.PAPER_ALGOS),
    *_dmc("cartpole_swingup"), *_dmc("walker_walk"), *_dmc("cheetah_run"), *_dmc("hopper_hop"),
    *_dmc("humanoid_walk", halves=False),
)


def job_of(spec: str, out_root: str) -> tuple[paper.Suite, paper.EnvJob]:
    """``suite:env:algos`` as the paper plan's job (its status read under ``out_root``)."""
    suite_name, env, algos = spec.split(":")
    suite = paper.SUITES[suite_name]
    job, = paper.plan(suite, os.path.join(out_root, suite_name), [env], algos.split(",") if algos else None)
    return suite, job


def status(call: Call, out_root: str) -> tuple[bool, float | None]:
    """(every job finished, the unfinished jobs' estimated seconds or None if unmeasured)."""
    jobs = [job_of(s, out_root) for s in call.jobs]
    todo = [(s, j) for s, j in jobs if j.status != "finished"]
    est = [paper.estimate_s(s, j) for s, j in todo]
    return not todo, (None if any(e is None for e in est) else sum(est))


def _bytes(path: str) -> int:
    """A file's size, or the sizes of every file under a folder (0 where it is missing)."""
    if os.path.isfile(path):
        return os.path.getsize(path)
    return sum(os.path.getsize(os.path.join(r, f)) for r, _, fs in os.walk(path) for f in fs)


def tracked_mib(root: str = ROOT) -> float:
    files = subprocess.run(["git", "ls-files", "-z"], cwd=root, capture_output=True, text=True, check=True).stdout
    return sum(_bytes(os.path.join(root, f)) for f in files.split("\0") if f) / 2**20


def command(call: Call, commit: str) -> str:
    """The device tool's command for ``call`` (run in the repo root; carry ``[call.wheels]``)."""
    return (f"export OVERLAP_JAX_COMMIT={commit} WHEELS={call.wheels} && JOBS=\"{' '.join(call.jobs)}\" "
            f"DEADLINE={CALL_S} bash experiments/gpu_chain.sh 2>&1 | grep -v \"cuda_timer\\|OmegaConf\\|"
            "register_resolver\\|omegaconf\\|version_base\\|warp\" | tail -40")


def main(argv: list[str] | None = None, root: str = ROOT) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--next", action="store_true", help="print the first call to make")
    a = p.parse_args(argv)
    out_root = os.path.join(root, "results", "paper")
    rows = [(c, *status(c, out_root)) for c in CALLS]
    if not a.next:
        for c, done, est in rows:
            when = "done" if done else (f"~{est:.0f} s" if est is not None else "unmeasured")
            print(f"{c.name:32s} {when:>10s}  JOBS=\"{' '.join(c.jobs)}\" WHEELS={c.wheels}"
                  + (f"  ({c.note})" if c.note and not done else ""))
        return 0
    todo = [(c, est) for c, done, est in rows if not done]
    if not todo:
        print("every call of the plan is done")
        return 0
    call, est = todo[0]
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                           capture_output=True, text=True).stdout.strip()
    if dirty:
        print("gpu_plan: error: tracked files are uncommitted; commit first (the device runs a copy "
              "of the working tree)", file=sys.stderr)
        return 2
    size = tracked_mib(root) + _bytes(os.path.join(root, call.wheels)) / 2**20
    if size > CARRY_MIB:
        print(f"gpu_plan: error: the carry would be {size:.0f} MiB (the tracked tree and {call.wheels}), "
              f"over the device tool's {CARRY_MIB} MiB", file=sys.stderr)
        return 2
    if est is not None and est > CALL_S - 20:
        print(f"gpu_plan: error: {call.name} needs ~{est:.0f} s, more than a call's {CALL_S - 20} s",
              file=sys.stderr)
        return 2
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True).stdout.strip()
    print(f"# {call.name}: {'~%.0f s' % est if est is not None else 'unmeasured'}"
          + (f" ({call.note})" if call.note else ""))
    print(f"command: {command(call, commit)}")
    print(f"carry: [\"{call.wheels}\"]  timeout_s: 600  (carry {size:.0f} MiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
