"""The policy at initialisation: how large are its means and how do its stds spread, per init?

    python experiments/init_policy_stats.py --env humanoid [--seeds 5] [--obs 4096]

Takes the env's actor from ``Trainer`` (the env's YAML: sizes, activation, std head,
``init_std``) with each ``network.init`` of ``networks.INITS``, and feeds it standard-normal
observations (what the observation normaliser produces). Prints, per init and averaged over
``--seeds`` init seeds: mean |mu|, and the min / mean / max of the std over observations and
action dimensions. Used in BENCHMARKS.md to ask whether an init pushes ``tanh`` near saturation.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from overlap_jax.run import config  # noqa: E402
from overlap_jax.core import networks
from overlap_jax.core.trainer import Trainer  # noqa: E402


def init_stats(env: str, seeds: int = 5, n_obs: int = 4096) -> dict[str, dict[str, float]]:
    tr = Trainer(config.load([f"env={env}"]).static)  # builds the env once
    obs = jax.random.normal(jax.random.PRNGKey(10_000), (n_obs, tr.spec.obs_dim))
    out = {}
    for init in networks.INITS:
        actor = dataclasses.replace(tr.actor, weight_init=init)  # as network.init=<init> builds it
        rows = []
        for seed in range(seeds):
            params = actor.init(jax.random.PRNGKey(seed), obs[:1])
            mean, std = actor.apply(params, obs)
            rows.append([float(np.abs(mean).mean()), float(std.min()), float(std.mean()), float(std.max())])
        m = np.mean(rows, axis=0)
        out[init] = {"obs_dim": tr.spec.obs_dim, "action_dim": tr.spec.action_dim, "mean_abs_mu": m[0],
                     "std_min": m[1], "std_mean": m[2], "std_max": m[3]}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="humanoid")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--obs", type=int, default=4096)
    a = p.parse_args(argv)
    res = init_stats(a.env, a.seeds, a.obs)
    for init, r in res.items():
        print(f"{init:>14}: mean |mu| {r['mean_abs_mu']:.3f}, std min/mean/max "
              f"{r['std_min']:.2f}/{r['std_mean']:.2f}/{r['std_max']:.2f} "
              f"(obs {r['obs_dim']}, actions {r['action_dim']})")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
