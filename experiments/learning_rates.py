"""Per-seed failure rates of the learning tests at their exact layouts (issue 32).

    python experiments/learning_rates.py                       # every check, 64 seeds each
    python experiments/learning_rates.py cartpole-bppo --seeds 128
    python experiments/learning_rates.py --broken sign         # advantages' sign flipped
    python experiments/learning_rates.py --broken frozen       # lr, max_kl, max_h2 ~ 0
    python experiments/learning_rates.py cartpole-bppo --set vf_clip=0.2   # a variant of the layout

For each check of ``tests/learning.py`` (the layouts and criteria the tests use): train its
layout with ``--seeds`` seeds per algo as one program (the test's construction), then print per
algo the scores' quantiles, the seeds below the threshold, the per-seed failure rate p with its
one-sided 95% Clopper-Pearson upper bound, and the probability that the test (n seeds, need k)
fails per run at both. ``--out`` appends the per-seed scores to a CSV. ``--broken`` trains a
deliberately broken variant instead, to show that the criterion fails for it.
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

from overlap_jax.rules import losses  # noqa: E402

import learning  # noqa: E402  (tests/learning.py)

BROKEN = {"frozen": ("lr=1e-9", "max_kl=1e-9", "max_h2=1e-9")}


def break_sign() -> None:
    """Every rule reads normalised advantages through ``rules.losses.normalize_advantages``
    (``policy_terms``): negate them."""
    normalize = losses.normalize_advantages
    losses.normalize_advantages = lambda adv: -normalize(adv)


def report(check: learning.Check, seeds: int) -> list[list]:
    t = time.perf_counter()
    score, algos = check.scores(seeds)
    secs = time.perf_counter() - t
    print(f"== {check.name}: {' '.join(check.overrides)}; test: {check.need} of {check.seeds} seeds "
          f">= {check.threshold} per algo ({seeds} seeds per algo here, {secs:.0f} s)")
    total_ok, total_ok_up = 1.0, 1.0
    for a in dict.fromkeys(algos):
        s = np.array([x for x, b in zip(score, algos) if b == a])
        m = int((s < check.threshold).sum())
        p, up = m / len(s), learning.upper_rate(m, len(s))
        pf = learning.failure_probability(p, check.seeds, check.need)
        pf_up = learning.failure_probability(up, check.seeds, check.need)
        total_ok, total_ok_up = total_ok * (1 - pf), total_ok_up * (1 - pf_up)
        q = np.percentile(s, [0, 5, 25, 50, 75, 100])
        print(f"  {a}: min/5%/25%/50%/75%/max {' '.join(f'{x:.1f}' for x in q)}; below: "
              f"{m}/{len(s)} {np.round(np.sort(s[s < check.threshold]), 1).tolist()}")
        print(f"    p = {p:.4f} (95% upper {up:.4f}); P(test fails) = {pf:.2e} (at the upper bound {pf_up:.2e})")
    print(f"  the test fails per run with probability {1 - total_ok:.2e} (at the upper bounds {1 - total_ok_up:.2e})",
          flush=True)
    first = next((int(o.split("=")[1]) for o in check.overrides if o.startswith("seed=")), 0)
    return [[check.name, a, first + i % seeds, round(float(x), 3)] for i, (x, a) in enumerate(zip(score, algos))]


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
    a = ap.parse_args(argv)
    if a.broken == "sign":
        break_sign()
    out = []
    for name in a.checks:
        check = learning.CHECKS[name]
        extra = tuple(a.set) + (BROKEN[a.broken] if a.broken in BROKEN else ()) + (
            (f"seed={a.first_seed}",) if a.first_seed else ())
        if extra:
            check = replace(check, overrides=check.overrides + extra)
        out += [[*r, a.broken or "", " ".join(a.set)] for r in report(check, a.seeds)]
    if a.out:
        new = not os.path.exists(a.out)
        with open(a.out, "a", newline="") as f:
            w = csv.writer(f)
            if new:
                w.writerow(["check", "algo", "seed", "score", "broken", "set"])
            w.writerows(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
