"""Bit-identity of training across a refactor: record, then compare.

    python experiments/bit_identity.py record /tmp/bits.npz    # before the change
    python experiments/bit_identity.py check /tmp/bits.npz     # after: every array equal?

For ppo, btrpo and trpo on CartPole and wpo on MountainCarContinuous (tiny budgets and
networks), the final parameters, observation statistics and every per-update metric of
``make_train`` under ``jax.jit``; and a trpo grid over ``max_kl`` vmapped in one program (the
rows' inputs as the CLI builds them), so a traced rule option stays sweepable. ``check`` compares
with ``np.array_equal`` (NaN equal to NaN: the evaluation metrics of updates without one) and
exits 1 on any difference.
"""

from __future__ import annotations

import sys

import jax
import numpy as np

from overlap_jax.run import config, rows
from overlap_jax.core.trainer import make_train

TINY = ["total_steps=2048", "num_envs=4", "num_steps=64", "epochs=2", "minibatches=2",
        "network.policy_hidden=[16]", "network.value_hidden=[16]", "eval_every=4", "eval_episodes=2",
        "seeds=1"]
CASES = {
    "ppo_cartpole": ["env=cartpole", "algo=ppo"],
    "btrpo_cartpole": ["env=cartpole", "algo=btrpo"],
    "trpo_cartpole": ["env=cartpole", "algo=trpo"],
    "wpo_mountaincar": ["env=mountain_car_continuous", "algo=wpo"],
}
GRID = ["env=cartpole", "algo=trpo", "sweep.max_kl=[0.005,0.02]"]


def _arrays(prefix: str, state, metrics) -> dict[str, np.ndarray]:
    out = {f"{prefix}/metric/{k}": np.asarray(v) for k, v in metrics.items()}
    for name, tree in (("params", state.params), ("obs_stats", state.obs_stats)):
        for path, leaf in jax.tree_util.tree_leaves_with_path(tree):
            out[f"{prefix}/{name}{jax.tree_util.keystr(path)}"] = np.asarray(leaf)
    return out


def run_all() -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for name, overrides in CASES.items():
        cfg = config.load(overrides + TINY)
        state, metrics = jax.jit(make_train(cfg))(jax.random.PRNGKey(0))
        out.update(_arrays(name, state, metrics))
    cfg = config.load(GRID + TINY)
    keys, hyper = rows.row_inputs(cfg, rows.rows(cfg))
    state, metrics = jax.jit(jax.vmap(make_train(cfg)))(keys, hyper)
    out.update(_arrays("trpo_max_kl_grid", state, metrics))
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("record", "check"):
        print(__doc__)
        return 2
    mode, path = argv
    got = run_all()
    if mode == "record":
        np.savez(path, **got)
        print(f"recorded {len(got)} arrays in {path}")
        return 0
    want = dict(np.load(path))
    missing, extra = sorted(set(want) - set(got)), sorted(set(got) - set(want))
    differ = [k for k in sorted(set(want) & set(got))
              if not np.array_equal(want[k], got[k], equal_nan=True) or want[k].dtype != got[k].dtype]
    for k in differ:
        print(f"DIFFERS {k}: max |diff| {np.nanmax(np.abs(want[k].astype(np.float64) - got[k])):.3g}")
    for k in missing:
        print(f"MISSING {k}")
    for k in extra:
        print(f"EXTRA {k}")
    same = len(set(want) & set(got)) - len(differ)
    print(f"{same} of {len(want)} recorded arrays bit-identical ({len(differ)} differ, "
          f"{len(missing)} missing, {len(extra)} new)")
    return 0 if not (differ or missing) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
