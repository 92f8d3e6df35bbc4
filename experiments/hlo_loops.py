"""How often each instruction of a compiled program runs, from its optimised HLO text alone.

    python experiments/hlo_loops.py --env humanoid [--ceiling] [--set KEY=VALUE ...] [--out hlo.json]

Compiles one update of ``bench.prepare_ours`` (1 seed, algo=ppo, no evaluation) and, with
``--ceiling``, ``bench.prepare_ceiling``'s env stepping at the same batch, on this machine's
backend, and walks their HLO: every computation's multiplicity is the product of the
known trip counts of the ``while`` loops around it. It prints

* the bytes that ``copy`` and ``concatenate`` instructions write per update (each one's output
  size times its multiplicity), largest first: a copy of a large loop carry made in every
  iteration would show up here;
* the number of non-trivial top-level instructions (fusions, copies, dots, custom calls: on a
  GPU each is roughly one kernel launch) per update, by multiplicity.

The HLO of the CPU backend is not the GPU's (other fusion decisions), so counts are indicative
there; the loop structure and copy insertion are shared.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import sys
from typing import Any

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

BYTES = {"pred": 1, "s8": 1, "u8": 1, "bf16": 2, "f16": 2, "s16": 2, "u16": 2, "f32": 4, "s32": 4,
         "u32": 4, "f64": 8, "s64": 8, "u64": 8}
# Instructions that launch nothing: bookkeeping, or control flow whose bodies are counted.
TRIVIAL = {"parameter", "get-tuple-element", "tuple", "constant", "bitcast", "while", "conditional",
           "call", "after-all", "partition-id", "replica-id", "opt-barrier"}
_INSTR = re.compile(r"^\s+(?:ROOT )?%?([\w.\-]+) = (.+?) ([a-z][a-z\-]*)\(")
_SHAPE = re.compile(r"(" + "|".join(BYTES) + r")\[([\d,]*)\]")


def computations(text: str) -> tuple[dict[str, list[str]], str]:
    """{computation name: its instruction lines} and the entry computation's name."""
    comps: dict[str, list[str]] = {}
    entry, cur = None, None
    for line in text.splitlines():
        if line and not line[0].isspace() and line.rstrip().endswith("{"):
            name = line.split()[1 if line.startswith("ENTRY") else 0].lstrip("%")
            comps[name], cur = [], name
            if line.startswith("ENTRY"):
                entry = name
        elif cur is not None and line.startswith("  "):
            comps[cur].append(line)
    if entry is None:
        raise ValueError("no ENTRY computation in this HLO text")
    return comps, entry


def shape_bytes(shape: str) -> int:
    """Bytes of an HLO shape string (tuples summed)."""
    total = 0
    for dtype, dims in _SHAPE.findall(shape):
        n = 1
        for d in filter(None, dims.split(",")):
            n *= int(d)
        total += n * BYTES[dtype]
    return total


def multiplicities(comps: dict[str, list[str]], entry: str) -> collections.Counter:
    """How many times each non-fused computation runs per execution of ``entry``: a while body
    runs its known trip count (1 if unknown) times per execution of its caller, its condition
    one more; called computations and conditional branches run once (an upper bound)."""
    mult: collections.Counter = collections.Counter()

    def walk(name: str, k: int) -> None:
        mult[name] += k
        for line in comps.get(name, ()):
            loop = re.search(r"condition=%?([\w.\-]+), body=%?([\w.\-]+)", line)
            if loop:
                trips = re.search(r'"known_trip_count":\{"n":"(\d+)"', line)
                n = int(trips.group(1)) if trips else 1
                walk(loop.group(2), k * n)
                walk(loop.group(1), k * (n + 1))
                continue
            m = _INSTR.match(line)
            if m and m.group(3) == "call":  # a reduce's or sort's to_apply is no computation of its own
                for sub in re.findall(r"to_apply=%?([\w.\-]+)", line):
                    walk(sub, k)
            elif m and m.group(3) == "conditional":
                for sub in re.findall(r"(?:true_computation|false_computation)=%?([\w.\-]+)", line):
                    walk(sub, k)
                for group in re.findall(r"branch_computations=\{([^}]*)\}", line):
                    for sub in group.split(","):
                        walk(sub.strip().lstrip("%"), k)

    walk(entry, 1)
    return mult


def summarise(text: str, top: int = 10) -> dict[str, Any]:
    """Copy bytes and launch-like instruction counts per execution of the program."""
    comps, entry = computations(text)
    mult = multiplicities(comps, entry)
    copies, launches = [], collections.Counter()
    by_mult: collections.Counter = collections.Counter()
    for name, k in mult.items():
        for line in comps[name]:
            m = _INSTR.match(line)
            if not m or m.group(3) in TRIVIAL:
                continue
            by_mult[k] += 1
            launches[m.group(3)] += k
            if m.group(3) in ("copy", "concatenate"):
                b = shape_bytes(m.group(2))
                copies.append({"op": m.group(1), "kind": m.group(3), "bytes": b, "times": k,
                               "bytes_per_run": b * k, "computation": name})
    copies.sort(key=lambda c: -c["bytes_per_run"])
    return {"copy_bytes_per_run": sum(c["bytes_per_run"] for c in copies if c["kind"] == "copy"),
            "concatenate_bytes_per_run": sum(c["bytes_per_run"] for c in copies if c["kind"] == "concatenate"),
            "largest_copies": copies[:top],
            "instructions_by_multiplicity": {str(k): {"instructions": n, "per_run": n * k}
                                             for k, n in sorted(by_mult.items())},
            "launch_like_per_run": sum(launches.values()),
            "launch_like_by_kind": dict(launches.most_common())}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="humanoid")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    p.add_argument("--ceiling", action="store_true",
                   help="also the ceiling's program (bench's env stepping at the same batch)")
    p.add_argument("--out", help="write the summary here (JSON)")
    a = p.parse_args(argv)
    from overlap_jax.tools import bench

    cfg = bench.load_config(a.env, ["eval_every=0", *a.set])
    update = bench.prepare_ours(cfg, 1, "ppo")
    preps = [update] + ([bench.prepare_ceiling(cfg)] if a.ceiling else [])
    bench.compile_prepared(preps)
    res = {"meta": bench.metadata(argv, "experiments/hlo_loops.py"), "env": a.env, "overrides": a.set,
           "update": summarise(bench._compiled(update)[1].as_text())}
    if a.ceiling:  # the env's own share: the same num_steps of stepping with the initial policy
        res["ceiling"] = summarise(bench._compiled(preps[1])[0].as_text())
    gb = 1e9
    for name, r in ((k, res[k]) for k in ("update", "ceiling") if k in res):
        print(f"{name}: copies {r['copy_bytes_per_run'] / gb:.2f} GB and concatenates "
              f"{r['concatenate_bytes_per_run'] / gb:.2f} GB written per call")
        for c in r["largest_copies"]:
            print(f"  {c['bytes_per_run'] / gb:7.3f} GB = {c['bytes'] / 1e6:8.2f} MB x {c['times']:6d}  {c['kind']} {c['op']}")
        print(f"{name}: launch-like instructions per call: {r['launch_like_per_run']:,}")
        for k, v in r["instructions_by_multiplicity"].items():
            print(f"  x{k:>6}: {v['instructions']:5d} instructions -> {v['per_run']:8,d}")
    if a.out:
        bench.write_json(res, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
