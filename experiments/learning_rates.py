"""Per-seed failure rates of the learning tests at their exact layouts (issue 32).

    python experiments/learning_rates.py                       # every check, 64 seeds each
    python experiments/learning_rates.py cartpole-sgd --seeds 128 --first-seed 64 --out rates.csv
    python experiments/learning_rates.py --broken sign         # advantages' sign flipped
    python experiments/learning_rates.py --broken frozen       # lr, max_kl, max_h2 ~ 0
    python experiments/learning_rates.py cartpole-sgd --set vf_clip=0.2   # a variant of the layout
    python experiments/learning_rates.py --summarize results/learning_tests/rates.csv

For each check of ``tests/learning.py`` (the layouts and criteria the tests use): train its
layout with ``--seeds`` seeds per algo as one program (the test's construction), then print per
algo the scores' quantiles, the seeds below the threshold, the per-seed failure rate p with its
one-sided 95% Clopper-Pearson upper bound, and the probability that the test (n seeds, need k)
fails per run at both. ``--out`` appends the per-seed scores, with the layout they were measured
at, to a CSV; ``--summarize CSV`` pools every measurement of each check's current layout there
(each seed once) and prints the same figures: what the tests' docstrings quote. ``--broken``
trains a deliberately broken variant instead, to show that the criterion fails for it.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from dataclasses import replace

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (ROOT, os.path.join(ROOT, "tests")):
    if p not in sys.path:
        sys.path.insert(0, p)

from overlap_jax.core.rules import losses  # noqa: E402

import learning  # noqa: E402  (tests/learning.py)

BROKEN = {"frozen": ("lr=1e-9", "max_kl=1e-9", "max_h2=1e-9")}
COLUMNS = ["check", "layout", "broken", "algo", "seed", "score"]


def break_sign() -> None:
    """Every rule reads normalised advantages through ``rules.losses.normalize_advantages``
    (``policy_terms``): negate them."""
    normalize = losses.normalize_advantages
    losses.normalize_advantages = lambda adv: -normalize(adv)


def describe(check: learning.Check, scores: dict[str, np.ndarray]) -> None:
    """Per algo (its seeds' scores): quantiles, failures, p, the bound and P(test fails)."""
    ok, ok_up = 1.0, 1.0
    for a, s in scores.items():
        m = int((s < check.threshold).sum())
        p, up = m / len(s), learning.upper_rate(m, len(s))
        pf = learning.failure_probability(p, check.seeds, check.need)
        pf_up = learning.failure_probability(up, check.seeds, check.need)
        ok, ok_up = ok * (1 - pf), ok_up * (1 - pf_up)
        q = np.percentile(s, [0, 5, 25, 50, 75, 100])
        print(f"  {a}: min/5%/25%/50%/75%/max {' '.join(f'{x:.1f}' for x in q)}; below: "
              f"{m}/{len(s)} {np.round(np.sort(s[s < check.threshold]), 1).tolist()}")
        print(f"    p = {p:.4f} (95% upper {up:.4f}); P(test fails) = {pf:.2e} (at the upper bound {pf_up:.2e})")
    print(f"  the test fails per run with probability {1 - ok:.2e} (at the upper bounds {1 - ok_up:.2e})",
          flush=True)


def header(check: learning.Check, seeds: str) -> str:
    return (f"== {check.name}: {check.layout}; test: {check.need} of {check.seeds} seeds >= "
            f"{check.threshold:g} per algo ({seeds})")


def measure(check: learning.Check, seeds: int, first: int, broken: str) -> list[dict]:
    t = time.perf_counter()
    score, algos = check.scores(seeds)
    print(header(check, f"{seeds} seeds per algo from seed {first}, {time.perf_counter() - t:.0f} s"))
    describe(check, {a: score[[b == a for b in algos]] for a in dict.fromkeys(algos)})
    return [{"check": check.name, "layout": check.layout, "broken": broken, "algo": a,
             "seed": first + i % seeds, "score": round(float(x), 3)} for i, (x, a) in enumerate(zip(score, algos))]


def summarize(path: str) -> None:
    """Every check at its current layout, from the CSV's healthy (not broken) rows, each seed once."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    for check in learning.CHECKS.values():
        mine = [r for r in rows if r["check"] == check.name and r["layout"] == check.layout and not r["broken"]]
        if not mine:
            print(header(check, "not measured at this layout"))
            continue
        by_algo: dict[str, dict[int, float]] = {}
        for r in mine:
            by_algo.setdefault(r["algo"], {}).setdefault(int(r["seed"]), float(r["score"]))
        n = {a: len(s) for a, s in by_algo.items()}
        print(header(check, ", ".join(f"{a}: {k} seeds" for a, k in n.items())))
        describe(check, {a: np.array(list(s.values())) for a, s in by_algo.items()})
        for kind in sorted({r["broken"] for r in rows if r["check"] == check.name and r["broken"]}):
            bad = [r for r in rows if r["check"] == check.name and r["broken"] == kind]
            reached = check.verdict(np.array([float(r["score"]) for r in bad]), [r["algo"] for r in bad])
            print(f"  broken ({kind}): seeds at >= {check.threshold:g} per algo {reached} of "
                  f"{len(bad) // max(1, len(reached))}: the test {'passes (!)' if all(k >= check.need for k in reached.values()) else 'fails'}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checks", nargs="*", default=list(learning.CHECKS), help=", ".join(learning.CHECKS))
    ap.add_argument("--seeds", type=int, default=64)
    ap.add_argument("--first-seed", type=int, default=0, help="seeds first-seed, first-seed + 1, ... (to add "
                    "seeds to an earlier measurement)")
    ap.add_argument("--broken", choices=["sign", *BROKEN], default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an override added to every check's layout (to explore a criterion's layout)")
    ap.add_argument("--out", default=None, help="CSV to append the per-seed scores to")
    ap.add_argument("--summarize", default=None, metavar="CSV", help="print the pooled figures of a CSV and exit")
    a = ap.parse_args(argv)
    if a.summarize:
        summarize(a.summarize)
        return 0
    if a.broken == "sign":
        break_sign()
    out = []
    for name in a.checks:
        check = learning.CHECKS[name]
        extra = tuple(a.set) + (BROKEN.get(a.broken, ())) + ((f"seed={a.first_seed}",) if a.first_seed else ())
        out += measure(replace(check, overrides=check.overrides + extra), a.seeds, a.first_seed, a.broken or "")
    if a.out:
        new = not os.path.exists(a.out)
        with open(a.out, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=COLUMNS)
            if new:
                w.writeheader()
            w.writerows(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
