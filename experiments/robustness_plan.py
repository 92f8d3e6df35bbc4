"""The robustness study's data (experiments/robustness.py): its envs, grid, programs and
collapse thresholds, which the study and its notes (robustness_notes.py) both read; neither of
those imports the other's rows or figures through it, so the two stay one-way."""

from __future__ import annotations

import dataclasses
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from overlap_jax.run import config as config_lib  # noqa: E402
from overlap_jax.tools import paper  # noqa: E402

SGD_ALGOS = ("ppo", "bppo", "btrpo", "trpo_kl")
LRS = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2)
EPOCHS = (4, 10, 30)
FIXED_LR = 1e-3  # the epochs axis: in the lr grid, CartPole's YAML lr, where the committed ablations stop
AXES = ("lr", "epochs")

# ---- the envs (data) --------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class EnvPlan:
    """One env of the study: how ``train`` names it, its budget and its random policy's return
    (the low end of the env's scale: ``collapse_thresholds``)."""

    key: str  # folder name under --out
    env: str  # env=... for overlap_jax.train
    title: str
    steps: int  # env steps per row
    seeds: int  # the lr axis (and trpo)
    random_score: float  # a uniformly random policy's mean return
    random_source: str
    platform: str = "cpu"
    throughput: tuple[float, str] = (0.0, "")  # measured env steps/s of the lr program (all rows)
    trpo_overrides: tuple[str, ...] = ()  # where the natural step cannot take the YAML layout
    epoch_seeds: int = 8  # the epochs axis: 30 epochs cost 3-7x an lr row, so 8 seeds fit the 2 h


_RANDOM = "a uniformly random policy's mean return"
_MEASURED = "1 core of the 2-core CPU, 384 rows, no evaluation, 2026-12-21"
ENVS: dict[str, EnvPlan] = {p.key: p for p in (
    EnvPlan("cartpole", "cartpole", "CartPole-v1", 100_000, 16, 21.64,
            f"{_RANDOM} (1000 episodes, conf/reference_scores.yaml)", throughput=(43_766.0, _MEASURED)),
    EnvPlan("acrobot", "gymnax:Acrobot-v1", "Acrobot-v1", 300_000, 16, -498.6,
            f"{_RANDOM} (1000 episodes, experiments/random_scores.py, 2026-12-21)", throughput=(122_887.0, _MEASURED)),
    EnvPlan("mountain_car_continuous", "mountain_car_continuous", "MountainCarContinuous-v0", 500_000, 16,
            -33.13, f"{_RANDOM} (1000 episodes, conf/reference_scores.yaml)", throughput=(177_333.0, _MEASURED)),
    EnvPlan("pendulum", "gymnax:Pendulum-v1", "Pendulum-v1", 500_000, 16, -1221.0,
            f"{_RANDOM} (1000 episodes, experiments/random_scores.py, 2026-12-21)", throughput=(152_553.0, _MEASURED)),
    # 10 updates of the brax layout's 2048 x 160 batch: what one GPU call holds for 75 rows
    EnvPlan("humanoid", "humanoid", "Humanoid (Brax, MJX)", 3_276_800, 3, 114.8,
            f"{_RANDOM} (16 episodes, conf/reference_scores.yaml)", platform="gpu",
            throughput=(951_882.0, "H100, 9 rows, 2026-12-13 (BENCHMARKS.md)"),
            # the natural step takes the whole batch, not GAE segments recomputed per minibatch:
            # the YAML's own alternative, one GAE per rollout (conf/env/humanoid.yaml)
            trpo_overrides=("unroll_length=0", "recompute_adv=false")),
)}
CPU_ENVS = tuple(k for k, p in ENVS.items() if p.platform == "cpu")

@dataclasses.dataclass(frozen=True)
class Program:
    """One compiled program of the study, as a ``paper.EnvJob`` (which trains and resumes it)."""

    plan: EnvPlan
    name: str  # lr | trpo | epochs<E>
    axis: str  # lr | reference | epochs
    epochs: int | None  # the epochs axis' value
    job: paper.EnvJob
    also_epochs: int = 0  # lr program: its first N seeds at FIXED_LR are the epochs axis' point at the YAML epochs


def yaml_epochs(p: EnvPlan) -> int:
    return config_lib.load([f"env={p.env}"]).static.epochs


COLLAPSE_FRACTION = 0.5


def collapse_thresholds(df: pd.DataFrame) -> dict[str, float]:
    """Per env, from its own scale: its random policy's mean return plus ``COLLAPSE_FRACTION``
    of the way from there to the best final return of any healthy row on the env. The random
    policy's return alone is no threshold where doing nothing beats acting at random
    (MountainCarContinuous: 0 against -33)."""
    out = {}
    for env, g in df.groupby("env", sort=False):
        lo = ENVS[env].random_score
        best = g.loc[(g["status"] == "ok") & np.isfinite(g["score"]), "score"].max()
        out[env] = lo + COLLAPSE_FRACTION * (best - lo) if np.isfinite(best) else lo
    return out


def threshold_text(env: str, threshold: float) -> str:
    """How ``collapse_thresholds`` set ``env``'s threshold, with its numbers."""
    lo = ENVS[env].random_score
    best = lo + (threshold - lo) / COLLAPSE_FRACTION
    return f"threshold {_num(threshold)}: random {_num(lo)}, best {_num(best)}"


def _num(x: float) -> str:
    if not np.isfinite(x):
        return "—"
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:,.0f}"
