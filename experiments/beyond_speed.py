"""Learning speed of the runs under results/beyond/<env>/ (issue 23), from their metrics.csv:

    python experiments/beyond_speed.py results/beyond/cartpole --threshold 475

Per row (algo x seed): the env steps at which the mean training-episode return over 10
consecutive updates first reaches ``--threshold`` (empty if never), the mean training return over
the whole run (the area under the learning curve per step) and the final deterministic
evaluation return (summary.json). Writes ``speed.csv`` beside the run directories and prints the
per-algo means. Failed (NaN-guarded) rows are marked ``failed`` and left out of the means.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from overlap_jax.run import runs  # noqa: E402


def rows_of(run_dir: str, threshold: float, window: int = 10) -> list[dict]:
    m = runs.read_metrics(run_dir)
    summary = runs.read_summary(run_dir)
    failed = {f["row"] for f in summary.get("failed", [])}
    evals = summary.get("final_eval_return_det") or [float("nan")] * len(summary["rows"])
    out = []
    for r in summary["rows"]:
        d = m[m["row"] == r["row"]].sort_values("update")
        ret = d["episode_return"].to_numpy(np.float64)
        rolled = np.convolve(ret, np.ones(window) / window, mode="valid")
        hit = np.flatnonzero(rolled >= threshold)
        steps = d["env_steps"].to_numpy()
        out.append({"algo": r["hyper"].get("algo", summary["algo"]), "seed": r["seed"],
                    "steps_to_threshold": int(steps[hit[0] + window - 1]) if len(hit) else "",
                    "mean_training_return": round(float(ret.mean()), 2),
                    "final_eval_return_det": round(float(evals[r["row"]]), 2),
                    "status": "failed" if r["row"] in failed else "ok"})
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("env_dir")
    p.add_argument("--threshold", type=float, required=True)
    a = p.parse_args(argv)
    dirs = sorted(os.path.join(a.env_dir, d) for d in os.listdir(a.env_dir)
                  if os.path.isfile(os.path.join(a.env_dir, d, "summary.json")))
    table = [row for d in dirs for row in rows_of(d, a.threshold)]
    with open(os.path.join(a.env_dir, "speed.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    print(f"{'algo':<16} {'seeds':>5} {'reached':>7} {'steps to ' + format(a.threshold, 'g'):>16} "
          f"{'mean train return':>17} {'final eval':>10}")
    for algo in dict.fromkeys(r["algo"] for r in table):
        mine = [r for r in table if r["algo"] == algo and r["status"] == "ok"]
        hits = [r["steps_to_threshold"] for r in mine if r["steps_to_threshold"] != ""]
        print(f"{algo:<16} {len(mine):>5} {len(hits):>7} "
              f"{(f'{np.mean(hits):,.0f}' if hits else '-'):>16} "
              f"{np.mean([r['mean_training_return'] for r in mine]):>17.1f} "
              f"{np.mean([r['final_eval_return_det'] for r in mine]):>10.1f}")
    print(json.dumps({"wrote": os.path.join(a.env_dir, "speed.csv")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
