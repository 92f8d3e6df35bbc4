"""The paper's comparisons, one command per table.

    python -m overlap_jax.paper SUITE [--budget-scale F] [--seeds N] [--out DIR] [--envs a,b]
                                      [--algos a,b] [--dry-run] [--summarize] [OVERRIDE ...]

SUITE is ``mujoco`` (Brax), ``dmc`` (MuJoCo Playground), ``classic`` (gymnax), ``box2d``
(Gymnasium's LunarLander-v3 and BipedalWalker-v3 through the host-env bridge; written under
``results/appendix/box2d``) or ``mujoco_v5`` (Gymnasium's -v5 MuJoCo tasks, the paper's own,
through the bridge with 16 worker processes: the GPU machine's cores). Each env of the
suite is ONE compiled program: its algorithms (x the entropy coefficients, for ``classic``) x
seeds are rows (``sweep.algo``), with the env's YAML layout and shared hyperparameters and each
algo's own values (its YAML's beta; for ``classic`` the beta the paper's table states). The paper
swept hyperparameters per method; this command does not: it runs each method at one setting.

The command is resumable: an env whose run finished is read back, one with a checkpoint is
continued, the others are trained, in the suite's order. Then it writes, under ``--out``
(default ``results/paper/SUITE``):

* ``<env>/run/``: the run directory (``metrics.csv``, ``eval.csv``, ``summary.json``, ...);
* ``scores.csv``: the per-seed final evaluation returns (deterministic and stochastic policy),
  one line per row, with the row's status (ok / failed / interrupted);
* ``report/``: ``overlap_jax.report`` over the suite's runs (RLiable IQM with 95% stratified
  bootstrap CIs, optimality gap, probability of improvement, learning curves);
* ``RESULTS.md``: per env, our IQM [95% CI] beside the paper's number; the Mean IQM across envs
  with its CI; each of the paper's claims with a verdict (holds at our budget / does not hold /
  inconclusive: the CIs overlap) and the budget and command behind every number.

``--summarize`` trains nothing and rewrites the outputs from the finished envs (e.g. after run
directories came back from a GPU machine); ``--dry-run`` prints the plan (envs, rows, steps, the
estimated wall time where a throughput was measured) and exits.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shlex
import shutil
import sys
import tempfile
from typing import Any, Callable, Collection, Sequence

import numpy as np
import pandas as pd
from matplotlib.ticker import EngFormatter
from rliable import library as rly

from overlap_jax.run import checkpoint, resume, runs, train
from overlap_jax.tools import report
from overlap_jax.core import surrogates
from overlap_jax.run import config as config_lib
from overlap_jax.core.options import ConfigError
from overlap_jax.envs import env_info
from overlap_jax.run.stats import iqm

# ---- the suites (data) ----------------------------------------------------------------------

PAPER_ALGOS = ("ppo", "trpo_kl", "btrpo", "bppo")
# Every loss-family id of the appendix tables, with the beta each table states for it.
APPENDIX_BETA = {"bppo": 0.0, "bppo_bc": 2.0, "bppo_kl": 0.1, "btrpo": 2.0, "ppo": 0.0, "ppo_chi2": 1.0,
                 "ppo_bc": 2.0, "ppo_js": 1.0, "ppo_jeffreys": 1.0, "ppo_kl": 1.0, "ppo_reverse_kl": 1.0,
                 "trpo_kl": 0.1, "wpo": 1.0}
LABELS = {"ppo": "PPO", "trpo_kl": "TRPO (trpo_kl)", "btrpo": "BTRPO", "bppo": "BPPO",
          "bppo_bc": "BPPO-BC", "bppo_kl": "BPPO-KL", "ppo_chi2": "PPO-chi2", "ppo_bc": "PPO-BC",
          "ppo_js": "PPO-JS", "ppo_jeffreys": "PPO-Jeffreys", "ppo_kl": "PPO-KL",
          "ppo_reverse_kl": "PPO-Reverse KL", "wpo": "WPO"}


@dataclasses.dataclass(frozen=True)
class Claim:
    """One of the paper's claims, checked on our numbers. ``kind`` ``best``: method ``a`` has
    the highest IQM on ``envs[0]`` (``mean``: the Mean IQM over the suite's envs); ``gt``: ``a``
    above ``b`` on each of ``envs`` (``()``: every env of the suite). Methods are report labels
    (the algo id, plus ``(key=value)`` where a suite sweeps a value)."""

    text: str
    kind: str
    a: str
    b: str = ""
    envs: tuple[str, ...] = ("mean",)


@dataclasses.dataclass(frozen=True)
class Suite:
    name: str
    title: str
    envs: tuple[str, ...]
    algos: tuple[str, ...]
    seeds: int
    steps: dict[str, int]  # env steps per seed, per env
    budget_note: str
    source_note: str
    paper: dict[str, dict[str, float]]  # env -> method key -> the paper's IQM
    claims: tuple[Claim, ...] = ()
    ent_coefs: tuple[float, ...] = ()  # swept entropy coefficients (classic); () = the env's YAML
    betas: dict[str, float] = dataclasses.field(default_factory=dict)  # per-algo beta; {} = YAMLs
    platform: str = "gpu"
    # measured env steps/s (all rows of the env's program together) for --dry-run estimates
    throughput: dict[str, tuple[float, str]] = dataclasses.field(default_factory=dict)
    overrides: tuple[str, ...] = ()  # for every env of the suite (before the command line's)
    out: str = ""  # default output directory; "" = results/paper/<name>
    # RESULTS.md's heading after the title: what the run is to the paper (a replication at its
    # budget, or not); the "paper IQM" column is then labelled with what it is
    heading: str = "the paper's comparison, re-run"
    paper_column: str = "paper IQM"
    # an env key may name a second program of an env at another budget (e.g. "cartpole_200k"):
    # its ``env=`` name, its fixed seed count (not --seeds) and a line for its section; such a
    # program is shown beside the paper's numbers but no claim reads it
    env_ids: dict[str, str] = dataclasses.field(default_factory=dict)
    env_seeds: dict[str, int] = dataclasses.field(default_factory=dict)
    env_notes: dict[str, str] = dataclasses.field(default_factory=dict)
    # the paper's spread per env and method: its table is then mean ± std across seeds (Procgen),
    # and each env's table adds our mean ± std beside our IQM [95% CI]
    paper_std: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)
    score_eval: str = "det"  # the final evaluation that scores a seed: det (the mode) | stoch
    mean_row: bool = True  # the "Mean IQM over envs" section (the paper's tables that have one)
    gpu_script: str = "experiments/gpu_paper.sh"  # the device calls that run a GPU suite
    # another suite whose table this one is set beside (its name) and env -> that suite's env:
    # RESULTS.md then compares the two tables' orderings (``ordering_section``)
    compare: str = ""
    compare_envs: dict[str, str] = dataclasses.field(default_factory=dict)


def env_id(suite: Suite, key: str) -> str:
    """The ``env=`` name of the suite's env ``key`` (the key itself unless it is an alias)."""
    return suite.env_ids.get(key, key)


def _cols(*rows: tuple[str, float, float, float, float]) -> dict[str, dict[str, float]]:
    """Paper table rows (env, PPO, TRPO, BTRPO, BPPO) -> {env: {algo: IQM}}."""
    return {env: dict(zip(PAPER_ALGOS, vals)) for env, *vals in rows}


_EARLY_FALLS = (
    "**{env} measures the start of learning at 10M steps.** Every method's final deterministic "
    "episodes end after about 110-135 of their 1000 steps (the 'over training' table below): the "
    "policies fall early, so the IQMs sit far under the paper's numbers, which are Gymnasium's "
    "task's anyway. brax.training publishes no tuned PPO layout for {env} (its example "
    "configurations train it with SAC, whose budget, {sac:,} steps, is our YAML's default "
    "total_steps); it runs here at Brax's generic PPO layout (2048 envs x 160 steps, gamma 0.97, "
    "conf/env/source/brax.yaml). The verdicts compare the methods there, not trained policies.")

MUJOCO = Suite(
    name="mujoco", title="MuJoCo (Brax, MJX backend)",
    envs=("ant", "halfcheetah", "hopper", "humanoid", "inverted_pendulum", "walker2d"),
    algos=PAPER_ALGOS, seeds=9, steps={e: 10_000_000 for e in (
        "ant", "halfcheetah", "hopper", "humanoid", "inverted_pendulum", "walker2d")},
    budget_note="10M env steps per seed: the budget the paper's Humanoid figure states (its MuJoCo "
                "table states none).",
    source_note="Brax's MJX ports of the MuJoCo tasks, not Gymnasium's -v5 tasks the paper ran: "
                "the dynamics, rewards, termination and episode lengths differ, so the two columns "
                "are not on one scale; compare the orderings, not the numbers.",
    paper=_cols(("ant", 1470.8, 816.7, 1169.1, 1293.9), ("halfcheetah", 3451.3, 2819.2, 3299.2, 3856.3),
                ("hopper", 617.5, 913.2, 928.9, 1321.6), ("humanoid", 147.5, 204.9, 110.2, 1099.2),
                ("inverted_pendulum", 977.4, 992.8, 979.6, 997.0), ("walker2d", 1765.4, 1076.7, 1397.0, 2697.3)),
    claims=(Claim("BPPO has the best Mean IQM over the six tasks (1877.5 vs PPO 1405.0)", "best", "bppo"),
            Claim("BPPO beats PPO on Humanoid by a wide margin (1099.2 vs 147.5)", "gt", "bppo", "ppo", ("humanoid",)),
            Claim("BPPO has the best IQM on Walker2d (2697.3)", "best", "bppo", envs=("walker2d",)),
            Claim("BPPO has the best IQM on Hopper (1321.6)", "best", "bppo", envs=("hopper",)),
            Claim("PPO has the best IQM on Ant (1470.8)", "best", "ppo", envs=("ant",)),
            Claim("BTRPO beats TRPO on Ant, HalfCheetah, Hopper and Walker2d", "gt", "btrpo", "trpo_kl",
                  ("ant", "halfcheetah", "hopper", "walker2d"))),
    # measured at the rows the plan runs (an 18-row half of a 36-row env: --algos); a 36-row
    # program was slower per step on ant (667k against 735k, 2026-12-24)
    throughput={"humanoid": (540_503.0, "H100, 18 rows, 2026-12-21 (its summary.json)"),
                "ant": (734_646.0, "H100, 18 rows, 2026-12-24 (its summary.json)"),
                "inverted_pendulum": (2_677_321.0, "H100, 36 rows, 2026-12-24 (its summary.json)"),
                "hopper": (896_099.0, "H200, 18 rows, 2026-12-24 (the slower half's summary.json)"),
                "walker2d": (436_295.0, "H200, 18 rows, 2026-12-24 (its summary.json)"),
                "halfcheetah": (221_008.0, "H100, 9 rows, 2026-12-24 (the slowest of three one-algo calls)")},
    env_notes={"ant": (
        "**Ant measures the early phase at 10M steps, not trained walkers.** Brax's ant pays about 1 "
        "per step for staying healthy, so a deterministic policy that stands scores close to its "
        "episode length: every method's first evaluation is a standing policy (the 'over training' "
        "table below: first det eval ≈ its episode length). As the policies start to move, their "
        "training and stochastic returns rise and their deterministic episodes shorten, so the final "
        "deterministic score falls for every method; its ranking rests on that transition. Our PPO "
        "also trails brax.training's PPO on ant: 639.2 ± 82.2 against 788.5 ± 77.9 (3 seeds each, "
        "deterministic evaluation at 6M steps, H100, 2026-12-14, BENCHMARKS.md); brax's PPO has not "
        "been run at this 10M layout."),
        "halfcheetah": (
        "**BTRPO's trust region gives way where all envs reset together.** HalfCheetah never "
        "terminates, so Brax's 2048 envs truncate in lockstep at steps 1000, 2000, ...: inside updates "
        "7 and 13 of the 160-step rollouts. There BTRPO's policy moves far: the median KL(old || new) "
        "across its 9 seeds is 2.49 and 4.99 (Bhattacharyya coefficient 0.92 and 0.71, mean ratio 0.74 "
        "at update 13), against 0.045 at its other updates; every seed's largest KL is over 0.5, seven "
        "of them at update 7 or 13. PPO's and trpo_kl's KL stay at 0.013-0.036 at those updates as at "
        "the others. A reading, not a test: BTRPO's per-sample objective 2qA - beta (1 - q)^2 is "
        "largest at q = 1 + A/beta, so with beta 1 and normalised advantages every sample with "
        "A <= -1 is pulled to r = 0 (the penalty stays bounded there), where PPO's clip stops at "
        "1 - eps and the KL penalty's optimum stays above r = 0; the reset updates' batch holds a "
        "cluster of start states the policy can move on its own. BTRPO's final IQM is about half PPO's and "
        "trpo_kl's here (the ratio figure below shows the spikes)."),
        "hopper": _EARLY_FALLS.format(env="hopper", sac=6_553_600),
        "walker2d": _EARLY_FALLS.format(env="walker2d", sac=7_864_320)},
)

DMC = Suite(
    name="dmc", title="DM Control (MuJoCo Playground, MJX)",
    envs=("cartpole_swingup", "cheetah_run", "hopper_hop", "walker_walk", "humanoid_walk"),
    algos=PAPER_ALGOS, seeds=9, steps={e: 10_000_000 for e in (
        "cartpole_swingup", "cheetah_run", "hopper_hop", "walker_walk", "humanoid_walk")},
    budget_note="10M env steps per seed, the MuJoCo suite's budget: the paper states no DM Control "
                "budget, and Playground's own PPO runs 60M; 10M x 36 rows per task is what one GPU "
                "session can hold for five tasks. At Playground's layout (2048 envs x 480 steps, "
                "983,040 env steps a batch) that is 10 updates: these scores measure early learning, "
                "and where they sit far below the paper's (cartpole_swingup: 75-220 against ~800 for "
                "the four methods) the paper trained longer or with another layout, which it does not "
                "state. The paper's levels are not reproduced here; only the order of the methods at this "
                "budget is compared.",
    source_note="MuJoCo Playground's MJX ports of the dm_control tasks, not dm_control itself: "
                "rewards are on the same 0-1000 scale but the physics and resets differ.",
    env_notes={"cartpole_swingup": (
        "**BPPO's policy widens until its deterministic action is stuck.** At the shared clip_eps "
        "0.3, BPPO's q in [0.7, 1.3] lets r reach [0.49, 1.69], a wider region than PPO's [0.7, 1.3]. "
        "With 16 epochs of 32 minibatches at lr 1e-3 its first update moves the policy far (medians "
        "over the 9 seeds in `run-ppo+bppo/metrics.csv`: KL 1.13 against PPO's 0.031), and its "
        "entropy climbs from 2.3 after the first update to 8.6 after the tenth while PPO's stays "
        "at 1.0-1.2. The deterministic policy (the squashed mean) scores 75-77 on most seeds at "
        "every evaluation from the second on (7 of 9 at the last), while BPPO's stochastic "
        "evaluation and training returns stay near 100. The paper's BPPO here is 778.7 at a "
        "budget and clip range it does not state; at this one BPPO ranks last."),
    },
    throughput={"cartpole_swingup": (2_375_657.0, "H200, 18 rows, 2026-12-24 (the slower half's summary.json)")},
    paper={"cartpole_swingup": {"ppo": 806.21, "btrpo": 799.39, "trpo_kl": 804.93, "bppo": 778.72},
           "cheetah_run": {"ppo": 513.10, "btrpo": 441.62, "trpo_kl": 429.83, "bppo": 513.22},
           "hopper_hop": {"ppo": 0.91, "btrpo": 0.69, "trpo_kl": 0.57, "bppo": 13.23},
           "humanoid_walk": {"ppo": 1.98, "btrpo": 1.88, "trpo_kl": 1.47, "bppo": 2.10},
           "walker_walk": {"ppo": 656.94, "btrpo": 626.75, "trpo_kl": 550.04, "bppo": 673.23}},
    claims=(Claim("BPPO has the best Mean IQM over the five tasks (396.10 vs PPO 395.83)", "best", "bppo"),
            Claim("BTRPO beats TRPO on all five tasks", "gt", "btrpo", "trpo_kl", ()),
            Claim("BPPO's large gain on hopper_hop (13.23 vs PPO 0.91)", "gt", "bppo", "ppo", ("hopper_hop",)),
            Claim("PPO has the best IQM on cartpole_swingup (806.21)", "best", "ppo", envs=("cartpole_swingup",))),
)

_CLASSIC_ALGOS = tuple(APPENDIX_BETA)


def _appendix(*rows: tuple[str, float, float]) -> dict[str, float]:
    """Appendix table rows (algo id, IQM at entropy 0, IQM at entropy 0.01) -> {method key: IQM}."""
    out = {}
    for algo, e0, e1 in rows:
        out[f"{algo} (ent_coef=0)"], out[f"{algo} (ent_coef=0.01)"] = e0, e1
    return out


# the appendix table has one CartPole column; both our budgets sit beside it
_CARTPOLE_PAPER = _appendix(("bppo", 383.85, 448.21), ("bppo_bc", 458.66, 492.09), ("bppo_kl", 480.47, 482.86),
                          ("btrpo", 490.21, 483.43), ("ppo", 487.00, 477.38), ("ppo_chi2", 491.66, 482.37),
                          ("ppo_bc", 489.57, 489.09), ("ppo_js", 465.42, 462.86), ("ppo_jeffreys", 462.69, 482.52),
                          ("ppo_kl", 485.52, 483.01), ("ppo_reverse_kl", 460.91, 469.60),
                          ("trpo_kl", 488.66, 480.65), ("wpo", 462.32, 440.34))

CLASSIC = Suite(
    name="classic", title="Classic control (gymnax)",
    envs=("cartpole", "cartpole_200k", "mountain_car_continuous", "frozen_lake"),
    algos=_CLASSIC_ALGOS, seeds=16,
    steps={"cartpole": 40_960, "cartpole_200k": 200_000, "mountain_car_continuous": 1_000_000,
           "frozen_lake": 500_000},
    budget_note="The appendix states no budget for these tables. Ours: CartPole-v1 40,960 env steps "
                "(160 updates), where the methods do not all saturate (measured: see its section), "
                "and the env YAML's 200k beside it (`cartpole_200k`, 4 seeds, saturated); "
                "MountainCarContinuous-v0 1M, the budget its ablation section states; FrozenLake-v1 "
                "500k (the env YAMLs' budgets).",
    source_note="gymnax's ports of the Gymnasium tasks (CartPole-v1, MountainCarContinuous-v0, "
                "FrozenLake-v1 4x4 slippery): the same dynamics and rewards. wpo's closed-form W2 "
                "needs Gaussian policies, so it runs on MountainCarContinuous only (the paper also "
                "lists it for CartPole and FrozenLake without saying how).",
    paper={
        "cartpole": _CARTPOLE_PAPER, "cartpole_200k": _CARTPOLE_PAPER,
        "mountain_car_continuous": _appendix(
            ("bppo", -14.05, 91.77), ("bppo_bc", -14.30, -14.14), ("bppo_kl", -14.13, 38.98),
            ("btrpo", -14.16, -14.19), ("ppo", -14.07, -13.94), ("ppo_chi2", -14.30, -14.26),
            ("ppo_bc", -14.08, -14.24), ("ppo_js", -14.12, -14.29), ("ppo_jeffreys", -14.12, -14.25),
            ("ppo_kl", -14.22, -14.32), ("ppo_reverse_kl", -14.00, -14.33), ("trpo_kl", -14.08, -14.14),
            ("wpo", -14.30, -14.16)),
        "frozen_lake": _appendix(("bppo", 0.13, 0.15), ("bppo_bc", 0.08, 0.07), ("bppo_kl", 0.16, 0.15),
                                 ("btrpo", 0.09, 0.08), ("ppo", 0.13, 0.14), ("ppo_chi2", 0.06, 0.06),
                                 ("ppo_bc", 0.08, 0.08), ("ppo_js", 0.13, 0.12), ("ppo_jeffreys", 0.06, 0.05),
                                 ("ppo_kl", 0.07, 0.07), ("ppo_reverse_kl", 0.06, 0.06), ("trpo_kl", 0.13, 0.12),
                                 ("wpo", 0.09, 0.08)),
    },
    env_ids={"cartpole_200k": "cartpole"}, env_seeds={"cartpole_200k": 4},
    env_notes={
        "cartpole": "CartPole-v1 at 40,960 env steps per seed (160 updates of 8 envs x 32 steps, the "
                    "YAML's layout and its annealed lr schedule over this budget). The budget was chosen "
                    "from the 200k run's evaluations (`cartpole_200k/run/eval.csv`, 4 seeds per method): "
                    "at 39,936 steps the 24 methods' median returns range from 105 to 500 and the "
                    "fraction of seeds at >= 475 from 0 to 1, while from 100k on every method but btrpo "
                    "at entropy 0 is at 500 on (nearly) every seed. The paper's claim for this env is "
                    "tested here.",
        "cartpole_200k": "CartPole-v1 at the env YAML's 200k env steps per seed, 4 seeds (run "
                         "2026-12-17): every method but btrpo at entropy 0 ends at 500 on every seed, "
                         "so this budget ranks nothing; kept as the budget row beside the paper's "
                         "numbers. No claim reads it.",
        "mountain_car_continuous": "results/beyond (1M steps, 4 seeds, the same YAML at ent_coef "
                                   "0.01 but beta 1 for btrpo and trpo_kl) has ppo and bppo at 93.45 "
                                   "and 93.46: both solve the task there, where the paper's PPO "
                                   "is at -13.94.",
    },
    claims=(Claim("MountainCarContinuous: BPPO with entropy 0.01 has the best IQM (91.77; most others "
                  "near -14)", "best", "bppo (ent_coef=0.01)", envs=("mountain_car_continuous",)),
            Claim("MountainCarContinuous: BPPO (entropy 0.01) beats PPO (entropy 0.01)", "gt",
                  "bppo (ent_coef=0.01)", "ppo (ent_coef=0.01)", ("mountain_car_continuous",)),
            Claim("CartPole: BPPO-BC with entropy 0.01 has the best IQM (492.09)", "best",
                  "bppo_bc (ent_coef=0.01)", envs=("cartpole",)),
            Claim("FrozenLake: BPPO-KL without entropy has the best IQM (0.16)", "best",
                  "bppo_kl (ent_coef=0)", envs=("frozen_lake",))),
    ent_coefs=(0.0, 0.01), betas=APPENDIX_BETA, platform="cpu",
    throughput={"cartpole_200k": (20_891.0, "this CPU, 96 rows, 2026-12-17 (the run's summary.json)"),
                "mountain_car_continuous": (177_333.0, "1 core of this CPU, 384 rows of the same YAML, "
                                            "2026-12-21 (experiments/robustness.py)")},
)

BOX2D = Suite(
    name="box2d", title="Box2D (Gymnasium, stepped on the host)",
    envs=("lunar_lander", "bipedal_walker"),
    algos=_CLASSIC_ALGOS, seeds=4,
    steps={"lunar_lander": 153_600, "bipedal_walker": 40_960},
    budget_note="The appendix states no budget for these tables. Ours is what this 2-core CPU runs in "
                "about an hour for both tables (LunarLander-v3 153,600 env steps per seed = 75 updates "
                "of 8 envs x 256 steps, BipedalWalker-v3 40,960 = 20 updates): far below what these tasks usually get (about 1M for "
                "LunarLander, several M for BipedalWalker), so the numbers are early-training "
                "returns, not the paper's asymptotic ones.",
    source_note="Gymnasium's own LunarLander-v3 and BipedalWalker-v3 (Box2D), stepped in this "
                "process through the host-env bridge (docs/envs.md): the paper's tasks themselves. "
                "wpo's closed-form W2 needs Gaussian policies, so it runs on BipedalWalker only "
                "(the paper also lists it for LunarLander without saying how). Evaluation: 5 "
                "episodes per seed and policy every 25 updates (51,200 env steps) and at the end; "
                "the final deterministic return is scored.",
    paper={
        "lunar_lander": _appendix(
            ("bppo", 186.72, 162.82), ("bppo_bc", 116.64, 125.03), ("bppo_kl", 166.01, 149.15),
            ("btrpo", 126.32, 125.47), ("ppo", 174.80, 185.00), ("ppo_chi2", 80.63, 74.13),
            ("ppo_bc", 115.07, 120.76), ("ppo_js", 127.31, 132.25), ("ppo_jeffreys", 81.16, 75.95),
            ("ppo_kl", 108.63, 104.31), ("ppo_reverse_kl", 102.18, 102.92), ("trpo_kl", 37.85, 72.12),
            ("wpo", 118.14, 119.18)),
        "bipedal_walker": _appendix(
            ("bppo", 93.86, 193.63), ("bppo_bc", -34.37, -46.37), ("bppo_kl", 149.56, 148.20),
            ("btrpo", -56.09, -51.99), ("ppo", 100.91, 99.19), ("ppo_chi2", -46.46, -51.62),
            ("ppo_bc", -41.26, -51.87), ("ppo_js", -10.44, 26.94), ("ppo_jeffreys", -49.78, -54.82),
            ("ppo_kl", -45.94, -41.12), ("ppo_reverse_kl", -45.22, -43.17), ("trpo_kl", -5.70, -15.01),
            ("wpo", -54.56, -78.62)),
    },
    claims=(Claim("LunarLander: BPPO without entropy has the best IQM (186.72)", "best",
                  "bppo (ent_coef=0)", envs=("lunar_lander",)),
            Claim("LunarLander: BPPO (entropy 0) beats PPO (entropy 0)", "gt", "bppo (ent_coef=0)",
                  "ppo (ent_coef=0)", ("lunar_lander",)),
            Claim("BipedalWalker: BPPO with entropy 0.01 has the best IQM (193.63)", "best",
                  "bppo (ent_coef=0.01)", envs=("bipedal_walker",)),
            Claim("BipedalWalker: BPPO (entropy 0.01) beats PPO (entropy 0.01)", "gt",
                  "bppo (ent_coef=0.01)", "ppo (ent_coef=0.01)", ("bipedal_walker",))),
    ent_coefs=(0.0, 0.01), betas=APPENDIX_BETA, platform="cpu",
    overrides=("eval_episodes=5", "eval_every=25", "progress=true"), out=os.path.join("results", "appendix", "box2d"),
    heading="an early-training budget beside the paper's numbers (not a replication)",
    paper_column="paper IQM (its budget, unstated)",
)

_V5 = {e: f"{e}_v5" for e in MUJOCO.envs}

MUJOCO_V5 = Suite(
    name="mujoco_v5", title="MuJoCo -v5 (Gymnasium's tasks, envpool's C++ ports, stepped on the host)",
    envs=tuple(_V5.values()), algos=PAPER_ALGOS, seeds=9, steps={e: 1_000_000 for e in _V5.values()},
    budget_note="1M env steps per seed, the usual budget of Gymnasium's MuJoCo benchmarks (the paper's "
                "table states none; its Humanoid figure runs 10M): each env's 36 rows step on the "
                "host, so a program is hours of CPU (the plan's estimates: --dry-run).",
    source_note="Gymnasium's own -v5 MuJoCo tasks, the paper's, stepped by envpool 1.2.5's C++ "
                "ports of them (the same models and rules: their transitions equal Gymnasium's, "
                "tests/test_envpool.py); the numbers are on the paper's scale. The layout is the "
                "Gymnasium source's (SB3's PPO defaults: 8 envs x 256 steps, 10 epochs of 32 "
                "minibatches), not the paper's, which it does not state.",
    paper={_V5[e]: v for e, v in MUJOCO.paper.items()},
    claims=tuple(dataclasses.replace(c, envs=tuple(_V5.get(e, e) for e in c.envs)) for c in MUJOCO.claims),
    platform="cpu",
    heading="at 1M env steps per seed (the paper's table states no budget)",
    # 3 updates of each 36-row program on the 2-core CPU, 2026-12-24, while hopper_v5's program
    # trained beside them (so about half of an idle machine's rate)
    throughput={e: (sps, "2-core CPU, 36 rows, 3 updates beside another run, 2026-12-24") for e, sps in (
        ("inverted_pendulum_v5", 25_467.0), ("walker2d_v5", 9_717.0), ("halfcheetah_v5", 7_928.0),
        ("ant_v5", 2_180.0), ("humanoid_v5", 1_629.0))},
    compare="mujoco", compare_envs={v: k for k, v in _V5.items()},
)

_PROCGEN = (("coinrun", (8.13, 1.29), (9.20, 0.40), (4.87, 4.69), (8.53, 0.23)),
            ("heist", (1.87, 1.40), (0.67, 0.46), (0.67, 0.46), (1.87, 1.40)),
            ("jumper", (4.67, 0.23), (4.80, 1.06), (5.73, 0.31), (5.87, 1.80)),
            ("ninja", (6.27, 1.40), (7.07, 1.01), (4.27, 0.50), (6.27, 2.20)))
"""The paper's Procgen (easy) table: (env, then (mean, std across 3 seeds) of PPO, TRPO-KL,
BTRPO-BC (our ``btrpo``: SPEC's table) and BPPO)."""

PROCGEN = Suite(
    name="procgen", title="Procgen (easy mode; gym3's batched C++ envs, stepped on the host)",
    envs=tuple(e for e, *_ in _PROCGEN), algos=PAPER_ALGOS, seeds=3,
    steps={e: 25_000_000 for e, *_ in _PROCGEN},
    budget_note="25M env steps per seed, the paper's, with 3 seeds as the paper's table.",
    source_note="procgen-mirror 0.10.7 (Procgen 0.10.7's C++ games), easy mode, 200 training levels "
                "from level 0 (the paper says \"standard easy-mode configuration\": Cobbe et al.'s). "
                "Training returns are on those 200 levels; the score is the final stochastic-policy "
                "evaluation on the full level distribution (unseen levels), which the paper does not "
                "say it used (its column may be training return). The layout is Cobbe et al. 2020's PPO "
                "(64 envs x 256 steps, 3 epochs of 8 minibatches, lr 5e-4, gamma 0.999), with an IMPALA "
                "CNN per network (actor and critic not shared) and no reward normalisation.",
    paper={e: dict(zip(PAPER_ALGOS, (m for m, _ in vals))) for e, *vals in _PROCGEN},
    paper_std={e: dict(zip(PAPER_ALGOS, (sd for _, sd in vals))) for e, *vals in _PROCGEN},
    claims=(Claim("BPPO improves over PPO on coinrun (8.53 vs 8.13)", "gt", "bppo", "ppo", ("coinrun",)),
            Claim("BPPO has the best return on jumper (5.87)", "best", "bppo", envs=("jumper",)),
            Claim("TRPO-KL has the best return on coinrun (9.20)", "best", "trpo_kl", envs=("coinrun",)),
            Claim("TRPO-KL has the best return on ninja (7.07)", "best", "trpo_kl", envs=("ninja",))),
    # 1525 updates in chunks of 25 (12 rows x 25 x 16,384 = 4.9M env steps between checkpoints
    # and stop requests), so that a device call's SIGTERM is honoured well inside its 10 minutes
    overrides=("progress=true", "updates_per_chunk=25"), score_eval="stoch", mean_row=False,
    heading="the paper's comparison at its budget (3 seeds)", gpu_script="experiments/gpu_procgen.sh",
    paper_column="paper mean ± std",
)

SUITES: dict[str, Suite] = {s.name: s for s in (MUJOCO, DMC, CLASSIC, BOX2D, MUJOCO_V5, PROCGEN)}


# ---- planning -------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class EnvJob:
    """One env of a suite: its program's overrides, run directory and what is there now."""

    env: str
    algos: tuple[str, ...]
    overrides: tuple[str, ...]
    run_dir: str
    rows: int
    steps: int  # env steps per row
    status: str  # finished | resume | new | incomplete


def env_algos(suite: Suite, env: str, algos: Sequence[str] | None = None) -> tuple[str, ...]:
    """The suite's algos (or those of ``algos``) that ``env`` can train (wpo needs continuous
    actions), in the suite's order."""
    chosen = suite.algos if algos is None else tuple(algos)
    return tuple(a for a in suite.algos if a in chosen and not (surrogates.get(a).continuous_only
                                                               and env_info(env_id(suite, env)).discrete))


def env_overrides(suite: Suite, env: str, algos: Sequence[str], seeds: int, scale: float,
                  extra: Sequence[str] = ()) -> tuple[str, ...]:
    """The command-line overrides of ``env``'s program (``extra`` last, so it wins)."""
    steps = max(1, int(round(suite.steps[env] * scale)))
    out = [f"env={env_id(suite, env)}", f"seeds={suite.env_seeds.get(env, seeds)}", f"total_steps={steps}", f"sweep.algo=[{','.join(algos)}]"]
    if suite.ent_coefs:
        out.append("sweep.ent_coef=[" + ",".join(f"{e:g}" for e in suite.ent_coefs) + "]")
    out += [f"algo_hyper.{a}.beta={suite.betas[a]:g}" for a in algos if a in suite.betas]
    return tuple(out) + suite.overrides + tuple(extra)


def job_status(run_dir: str) -> str:
    """What ``run_dir`` holds: ``finished`` (a summary of a run that was not interrupted),
    ``resume`` (a checkpoint to continue from), ``incomplete`` (a directory without either) or
    ``new`` (no directory)."""
    if os.path.isfile(os.path.join(run_dir, "summary.json")):
        s = runs.read_summary(run_dir)
        if not s.get("interrupted"):
            return "finished"
    if os.path.isdir(run_dir) and checkpoint.latest(run_dir) is not None:
        return "resume"
    return "incomplete" if os.path.isdir(run_dir) else "new"


def run_dir_name(suite: Suite, env: str, algos: Sequence[str]) -> str:
    """``run`` for the env's whole program; ``run-a+b`` for a program of some of its algos (an
    env split over several calls): the env's results are then read from all of them."""
    return "run" if tuple(algos) == env_algos(suite, env) else "run-" + "+".join(algos)


def plan(suite: Suite, out: str, envs: Sequence[str] | None = None, algos: Sequence[str] | None = None,
         seeds: int | None = None, scale: float = 1.0, extra: Sequence[str] = ()) -> list[EnvJob]:
    """The programs to train: the suite's envs (or ``envs``, in the suite's order), each with the
    suite's algos (or ``algos``); ``ConfigError`` for an env or algo the suite does not have,
    before anything trains."""
    chosen = suite.envs if envs is None else tuple(envs)
    for e in chosen:
        if e not in suite.envs:
            raise ConfigError(f"the {suite.name} suite has no env {e!r}; its envs: {', '.join(suite.envs)}")
    for a in algos or ():
        if a not in suite.algos:
            raise ConfigError(f"the {suite.name} suite has no algo {a!r}; its algos: {', '.join(suite.algos)}")
    _check_number(scale, "--budget-scale")
    seeds = suite.seeds if seeds is None else seeds
    jobs = []
    for env in (e for e in suite.envs if e in chosen):
        job = _job(suite, out, env, env_algos(suite, env, algos), seeds, scale, extra)
        split = _split_runs(suite, out, env, job.algos, seeds, scale, extra) if job.status == "new" else None
        jobs += split or [job]
    return jobs


def _split_runs(suite: Suite, out: str, env: str, ids: Sequence[str], seeds: int, scale: float,
                extra: Sequence[str]) -> list[EnvJob] | None:
    """The programs of some algos each (``run-a+b``: an env split over several calls, e.g. by
    ``--algos``) that hold algos of ``ids``, plus one program (``run-c+d``) of the algos none of
    them holds; None if there are none, so the env's whole program is planned instead (never a
    second copy of an algo already trained)."""
    d = os.path.join(out, env)
    names = sorted(x for x in os.listdir(d) if x.startswith("run-")) if os.path.isdir(d) else []
    jobs = [_job(suite, out, env, n[len("run-"):].split("+"), seeds, scale, extra, os.path.join(d, n)) for n in names]
    jobs = [j for j in jobs if set(j.algos) & set(ids)]
    held = {a for j in jobs for a in j.algos}
    rest = [a for a in ids if a not in held]
    if jobs and rest:
        jobs.append(_job(suite, out, env, rest, seeds, scale, extra,
                         os.path.join(d, "run-" + "+".join(rest))))
    return jobs or None


def _job(suite: Suite, out: str, env: str, ids: Sequence[str], seeds: int, scale: float,
         extra: Sequence[str], run_dir: str | None = None) -> EnvJob:
    rd = run_dir or os.path.join(out, env, run_dir_name(suite, env, ids))
    rows = len(ids) * max(1, len(suite.ent_coefs)) * suite.env_seeds.get(env, seeds)
    steps = max(1, int(round(suite.steps[env] * scale)))
    return EnvJob(env, tuple(ids), env_overrides(suite, env, ids, seeds, scale, extra), rd, rows, steps,
                  job_status(rd))


def discover(suite: Suite, out: str, seeds: int | None = None, scale: float = 1.0,
             extra: Sequence[str] = ()) -> list[EnvJob]:
    """Every program found under ``out`` (``<env>/run*``), each with the algos its config
    holds; an env with none found gets the plan's job (status ``new``)."""
    seeds = suite.seeds if seeds is None else seeds
    jobs = []
    for env in suite.envs:
        d = os.path.join(out, env)
        found = sorted(x for x in os.listdir(d) if x.startswith("run")) if os.path.isdir(d) else []
        for name in found:
            rd = os.path.join(d, name)
            ids = resume.read_run_config(rd).static.algo_ids
            jobs.append(_job(suite, out, env, ids, seeds, scale, extra, rd))
        if not found:
            jobs.append(_job(suite, out, env, env_algos(suite, env), seeds, scale, extra))
    return jobs


def job_seeds(suite: Suite, job: EnvJob) -> int:
    """Seeds per method of ``job``'s program."""
    return job.rows // max(1, len(job.algos) * max(1, len(suite.ent_coefs)))


def _check_number(x: float, name: str) -> None:
    if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
        raise ConfigError(f"{name} must be a positive number, got {x!r}")


COMPILE_S = 60.0  # a paper program's compile on the H100 (31-66 s measured, 2026-12-21/24)


def estimate_s(suite: Suite, job: EnvJob) -> float | None:
    """The job's wall time in seconds (training at the measured throughput, plus ``COMPILE_S``),
    or None where its env's throughput was not measured. A throughput is per program: a job of
    another row count is scaled linearly by rows. GPU programs beat that scaling with more rows
    (they fill the card better) and fall short of it with fewer, so the estimate errs long for a
    job of more rows than measured and short for one of fewer."""
    if job.env not in suite.throughput:
        return None
    sps, _ = suite.throughput[job.env]
    return job.rows * job.steps / sps + COMPILE_S


def check_call_limit(suite: Suite, jobs: Sequence[EnvJob], limit_s: float, margin: float = 0.9) -> None:
    """``ConfigError`` (one line) where the programs still to train cannot finish within
    ``margin`` of ``limit_s`` (a device call's time): split the env with --algos, or give it a
    call of its own. Jobs without a measured throughput pass, with no promise."""
    todo = [j for j in jobs if j.status in ("new", "resume", "incomplete")]
    est = [(j, estimate_s(suite, j)) for j in todo]
    total = sum(e for _, e in est if e is not None)
    if total > margin * limit_s:
        parts = ", ".join(f"{j.env} {len(j.algos)} algos x {job_seeds(suite, j)} seeds ~{e:.0f} s"
                          for j, e in est if e is not None)
        raise ConfigError(f"the programs to train need ~{total:.0f} s ({parts}) against a call limit of "
                          f"{limit_s:.0f} s (x{margin} margin); train fewer envs, or split an env with --algos")


def describe(suite: Suite, jobs: Sequence[EnvJob]) -> str:
    """The plan as text: per env its rows, steps and status, and the wall time estimated from
    a measured throughput where the suite has one."""
    envs = len({j.env for j in jobs})
    shape = "one program each" if envs == len(jobs) else f"{len(jobs)} programs"
    lines = [f"{suite.title}: {envs} env(s), {shape} ({suite.platform})"]
    for j in jobs:
        total = j.rows * j.steps
        est = ""
        if j.env in suite.throughput:
            sps, where = suite.throughput[j.env]
            est = (f", ~{total / sps / 60:.1f} min of training at {sps:,.0f} steps/s ({where}); "
                   f"~{estimate_s(suite, j):.0f} s with compile")
        ent = f" x {len(suite.ent_coefs)} entropies" if suite.ent_coefs else ""
        seeds = job_seeds(suite, j)
        lines.append(f"  {j.env}: {len(j.algos)} algos{ent} x {seeds} seeds = {j.rows} rows x "
                     f"{j.steps:,} steps = {total:,} env steps [{j.status}]{est}")
        lines.append(f"    python -m overlap_jax.train {' '.join(j.overrides)} run_dir={j.run_dir}")
    return "\n".join(lines)


# ---- training -------------------------------------------------------------------------------


def train_env(job: EnvJob, log: Callable[[str], None] = print, restart: bool = False,
              edge: runs.Boundary | None = None) -> dict[str, Any]:
    """Train (or continue, or read back) one env's program; returns its summary. ``edge`` (the
    command line's boundary) learns the run directory, where a failure's error.log goes."""
    edge = edge or runs.Boundary()

    if job.status in ("finished", "resume"):
        _check_same_program(job)
    if job.status == "finished":
        log(f"{job.env}: finished, read back from {job.run_dir}")
        return runs.read_summary(job.run_dir)
    if job.status == "resume":
        log(f"{job.env}: continuing {job.run_dir} from its checkpoint")
        edge.run_dir = job.run_dir
        return train.run(resume.resume_config(job.run_dir), job.run_dir, log=log, resume=True)
    if job.status == "incomplete" and not restart:
        raise ConfigError(f"{job.run_dir} holds an unfinished run without a checkpoint (e.g. brought "
                          f"back without it); pass --restart to train {job.env} again from the start")
    cfg = config_lib.load(list(job.overrides) + [f"run_dir={job.run_dir}"]
                          + (["overwrite=true"] if job.status == "incomplete" else []))
    log(f"{job.env}: training {job.rows} rows x {job.steps:,} steps")
    edge.run_dir = runs.prepare(cfg)
    return train.run(cfg, edge.run_dir, log=log)


def _check_same_program(job: EnvJob) -> None:
    """A run directory found under --out must be the program the plan asks for (same static
    config, rows and per-algo values); else one line says which settings differ."""
    saved = resume.read_run_config(job.run_dir)
    want = config_lib.load(list(job.overrides))
    fields = [f for f in ("static", "hyper", "seeds", "seed", "sweep", "algo_hyper")
              if getattr(saved, f) != getattr(want, f)]
    if fields:
        raise ConfigError(f"{job.run_dir} was trained with other settings ({', '.join(fields)} differ "
                          f"from this command's); use another --out, or remove that directory")


# ---- scores and statistics ------------------------------------------------------------------


def load_finished(jobs: Sequence[EnvJob], eval: str = "det", aliases: Collection[str] = ()) -> list:
    """``report.load`` of the finished envs' run directories, one ``Results`` per program set: an
    alias key (an env again at another budget) is loaded on its own, since loaded together the
    runs of one env would be told apart by their differing settings in every method's label."""
    done = [j for j in jobs if j.status == "finished"]
    groups = [[j for j in done if j.env not in aliases]] + [[j for j in done if j.env == k] for k in sorted(aliases)]
    return [report.load([j.run_dir for j in g], eval) for g in groups if g]


def collect_scores(jobs: Sequence[EnvJob], eval: str = "det", aliases: Collection[str] = (),
                   loaded: Sequence | None = None):
    """``report.load`` over the finished envs' run directories, with each row's ``status``
    (ok / failed: the NaN guard froze it / interrupted) added. Empty without finished envs.
    ``aliases``: the suite keys that name an env again at another budget (``Suite.env_ids``);
    ``loaded``: ``load_finished``'s results where the caller has them already."""
    done = [j for j in jobs if j.status == "finished"]
    if not done:
        return pd.DataFrame(columns=["env", "algo", "method", "row", "seed", "eval_det", "eval_det_last5",
                                     "eval_stoch", "final_return", "score", "status"])
    loaded = load_finished(jobs, eval, aliases) if loaded is None else loaded
    scores = pd.concat([r.scores for r in loaded], ignore_index=True)
    evals = pd.concat([r.evals for r in loaded], ignore_index=True)
    # a score one evaluation cannot flip, and how far each seed's evaluations moved
    scores["eval_det_last5"] = _per_row(evals, scores, "return_det", lambda x: float(x.tail(LAST_EVALS).mean()))
    scores["first_det"] = _per_row(evals, scores, "return_det", "first")
    scores["first_len"] = _per_row(evals, scores, "length_det", "first")
    scores["last_len"] = _per_row(evals, scores, "length_det", "last")
    scores["env"] = scores["run"].map({j.run_dir: j.env for j in done})  # the suite's key (aliases too)
    runs_of = scores.groupby(["env", "method"])["run"].nunique()
    if (runs_of > 1).any():
        (env, method), _ = next((k, v) for k, v in runs_of.items() if v > 1)
        raise ConfigError(f"{env}: {method} was trained in more than one run directory under --out; "
                          f"keep one of them")
    scores["status"] = np.where(scores["failed"], "failed", np.where(scores["interrupted"], "interrupted", "ok"))
    return scores


LAST_EVALS = 5  # the evaluations a seed's "last 5" score averages (a check beside the final one)


def _per_row(evals, scores, col: str, agg) -> np.ndarray:
    """Per scores row: ``agg`` (a pandas aggregation: "first", "last" or a function) of its run
    row's ``col`` over its evaluations in update order; NaN where eval.csv lacks them."""
    if not len(evals) or col not in evals.columns:
        return np.full(len(scores), np.nan)
    v = evals.sort_values("update").groupby(["run", "row"])[col].agg(agg)
    return np.array([v.get((r, w), np.nan) for r, w in zip(scores["run"], scores["row"])], np.float64)


def write_scores(scores, path: str) -> None:
    """The per-seed final returns as CSV (one line per row of every env's program)."""
    cols = ["env", "algo", "method", "row", "seed"] + [c for c in scores.columns if c.startswith("hp_")
                                                       and c != "hp_algo"]
    cols += ["eval_det", "eval_det_last5", "eval_stoch", "final_return", "score", "status"]
    scores[[c for c in cols if c in scores.columns]].to_csv(path, index=False, lineterminator="\n",
                                                            float_format="%.6g")


@dataclasses.dataclass(frozen=True)
class Estimate:
    """An IQM with its 95% stratified-bootstrap CI over ``n`` runs (``failed`` rows left out)."""

    iqm: float
    lo: float
    hi: float
    n: int
    failed: int = 0

    def text(self, digits: int = 1) -> str:
        if self.n == 0:
            return "no healthy row"
        ci = "" if math.isnan(self.lo) else f" [{self.lo:.{digits}f}, {self.hi:.{digits}f}]"
        mark = f" ({self.failed} failed row{'s' * (self.failed > 1)} left out)" if self.failed else ""
        return f"{self.iqm:.{digits}f}{ci}{mark}"


def estimates(scores, reps: int = 2000, seed: int = 0) -> dict[str, dict[str, Estimate]]:
    """env -> method -> IQM [CI] of the healthy rows (rliable, one task each)."""
    out: dict[str, dict[str, Estimate]] = {}
    ok = scores[scores["status"] == "ok"]
    table = report.env_table(ok, reps=reps, seed=seed) if len(ok) else None
    for (env, method), grp in scores.groupby(["env", "method"], sort=False):
        failed = int((grp["status"] != "ok").sum())
        if table is not None and (env, method) in table.index:
            t = table.loc[(env, method)]
            e = Estimate(float(t["IQM"]), float(t["IQM lo"]), float(t["IQM hi"]), int(t["n"]), failed)
        else:
            e = Estimate(math.nan, math.nan, math.nan, 0, failed)
        out.setdefault(env, {})[method] = e
    return out


def mean_iqm(scores, envs: Sequence[str], reps: int = 2000, seed: int = 0) -> dict[str, Estimate]:
    """method -> the mean over ``envs`` of the per-env IQMs (the paper's "Mean IQM" row), with a
    stratified-bootstrap CI from rliable (runs resampled within each env). A method needs the
    same number of healthy rows on every env; else it gets no CI. ``n``: the fewest seeds on an env."""
    envs = list(dict.fromkeys(envs))  # an env split over several programs is one env
    ok = scores[(scores["status"] == "ok") & scores["env"].isin(envs)]
    out = {}
    for method, grp in ok.groupby("method", sort=False):
        cols = [grp[grp["env"] == e]["score"].to_numpy(np.float64) for e in envs]
        if any(len(c) == 0 for c in cols):
            continue
        point = float(np.mean([iqm(c) for c in cols]))
        lo = hi = math.nan
        if len({len(c) for c in cols}) == 1 and len(cols[0]) > 1:
            def func(x: np.ndarray) -> np.ndarray:
                return np.array([np.mean([iqm(x[:, j]) for j in range(x.shape[1])])])

            with report.numpy_seed(seed):
                _, ci = rly.get_interval_estimates({method: np.stack(cols, axis=1)}, func, reps=reps)
            lo, hi = (float(v) for v in np.ravel(ci[method]))
        failed = int((scores[(scores["method"] == method) & scores["env"].isin(envs)]["status"] != "ok").sum())
        out[method] = Estimate(point, lo, hi, min(len(c) for c in cols), failed)  # n: seeds per env
    return out


# ---- the paper's claims ---------------------------------------------------------------------

HOLDS, FAILS, OPEN, NOT_RUN = "holds at our budget", "does not hold", "inconclusive (the CIs overlap)", "not run"
EQUAL = "equal in practice"  # both CIs together span at most the env's practical margin
# the practical margin: this fraction of an env's reference range (random policy to max,
# conf/reference_scores.yaml; max: best_run is our best seed): a difference within it is none
PRACTICAL_MARGIN = 0.01
PARTIAL = "not decided"  # a claim about the mean over the suite's envs, with some of them not run


def _above(a: Estimate, b: Estimate, margin: float = 0.0) -> str:
    """HOLDS if a's CI lies wholly above b's; otherwise EQUAL where both CIs together span at
    most ``margin`` (every difference they admit is within it), else FAILS if b's CI lies wholly
    above a's and OPEN where they overlap."""
    if a.lo > b.hi:
        return HOLDS
    if margin > 0 and max(a.hi, b.hi) - min(a.lo, b.lo) <= margin:
        return EQUAL
    return FAILS if b.lo > a.hi else OPEN


def margins(scores, frac: float = PRACTICAL_MARGIN) -> dict[str, float]:
    """env -> ``frac`` of its reference range (``report.resolve_reference`` over ``scores``)."""
    if not len(scores):
        return {}
    ref = report.resolve_reference(report.load_reference(), scores.assign(failed=scores["status"] != "ok"))
    return {env: frac * (r["max"] - r["min"]) for env, r in ref.items()}


def _combine(parts: Sequence[str]) -> str:
    """One verdict from per-comparison ones: any FAILS fails; all HOLDS hold; EQUAL where every
    part is EQUAL or HOLDS (at least one EQUAL); else OPEN."""
    if FAILS in parts:
        return FAILS
    if all(p == HOLDS for p in parts):
        return HOLDS
    return EQUAL if all(p in (HOLDS, EQUAL) for p in parts) else OPEN


def verdict(claim: Claim, est: dict[str, dict[str, Estimate]], means: dict[str, Estimate],
            suite_envs: Sequence[str], margin: dict[str, float] | None = None,
            expected: dict[str, Sequence[str]] | None = None,
            mean_envs: Sequence[str] | None = None) -> tuple[str, str]:
    """(verdict, the numbers it rests on) for ``claim``; ``margin``: env -> the practical margin
    (``margins``) under which a difference against the claim reads EQUAL (none: 0); ``expected``:
    env -> the methods its program has, so a "best" claim with some of them not yet run is not
    decided, unless a rival that ran already beats the claimed method; ``mean_envs``: the envs
    ``means`` averages over (default: every env of ``est``)."""
    margin, expected = margin or {}, expected or {}
    if claim.kind == "best":
        env = claim.envs[0]
        table = means if env == "mean" else est.get(env, {})
        if claim.a not in table or len(table) < 2:
            return NOT_RUN, f"{claim.a} or its rivals have no result on {env}"
        a = table[claim.a]
        rivals = {m: e for m, e in table.items() if m != claim.a}
        parts = [_above(a, e, margin.get(env, 0.0)) for e in rivals.values()]
        best = max(table, key=lambda m: table[m].iqm)
        why = f"ours: {claim.a} {a.text()}; best is {best} ({table[best].text()})"
        ran = [e for e in suite_envs if e in (est if mean_envs is None else mean_envs)]
        if env == "mean" and len(ran) < len(suite_envs):  # a mean over some envs is not the claim's
            part = [e for e in suite_envs if e in est and e not in ran]
            return (f"{PARTIAL} ({len(ran)} of {len(suite_envs)} envs run)", f"over {', '.join(ran)} only"
                    + (f" ({', '.join(part)}: not every method run yet)" if part else "") + f": {why}")
        if EQUAL in parts:
            why += f"; within the practical margin ({margin[env]:.3g}) of {claim.a}: " + ", ".join(
                m for m, p in zip(rivals, parts) if p == EQUAL)
        missing = [m for m in expected.get(env, ()) if m not in table]
        if missing and FAILS not in parts:  # an unrun rival could still be the best
            n = len(expected[env])
            return (f"{PARTIAL} ({n - len(missing)} of {n} methods run)",
                    f"{why}; not run: {', '.join(missing)}")
        return _combine(parts), why
    envs = claim.envs or tuple(suite_envs)
    parts, why = [], []
    for env in envs:
        t = est.get(env, {})
        if claim.a not in t or claim.b not in t:
            return NOT_RUN, f"no result for {claim.a} and {claim.b} on {env}"
        parts.append(_above(t[claim.a], t[claim.b], margin.get(env, 0.0)))
        why.append(f"{env}: {claim.a} {t[claim.a].text()} vs {claim.b} {t[claim.b].text()}"
                   + (f" (within the practical margin {margin[env]:.3g})" if parts[-1] == EQUAL else ""))
    return _combine(parts), "; ".join(why)


# ---- RESULTS.md -----------------------------------------------------------------------------


def methods(suite: Suite, env: str) -> list[str]:
    """The method labels of ``env``'s program, in the suite's order."""
    algos = env_algos(suite, env)
    if not suite.ent_coefs:
        return list(algos)
    return [f"{a} (ent_coef={e:g})" for a in algos for e in suite.ent_coefs]


def _paper_cell(suite: Suite, env: str, method: str) -> str:
    v = suite.paper.get(env, {}).get(method)
    sd = suite.paper_std.get(env, {}).get(method)
    return "—" if v is None else f"{v:g}" + ("" if sd is None else f" ± {sd:g}")


def _digits(suite: Suite, env: str) -> int:
    vals = [abs(v) for v in suite.paper.get(env, {}).values()]
    return 2 if vals and max(vals) < 20 else 1


def _updates_text(summary: dict) -> str:
    """"; N updates of B env steps" from a run's summary (a budget reads differently at 10 updates
    than at 1,000), or "" where the summary lacks the counts."""
    n, per_row = summary.get("updates_total"), summary.get("env_steps_per_seed")
    if not n or not per_row:
        return ""
    return f"; {int(n):,} update{'s' * (int(n) != 1)} of {int(per_row) // int(n):,} env steps"


def env_section(suite: Suite, env: str, jobs: Sequence[EnvJob], est: dict[str, Estimate],
                not_run: str, spread: dict[str, tuple[float, float]] | None = None,
                alts: dict[str, dict[str, Estimate]] | None = None, scores=None) -> list[str]:
    """One env's table: every method's IQM [95% CI] (healthy rows) beside the paper's number;
    with ``suite.paper_std``, our mean ± std (``spread``) too; ``alts``: the IQMs under the
    other statistics (``alt_scores``), a column each after the declared one."""
    alts = {k: v for k, v in (alts or {}).items() if v}
    lines = [f"### {env}", ""]
    done = [j for j in jobs if j.status == "finished"]
    if not done:
        est = [e for e in (estimate_s(suite, j) for j in jobs) if e is not None]
        cost = (f" Its program needs ~{sum(est) / 3600:.1f} h at the measured throughput "
                f"({suite.throughput[env][1]}; `--dry-run` prints the plan)." if est and env in suite.throughput else "")
        return lines + [f"not run: {not_run} ({', '.join(f'`{j.run_dir}` is {j.status}' for j in jobs)}).{cost}", ""]
    if env in suite.env_notes:
        lines += [suite.env_notes[env] + few_seeds_note(min(job_seeds(suite, j) for j in done)), ""]
    for j in done:
        s = runs.read_summary(j.run_dir)
        lines.append(f"- `{os.path.relpath(j.run_dir, os.path.dirname(os.path.dirname(j.run_dir)))}`: "
                     f"{', '.join(j.algos)}; {int(s.get('env_steps_per_seed') or j.steps):,} env steps per row "
                     f"(asked: {j.steps:,}{_updates_text(s)}), "
                     f"{len(set(s.get('seeds', [])))} seeds, on {s.get('device_kind') or s.get('device', '?')}, "
                     f"{s.get('env_steps_per_sec', 0):,.0f} env steps/s over its {j.rows} rows")
    d = _digits(suite, env)
    ours = "ours: mean ± std | " if suite.paper_std else ""
    alt_head = "".join(f" {k}: IQM [95% CI] |" for k in alts)
    lines += ["", f"| method | {ours}ours: IQM [95% CI] | n |{alt_head} {suite.paper_column} |",
              "|---|---|---|---|" + "---|" * bool(ours) + "---|" * len(alts)]
    for m in methods(suite, env):
        e = est.get(m)
        cell = f"not run: {not_run}" if e is None else e.text(d)
        mean = ""
        if ours:
            mu, sd = (spread or {}).get(m, (math.nan, math.nan))
            mean = ("—" if math.isnan(mu) else f"{mu:.{d}f} ± {sd:.{d}f}") + " | "
        alt = "".join(f" {a[m].text(d) if m in a else '—'} |" for a in alts.values())
        lines.append(f"| {m} | {mean}{cell} | {0 if e is None else e.n} |{alt} {_paper_cell(suite, env, m)} |")
    return lines + [""] + trajectory_table(scores, env, methods(suite, env), d)


def trajectory_table(scores, env: str, ms: Sequence[str], d: int = 1) -> list[str]:
    """How the scores moved over training, per method (medians across the healthy seeds): the
    first and the final deterministic evaluation with their episode lengths, the final
    stochastic evaluation and the final training-episode return. Empty without evaluations."""
    if scores is None or "first_det" not in scores:
        return []
    ok = scores[(scores["status"] == "ok") & (scores["env"] == env)]
    if not len(ok) or not np.isfinite(ok["first_det"].to_numpy(np.float64)).any():
        return []

    def med(g, c):
        x = g[c].to_numpy(np.float64)
        x = x[np.isfinite(x)]
        return f"{np.median(x):.{d}f}" if len(x) else "—"

    lines = ["Over training (medians across seeds): deterministic evaluation return (episode length) at "
             "the first and the final evaluation, the final stochastic evaluation, and the final "
             "training-episode return.", "",
             "| method | first det eval | final det eval | final stoch eval | final training return |",
             "|---|---|---|---|---|"]
    for m in ms:
        g = ok[ok["method"] == m]
        if not len(g):
            continue
        lines.append(f"| {m} | {med(g, 'first_det')} ({med(g, 'first_len')} steps) | {med(g, 'eval_det')} "
                     f"({med(g, 'last_len')} steps) | {med(g, 'eval_stoch')} | {med(g, 'final_return')} |")
    return lines + [""]


def spreads(scores) -> dict[str, dict[str, tuple[float, float]]]:
    """env -> method -> (mean, std across seeds, ddof 1) of the healthy rows' scores: the paper's
    Procgen form."""
    ok = scores[scores["status"] == "ok"]
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for (env, method), grp in ok.groupby(["env", "method"], sort=False):
        x = grp["score"].to_numpy(np.float64)
        out.setdefault(env, {})[method] = (float(x.mean()), float(x.std(ddof=1)) if len(x) > 1 else math.nan)
    return out


def mean_section(suite: Suite, done: Sequence[str], means: dict[str, Estimate],
                 partial: dict[str, Sequence[str]] | None = None,
                 wider: dict[str, Estimate] | None = None) -> list[str]:
    """The Mean IQM table over ``done``, the envs every method has finished (each once).
    ``partial``: env -> its methods not run yet, for envs some methods have finished; ``wider``:
    method -> its mean over ``done`` and those envs, where it has all of them (a second column)."""
    lines = ["## Mean IQM over envs", ""]
    partial, wider = partial or {}, wider or {}
    if not done and not partial:
        return lines + ["not run: no env of this suite has finished.", ""]
    missing = [e for e in suite.envs if e not in done and e not in partial]
    notes = [f"not run: {', '.join(missing)}"] if missing else []
    notes += [f"{e} left out: {', '.join(ms)} not run there yet" for e, ms in partial.items()]
    if notes:
        notes[-1] += f"; the paper's mean is over all {len(suite.envs)}"
    lines += [f"Over {', '.join(done) or 'no env'}" + (f" ({'; '.join(notes)})" if notes else "") + ".", ""]
    both = bool(partial) and bool(wider)
    lines += ["| method | ours: mean of IQMs [95% CI] |"
              + (f" ours with {', '.join(partial)} added ({len(done) + len(partial)} envs) |" if both else "")
              + " paper Mean IQM |", "|---|---|" + ("---|" if both else "") + "---|"]
    for m in suite.algos:
        paper = [suite.paper.get(e, {}).get(m) for e in suite.envs]
        pm = f"{np.mean(paper):.1f}" if all(p is not None for p in paper) else "—"
        lacks = ", ".join(e for e, ms in partial.items() if m in ms)
        wide = f" {wider[m].text() if m in wider else 'not run on ' + lacks} |" if both else ""
        lines.append(f"| {m} | {means[m].text() if m in means else 'not run'} |{wide} {pm} |")
    return lines + [""]


def _order_pairs(est: dict[str, Estimate], ms: Sequence[str]) -> dict[tuple[str, str], str]:
    """(a, b) -> ">" or "<" for each pair of ``ms`` whose CIs separate (a before b in ``ms``)."""
    out = {}
    for i, a in enumerate(ms):
        for b in ms[i + 1:]:
            v = _above(est[a], est[b])
            if v in (HOLDS, FAILS):
                out[(a, b)] = ">" if v == HOLDS else "<"
    return out


def _ordering(est: dict[str, Estimate], ms: Sequence[str]) -> str:
    """``ms`` by IQM, highest first, equal IQMs joined by "=" ("ppo = bppo > btrpo")."""
    order = sorted(ms, key=lambda m: -est[m].iqm)
    return "".join(("" if i == 0 else " = " if est[m].iqm == est[order[i - 1]].iqm else " > ") + m
                   for i, m in enumerate(order))


def ordering_section(suite: Suite, est: dict[str, dict[str, Estimate]], reps: int = 2000,
                     there: dict[str, dict[str, Estimate]] | None = None) -> list[str]:
    """This table beside ``suite.compare``'s (``there``; default: the estimates from its committed
    scores.csv): per env pair, each table's methods by IQM, Kendall's tau between the two
    orderings (+1 the same, -1 reversed, a tie counting 0), and the method pairs whose CIs
    separate in both tables, which agree or not."""
    if not suite.compare:
        return []
    other = SUITES[suite.compare]
    path = os.path.join(other.out or os.path.join("results", "paper", other.name), "scores.csv")
    lines = [f"## Against the {other.title} table", ""]
    if there is None and not os.path.isfile(path):
        return lines + [f"`{path}` is not here: nothing to compare.", ""]
    there = estimates(pd.read_csv(path), reps) if there is None else there
    lines += [f"Each env's methods ordered by IQM here and in `{path}` (its own budget and task "
              "ports). Kendall's tau between the orderings: +1 the same order, -1 reversed, a pair "
              "tied in either table counts 0. A pair counts as separated where its 95% CIs do not "
              "overlap; \"agree\" and \"contradict\" count the pairs separated in both tables.", "",
              "| env | here | there | tau | separated: here / there / agree / contradict |",
              "|---|---|---|---|---|"]
    for env, twin in suite.compare_envs.items():
        a, b = est.get(env, {}), there.get(twin, {})
        ms = [m for m in suite.algos if m in a and m in b]
        if len(ms) < 2:
            continue
        # Kendall's tau-a over the IQMs: a pair tied in either table counts 0
        tau = float(np.mean([np.sign(a[x].iqm - a[y].iqm) * np.sign(b[x].iqm - b[y].iqm)
                             for i, x in enumerate(ms) for y in ms[i + 1:]]))
        pa, pb = _order_pairs(a, ms), _order_pairs(b, ms)
        both = set(pa) & set(pb)
        agree = sum(pa[k] == pb[k] for k in both)
        lines.append(f"| {env} / {twin} | {_ordering(a, ms)} | {_ordering(b, ms)} | {tau:+.2f} | "
                     f"{len(pa)} / {len(pb)} / {agree} / {len(both) - agree} |")
    return lines + [""]


def claim_poi_values(claim: Claim, scores, suite_envs: Sequence[str], reps: int = 2000,
                     seed: int = 0) -> list[tuple[str, float, float, float]]:
    """For a pairwise claim ("a beats b"): per env (env, P(a > b), lo, hi): rliable's probability
    of improvement over the healthy rows' scores with its 95% bootstrap CI; [] for other claims
    or where an env lacks either method."""
    if claim.kind != "gt" or not len(scores):
        return []
    ok, out = scores[scores["status"] == "ok"], []
    for env in claim.envs or tuple(suite_envs):
        cols = {m: ok[(ok["env"] == env) & (ok["method"] == m)]["score"].to_numpy(np.float64)[:, None]
                for m in (claim.a, claim.b)}
        if min(len(v) for v in cols.values()) == 0:
            return []
        point, interval = report.probability_of_improvement(cols, claim.b, reps, seed)
        key = f"{claim.a},{claim.b}"
        lo, hi = np.ravel(interval[key])
        out.append((env, float(np.ravel(point[key])[0]), float(lo), float(hi)))
    return out


def _poi_text(values: Sequence[tuple[str, float, float, float]]) -> str:
    return "; ".join(f"{env}: {p:.2f} [{lo:.2f}, {hi:.2f}]" for env, p, lo, hi in values)


def claim_poi(claim: Claim, scores, suite_envs: Sequence[str], reps: int = 2000, seed: int = 0) -> str:
    """``claim_poi_values`` as text: "env: P [lo, hi]; ..." ("" where there are none)."""
    return _poi_text(claim_poi_values(claim, scores, suite_envs, reps, seed))


def poi_reading(claim: Claim, values: Sequence[tuple[str, float, float, float]]) -> str:
    """The second reading of a pairwise claim: where P(a > b)'s 95% CI excludes 0.5 on an env,
    which method it favours there ("" where it excludes 0.5 nowhere)."""
    parts = [f"{env}: P(a > b) favours {claim.a if lo > 0.5 else claim.b}"
             for env, _, lo, hi in values if lo > 0.5 or hi < 0.5]
    return "; ".join(parts)


def claim_seeds(claim: Claim, est: dict[str, dict[str, Estimate]], means: dict[str, Estimate],
                suite_envs: Sequence[str]) -> int:
    """The fewest healthy seeds behind any estimate a claim's verdict reads (0: none)."""
    if claim.kind == "best":
        table = means if claim.envs[0] == "mean" else est.get(claim.envs[0], {})
        ns = [e.n for e in table.values()]
    else:
        ns = [est.get(env, {})[m].n for env in claim.envs or tuple(suite_envs) for m in (claim.a, claim.b)
              if m in est.get(env, {})]
    return min(ns, default=0)


ALT_STATS = {"det": (("last 5 evals", "eval_det_last5"), ("stochastic eval", "eval_stoch")),
             "stoch": (("deterministic eval", "eval_det"), ("last 5 evals (det)", "eval_det_last5"))}


def alt_scores(suite: Suite, scores) -> dict[str, Any]:
    """The scores again under the statistics beside the declared one (``suite.score_eval``): the
    mean of each seed's last ``LAST_EVALS`` deterministic evaluations and the other evaluation
    (stochastic or deterministic), where any row has them. name -> scores frame."""
    out = {}
    for name, col in ALT_STATS[suite.score_eval]:
        if len(scores) and col in scores and np.isfinite(scores[col].to_numpy(np.float64)).any():
            out[name] = scores.assign(score=scores[col])
    return out


def claims_section(suite: Suite, est, means, scores=None, reps: int = 2000,
                   alts: dict[str, tuple[dict, dict]] | None = None,
                   mean_envs: Sequence[str] | None = None) -> list[str]:
    """The claims table; ``mean_envs``: the envs ``means`` averages over (default: those of ``est``)."""
    lines = ["## The paper's claims", "",
             "A claim holds when our 95% CIs separate in its favour, does not hold when they separate "
             "against it, and is inconclusive when they overlap. For a claim that one method beats "
             "another, P(a > b) is the probability that a run of a scores higher than a run of b "
             "(rliable's probability of improvement, 95% bootstrap CI): 0.5 is a tie; where its CI "
             "excludes 0.5 the row says which method it favours, the second reading beside the verdict. "
             f"Where a rival's and the claimed method's CIs together span less than {PRACTICAL_MARGIN:.0%} "
             "of the env's reference range (random policy to max, `conf/reference_scores.yaml`), every "
             f"difference they admit is negligible and that comparison reads \"{EQUAL}\". The verdict reads "
             "the declared score (the final evaluation); it is checked again under the mean of each "
             f"seed's last {LAST_EVALS} evaluations and under the other evaluation policy, and a verdict "
             "that changes between them says so.", "",
             "| claim (the paper) | verdict | our numbers | P(a > b) [95% CI] |", "|---|---|---|---|"]
    marg = margins(scores) if scores is not None else {}
    expected = {env: methods(suite, env) for env in suite.envs}
    for c in suite.claims:
        v, why = verdict(c, est, means, suite.envs, marg, expected, mean_envs)
        pv = claim_poi_values(c, scores, suite.envs, reps) if scores is not None else []
        poi = _poi_text(pv)
        reading = poi_reading(c, pv)
        poi += f" (**{reading}**)" if reading else ""
        n = claim_seeds(c, est, means, suite.envs)
        seeds = f" ({n} seeds)" if v != NOT_RUN and not v.startswith(PARTIAL) and n else ""
        other = {name: verdict(c, a_est, a_means, suite.envs, marg, expected, mean_envs)[0]
                 for name, (a_est, a_means) in (alts or {}).items()}
        changed = {k: x for k, x in other.items() if x != v}
        flip = ("; **changes with the statistic**: " + "; ".join(f"{k}: {x}" for k, x in changed.items())
                if changed else ("; the same under " + " and ".join(other) if other else ""))
        lines.append(f"| {c.text} | **{v}**{seeds}{flip} | {why} | {poi} |")
    return lines + [""]


def few_seeds_note(seeds: int) -> str:
    """What the CIs can show with few seeds (empty from 5 seeds on)."""
    if seeds > 4:
        return ""
    return (f" With {seeds} seeds per method the 95% bootstrap CI of an IQM is the range from its "
            "lowest to its highest seed (with 4 seeds a resample's IQM equals the lowest seed with "
            "probability 5%, more than the CI's 2.5% tail), so a claim can hold only where every seed "
            "of one method beats every seed of the other: \"inconclusive\" is the expected verdict "
            "at this seed count, not evidence against the claim.")


def write_results(suite: Suite, jobs: Sequence[EnvJob], out: str, scores, command: str,
                  not_run: str, reps: int = 2000, figures: dict[str, list[str]] | None = None) -> str:
    """``out/RESULTS.md``; returns its path. ``figures``: env -> figure files beside it."""
    est = estimates(scores, reps) if len(scores) else {}
    sp = spreads(scores) if len(scores) else {}
    ran = list(dict.fromkeys(j.env for j in jobs if j.status == "finished"))  # a split env once
    # the mean over envs compares like with like: only the envs where every method has a result
    partial = {e: miss for e in ran if (miss := [m for m in methods(suite, e) if m not in est.get(e, {})])}
    done = [e for e in ran if e not in partial]
    means = mean_iqm(scores, done, reps) if done else {}
    alts = {name: (estimates(x, reps), mean_iqm(x, done, reps) if done else {})
            for name, x in alt_scores(suite, scores).items()}
    lines = [f"# {suite.title}: {suite.heading}", "",
             f"Reproduce: `python -m overlap_jax.paper {suite.name}` (resumable"
             + (f"; the GPU calls that ran it: `{suite.gpu_script}`" if suite.platform == "gpu" else "; on CPU")
             + "). This file: `" + command + "` (no date: the same runs give the same file; git has it); "
             "the versions and device of each run are in its `summary.json`.", "",
             f"- Budget: {suite.budget_note}", f"- Environments: {suite.source_note}",
             f"- Rows: {', '.join(suite.algos)}" + (f" x entropy {suite.ent_coefs}" if suite.ent_coefs else "")
             + "; every env is one compiled program. The paper swept hyperparameters per method; here each "
             "method runs at one setting: the env's YAML layout and shared values, and "
             + ("the beta each appendix table states." if suite.betas else "each algo's YAML beta."),
             f"- Scores: the final {'deterministic' if suite.score_eval == 'det' else 'stochastic-policy'} "
             "evaluation return of each seed; IQM with 95% stratified "
             f"bootstrap CIs (rliable, {reps} resamples)" + ("; and mean ± std across seeds (the "
             "paper's form)" if suite.paper_std else "") + ". Failed (NaN-guarded) rows are left out and counted."
             + few_seeds_note(min([job_seeds(suite, j) for j in jobs if j.env not in suite.env_ids]
                                  or [suite.seeds])),
             "- Per-seed numbers: `scores.csv`; RLiable aggregates, probability of improvement and learning "
             "curves: `report/report.md`.", ""]
    lines += claims_section(suite, est, means, scores, reps, alts, mean_envs=done)
    if not suite.ent_coefs and suite.mean_row:  # the appendix and Procgen tables have no mean over envs
        lines += mean_section(suite, done, means, partial, mean_iqm(scores, ran, reps) if partial else {})
    lines += ordering_section(suite, est, reps)
    lines += ["## Per env", ""]
    for env in suite.envs:
        lines += env_section(suite, env, [j for j in jobs if j.env == env], est.get(env, {}), not_run,
                             sp.get(env), {name: a[0].get(env, {}) for name, a in alts.items()}, scores)
        lines += [f"![{f}]({f})\n" for f in (figures or {}).get(env, [])]
    path = os.path.join(out, "RESULTS.md")
    runs.write_text(path, "\n".join(lines))
    return path


# ---- the ratio figures ----------------------------------------------------------------------


def _env_curves(curves, jobs: Sequence[EnvJob], env: str):
    """The per-update curves (``report.Results.curves``: metrics.csv, else the committed
    curves.csv.gz) of ``env``'s finished programs, or None where none has them."""
    dirs = {j.run_dir for j in jobs if j.env == env and j.status == "finished"}
    sub = curves[curves["run"].isin(dirs)] if len(curves) else curves
    return sub if len(sub) else None


def _band(ax, df, metric: str, algos: Sequence[str]) -> None:
    """Median and interquartile band across seeds per algo, in the report's style for each
    (``report.method_styles`` over the report's method order: one algo, one look everywhere)."""
    styles = report.method_styles(report.order_methods(sorted(set(df["algo"])), "ppo"))
    for algo in algos:
        g = df[df["algo"] == algo].groupby("env_steps")[metric]
        q = g.quantile([0.25, 0.5, 0.75]).unstack()
        st = styles[algo]
        ax.plot(q.index, q[0.5], label=LABELS.get(algo, algo), color=st["color"], ls=st["ls"],
                marker=st["marker"], markevery=max(1, len(q) // 6), ms=4)
        ax.fill_between(q.index, q[0.25], q[0.75], alpha=0.25, color=st["color"])
    ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 2.5M, 5M: no 1e7 offset
    ax.set_xlabel("env steps per seed")


def _finish(fig, ax, title: str) -> None:
    """The suptitle, then the report's legend block below the panels (``ax``'s lines)."""
    fig.suptitle(title)
    handles, labels = ax.get_legend_handles_labels()
    report.legend_below(fig, dict(zip(labels, handles)), max_cols=len(labels))


def _seeds_text(df, algos: Sequence[str]) -> str:
    return report.seeds_text([df[df["algo"] == a]["seed"].nunique() for a in algos]) + " per algo"


def ratio_figure(suite: Suite, env: str, curves, out_png: str) -> str | None:
    """The paper's appendix ratio figure from our runs of ``env``: p99, max, mean and min of the
    likelihood ratio r per update over training, one line per algo (median across seeds,
    interquartile band). Returns the PNG's path, or None without the ratio columns."""
    if curves is None or not set(report.RATIO_METRICS) <= set(curves.columns):
        return None
    algos = [a for a in suite.algos if a in set(curves["algo"])]
    plt = report.pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    for ax, metric in zip(axes, ("ratio_p99", "ratio_max", "ratio_mean", "ratio_min")):
        _band(ax, curves, metric, algos)
        ax.set_title(metric.replace("ratio_", "") + " of r over the update's samples")
        if metric == "ratio_max":
            ax.set_yscale("log")
    steps = int(curves["env_steps"].max())
    _finish(fig, axes[0], f"{report.env_title(env)}, {steps:,} env steps per seed, {_seeds_text(curves, algos)}: "
            "likelihood ratio r = π/π_old per update (median and interquartile range across seeds)")
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def mechanism_figure(suite: Suite, env: str, curves, out_png: str,
                     algos: Sequence[str] = ("ppo", "bppo")) -> str | None:
    """The paper's Humanoid figure from our run: the episode return, the mean and the p99 of r
    over training for ``algos`` (median across seeds, interquartile band). None where the curves
    lack those algos."""
    if curves is None or not set(algos) <= set(curves["algo"]):
        return None
    plt = report.pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, (metric, title) in zip(axes, (("episode_return", "return (training episodes)"),
                                          ("ratio_mean", "mean r"), ("ratio_p99", "p99 of r"))):
        _band(ax, curves, metric, algos)
        ax.set_title(title)
    _finish(fig, axes[0], f"{report.env_title(env)}: {_seeds_text(curves, algos)}, "
            f"{int(curves['env_steps'].max()):,} env steps, median and interquartile range across seeds")
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
    return out_png


# ---- command line ---------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m overlap_jax.paper", description=__doc__.split("\n\n")[0])
    p.add_argument("suite", help=f"one of {', '.join(SUITES)}")
    p.add_argument("--out", help="output directory (default results/paper/SUITE)")
    p.add_argument("--budget-scale", type=float, default=1.0, help="multiply every env's steps by F")
    p.add_argument("--seeds", type=int, help="seeds per method (default: the suite's)")
    p.add_argument("--envs", help="comma-separated subset of the suite's envs")
    p.add_argument("--algos", help="comma-separated subset of the suite's algos")
    p.add_argument("--dry-run", action="store_true", help="print the plan and exit")
    p.add_argument("--summarize", action="store_true", help="train nothing; rewrite the outputs")
    p.add_argument("--train-only", action="store_true",
                   help="train, then stop without writing scores/report/RESULTS.md (GPU calls)")
    p.add_argument("--restart", action="store_true", help="retrain envs left without a checkpoint")
    p.add_argument("--call-limit", type=float, metavar="S",
                   help="refuse (exit 2) unless the programs to train fit in S seconds at their measured "
                        "throughput (a device call's time; the dry run prints each estimate)")
    p.add_argument("--not-run-reason", default="no finished run under --out yet",
                   help="what RESULTS.md says for an env that has not been run")
    p.add_argument("--reps", type=int, default=2000,
                   help="bootstrap replications of every CI (default 2000; fewer for a quick look)")
    p.add_argument("overrides", nargs="*", help="key=value overrides for every env (e.g. num_envs=64)")
    return p


def _split(x: str | None) -> list[str] | None:
    return None if x is None else [v for v in x.split(",") if v]


def summarize(suite: Suite, jobs: Sequence[EnvJob], out: str, command: str, not_run: str,
              log: Callable[[str], None] = print, reps: int = 2000) -> str:
    """scores.csv, report/, the ratio figures and RESULTS.md from the finished envs, from the
    committed files alone (summary.json, eval.csv, curves.csv.gz; a run's metrics.csv, where it is
    here, first refreshes its curves.csv.gz). All or nothing: everything is built in a temporary
    directory beside ``out`` and moved into place only once all of it is written."""
    os.makedirs(out, exist_ok=True)
    done = [j for j in jobs if j.status == "finished"]
    for j in done:
        report.write_curves(j.run_dir)
    loaded = load_finished(jobs, suite.score_eval, suite.env_ids)
    scores = collect_scores(jobs, suite.score_eval, suite.env_ids, loaded)
    tmp = tempfile.mkdtemp(prefix=".summarize-", dir=out)
    try:
        write_scores(scores, os.path.join(tmp, "scores.csv"))
        # one report per program set: an alias key's runs (another budget of an env) get their own
        for key in [None] + [k for k in suite.env_ids if any(j.env == k for j in done)]:
            dirs = [j.run_dir for j in done if (j.env == key if key else j.env not in suite.env_ids)]
            if dirs:
                report.write_report(dirs, os.path.join(tmp, "report", *([key] if key else [])),
                                    baseline="ppo", reps=reps, log=log)
        curves = pd.concat([r.curves for r in loaded], ignore_index=True) if loaded else pd.DataFrame()
        figures = _ratio_figures(suite, done, curves, tmp, out, log) if suite.name in ("mujoco", "mujoco_v5") else {}
        write_results(suite, jobs, tmp, scores, command, not_run, reps, figures)
        for name in sorted(os.listdir(tmp)):
            _replace(os.path.join(tmp, name), os.path.join(out, name))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    path = os.path.join(out, "RESULTS.md")
    log(f"wrote {path}")
    return path


def _ratio_figures(suite: Suite, done: Sequence[EnvJob], curves, tmp: str, out: str,
                   log: Callable[[str], None]) -> dict[str, list[str]]:
    """env -> its figure files (names in ``out``): ``ratios_<env>.png`` for every env with
    curves, and humanoid's mechanistic figure, kept as committed where its curves are not here."""
    figures: dict[str, list[str]] = {}
    for env in dict.fromkeys(j.env for j in done):
        env_curves = _env_curves(curves, done, env)
        if ratio_figure(suite, env, env_curves, os.path.join(tmp, f"ratios_{env}.png")):
            figures.setdefault(env, []).append(f"ratios_{env}.png")
        elif os.path.isfile(os.path.join(out, f"ratios_{env}.png")):
            figures.setdefault(env, []).append(f"ratios_{env}.png")
        else:
            log(f"figure: {env} has no per-update curves here (neither metrics.csv nor {report.CURVES_FILE})")
        if env == "humanoid":
            mech = "humanoid_ratios.png"
            if mechanism_figure(suite, env, env_curves, os.path.join(tmp, mech)) or os.path.isfile(os.path.join(out, mech)):
                figures.setdefault(env, []).insert(0, mech)
    return figures


def _replace(src: str, dst: str) -> None:
    """Move ``src`` over ``dst`` (a file, or a directory replaced whole)."""
    if os.path.isdir(src):
        old = None
        if os.path.exists(dst):
            old = dst + ".old"
            shutil.rmtree(old, ignore_errors=True)
            os.replace(dst, old)
        os.replace(src, dst)
        if old:
            shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(src, dst)


def main(argv: Sequence[str] | None = None) -> int:
    a = _parser().parse_intermixed_args(argv)

    def body(edge: runs.Boundary) -> None:
        if a.suite not in SUITES:
            raise ConfigError(f"unknown suite {a.suite!r}; allowed: {', '.join(SUITES)}")
        suite = SUITES[a.suite]
        if a.seeds is not None and a.seeds < 1:
            raise ConfigError(f"--seeds must be >= 1, got {a.seeds}")
        if a.reps < 10:
            raise ConfigError(f"--reps must be >= 10, got {a.reps}")
        out = a.out or suite.out or os.path.join("results", "paper", suite.name)
        jobs = plan(suite, out, _split(a.envs), _split(a.algos), a.seeds, a.budget_scale, a.overrides)
        for j in jobs:  # every program composes and validates before anything trains
            config_lib.load(list(j.overrides))
        print(describe(suite, jobs))
        if a.call_limit is not None and not a.summarize:
            check_call_limit(suite, jobs, a.call_limit)
        if a.dry_run:
            return
        command = "python -m overlap_jax.paper " + shlex.join(argv if argv is not None else sys.argv[1:])
        if not a.summarize:
            for j in jobs:
                if train_env(j, restart=a.restart, edge=edge).get("interrupted"):
                    print(f"{j.env}: interrupted; the suite stops here (the same command continues it)")
                    return
            if a.train_only:
                return
        jobs = discover(suite, out, a.seeds, a.budget_scale, a.overrides)
        for j in jobs:  # results of other settings are never mixed into the tables
            if j.status == "finished":
                _check_same_program(j)
        summarize(suite, jobs, out, command, a.not_run_reason, reps=a.reps)

    return runs.cli_exit(body)


if __name__ == "__main__":
    sys.exit(main())
