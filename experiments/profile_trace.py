"""Where does one update's device time go, by phase? A ``jax.profiler`` trace, summarised.

    python experiments/profile_trace.py --env humanoid --seeds 1 --updates 3 --out trace.json

Compiles our update program as the CLI and ``bench`` run it (``bench.prepare_ours``, i.e.
``program.build``: the row-sharded ``update_chunk`` of one update, state donated, no
evaluation), runs two updates to warm
up, then traces ``--updates`` more. The trace is read back with ``jax.profiler.ProfileData``:
every device op carries its name stack, and ``Trainer.update`` names its phases (``collect``,
``prepare``, ``sgd``, ``diagnose``, ``bookkeeping``), so the summary gives device time per phase
and per update, the device's idle time inside each update (launch gaps and host round trips),
and the costliest ops with their name stacks. It prints a short table and writes everything to
``--out``; ``--keep-trace DIR`` keeps the raw trace (TensorBoard / Perfetto can open it).
"""

from __future__ import annotations

import argparse
import collections
import glob
import json
import os
import re
import sys
import tempfile
import time
from typing import Any, Iterable

import jax

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from overlap_jax.tools import bench  # noqa: E402

PHASES = ("collect", "prepare", "sgd", "diagnose", "bookkeeping")


def _stats(event) -> dict[str, Any]:
    out = {}
    for item in event.stats:
        try:
            k, v = item
        except (TypeError, ValueError):
            continue
        out[str(k)] = v
    return out


def phase_of(scope: str) -> str:
    """The ``Trainer.update`` phase a name stack belongs to (or ``other``)."""
    for part in scope.split("/"):
        if part in PHASES:
            return part
    return "other"


def _gaps_before(ops: list[tuple[int, int, str]]) -> dict[str, float]:
    """Idle time inside the span of [start, end) ``ops`` (start, end, phase): each gap where no
    op runs, charged to the phase of the op that ends it. Busy time is the span minus their sum."""
    gaps: dict[str, float] = collections.defaultdict(float)
    end = None
    for a, b, phase in sorted(ops):
        if end is not None and a > end:
            gaps[phase] += a - end
        end = b if end is None else max(end, b)
    return gaps


_HLO_LINE = re.compile(r'^\s*(?:ROOT\s+)?%?([\w.\-]+)\s*=.*\bmetadata=\{[^}]*op_name="([^"]*)"')


def hlo_op_names(hlo_text: str) -> dict[str, str]:
    """Instruction name -> ``op_name`` metadata (the jax name stack) of a compiled module's text
    (``Compiled.as_text()``). GPU kernel events name their HLO instruction (``hlo_op``), not the
    name stack, so this is how they find their phase."""
    out = {}
    for line in hlo_text.splitlines():
        m = _HLO_LINE.match(line)
        if m:
            out[m.group(1)] = m.group(2)
    return out


def summarise(planes: Iterable, updates: int, top: int = 25,
              op_names: dict[str, str] | None = None) -> dict[str, Any]:
    """Device time per phase, busy vs span, and the ``top`` costliest ops of the device planes'
    op lines (``XLA Ops`` where the plane has one, else every line). An event's name stack is
    ``op_names[hlo_op]`` where given (see ``hlo_op_names``), else its ``tf_op`` stat. The idle
    time before each op (the device busy with nothing) is charged to that op's phase."""
    op_names = op_names or {}
    per_phase: dict[str, float] = collections.defaultdict(float)
    ops_in_phase: dict[str, int] = collections.defaultdict(int)  # launches: a launch-bound phase has many short ones
    per_op: dict[tuple[str, str], list[float]] = collections.defaultdict(lambda: [0.0, 0])
    intervals: list[tuple[int, int, str]] = []  # (start, end, phase) per op
    lines_seen, sample_stats = [], {}
    for plane in planes:
        if not (plane.name.startswith("/device:") and "CPU" not in plane.name):
            continue
        lines = list(plane.lines)
        ops = [line for line in lines if line.name == "XLA Ops"] or lines
        for line in ops:
            lines_seen.append(f"{plane.name}:{line.name}")
            for ev in line.events:
                st = _stats(ev)
                scope = str(op_names.get(str(st.get("hlo_op", ""))) or st.get("tf_op")
                            or st.get("name") or ev.name)
                sample_stats.setdefault("keys", sorted(st))
                dur, phase = float(ev.duration_ns), phase_of(scope)
                per_phase[phase] += dur
                ops_in_phase[phase] += 1
                rec = per_op[(ev.name, scope)]
                rec[0] += dur
                rec[1] += 1
                start = int(ev.start_ns)
                intervals.append((start, start + int(dur), phase))
    if not intervals:
        return {"device_lines": lines_seen, "error": "no device op events in the trace"}
    idle_before = _gaps_before(intervals)
    span = max(b for _, b, _ in intervals) - min(a for a, _, _ in intervals)
    busy = span - sum(idle_before.values())
    ms = 1e-6 / updates
    ranked = sorted(per_op.items(), key=lambda kv: -kv[1][0])[:top]
    return {
        "device_lines": lines_seen,
        "stat_keys": sample_stats.get("keys", []),
        "per_update_ms": {"span": span * ms, "busy": busy * ms, "idle": (span - busy) * ms,
                          "op_time_sum": sum(per_phase.values()) * ms},
        "phase_ms_per_update": {k: v * ms for k, v in sorted(per_phase.items(), key=lambda kv: -kv[1])},
        "ops_per_update_by_phase": {k: v / updates for k, v in sorted(ops_in_phase.items(), key=lambda kv: -kv[1])},
        "idle_ms_before_phase": {k: v * ms for k, v in sorted(idle_before.items(), key=lambda kv: -kv[1])},
        "top_ops": [{"op": name, "scope": scope, "ms_per_update": t * ms, "calls_per_update": n / updates}
                    for (name, scope), (t, n) in ranked],
    }


def _progress(msg: str) -> None:
    print(f"[profile_trace] {msg}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="humanoid")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--updates", type=int, default=3, help="traced updates")
    p.add_argument("--algo", default="ppo")
    p.add_argument("--override", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--out", default="trace_summary.json")
    p.add_argument("--keep-trace", default=None, metavar="DIR")
    a = p.parse_args(argv)
    try:
        cfg = bench.load_config(a.env, [*a.override, "eval_every=0"])
    except bench.ConfigError as e:
        print(f"profile_trace: error: {e}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    prep = bench.prepare_ours(cfg, a.seeds, a.algo)
    bench.compile_prepared([prep])
    compiled = bench._compiled(prep)
    init, step = compiled.init, compiled.step
    compile_s = time.perf_counter() - t0
    _progress(f"compiled in {compile_s:.1f} s")
    state = init(prep["keys"], prep["hyper"])
    zero = jax.numpy.zeros((), jax.numpy.int32)
    for _ in range(2):
        state, m = step(state, prep["hyper"], zero)
    jax.block_until_ready(m)
    _progress("warmed up; tracing")
    trace_dir = a.keep_trace or tempfile.mkdtemp(prefix="overlap_trace_")
    walls = []
    with jax.profiler.trace(trace_dir):
        for _ in range(a.updates):
            t = time.perf_counter()
            state, m = step(state, prep["hyper"], zero)
            jax.block_until_ready(m)
            walls.append(time.perf_counter() - t)
    files = sorted(glob.glob(os.path.join(trace_dir, "**", "*.xplane.pb"), recursive=True))
    if not files:
        print(f"profile_trace: error: no trace written under {trace_dir}", file=sys.stderr)
        return 1
    _progress(f"trace written ({os.path.getsize(files[-1]) / 2**20:.1f} MiB); reading it")
    data = jax.profiler.ProfileData.from_file(files[-1])
    res = {"meta": bench.metadata(argv, "profile_trace"), "env": cfg.static.env, "algo": a.algo,
           "seeds": a.seeds, "updates": a.updates, "compile_s": compile_s,
           "wall_ms_per_update": [w * 1e3 for w in walls],
           "env_steps_per_sec": cfg.static.batch_size * a.seeds * len(walls) / sum(walls),
           **summarise(data.planes, a.updates, op_names=hlo_op_names(step.as_text()))}
    bench.write_json(res, a.out)
    print(f"{cfg.static.env} {a.algo} {a.seeds} seed(s): wall {min(walls) * 1e3:.1f} ms per update "
          f"({res['env_steps_per_sec']:,.0f} env steps/s), compile {compile_s:.1f} s")
    if "per_update_ms" in res:
        print("device per update: " + ", ".join(f"{k} {v:.1f} ms" for k, v in res["per_update_ms"].items()))
        print("by phase: " + ", ".join(f"{k} {v:.1f}" for k, v in res["phase_ms_per_update"].items()))
        print("ops: " + ", ".join(f"{k} {v:g}" for k, v in res["ops_per_update_by_phase"].items()))
        print("idle before: " + ", ".join(f"{k} {v:.1f}" for k, v in res["idle_ms_before_phase"].items()))
        for op in res["top_ops"][:12]:
            print(f"  {op['ms_per_update']:8.2f} ms  x{op['calls_per_update']:<6g} {op['op'][:40]:40s} {op['scope'][-90:]}")
    else:
        print(f"profile_trace: {res.get('error')}; device lines: {res['device_lines']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
