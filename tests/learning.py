"""The learning tests' layouts and pass criteria, and how their failure rates are measured.

A learning test (a threshold on returns) is a statistical claim: a correct implementation
reaches the threshold on most seeds, not on every one, and which seed stalls changes with the
CPU and the program's shape (float rounding, then a chaotic trajectory). Each ``Check`` therefore
says: train ``seeds`` seeds (rows of one program) with ``overrides``, score each seed, and pass
when at least ``need`` of them (per algo, for a multi-algo program) score >= ``threshold``.

``experiments/learning_rates.py`` trains the same layout with many more seeds (one program, the
same construction as the test) and measures p, the per-seed rate of scoring below
``threshold``; a test of n seeds that needs k then fails with probability
``P(Binomial(n, p) > n - k)`` per algo (``failure_probability``). Each test's docstring states
the measured p, over how many seeds, and that probability, computed both at p and at the
one-sided 95% Clopper-Pearson upper bound of p (``upper_rate``), and the criterion was chosen
so that the probability is below 1e-3 per run.

A seed's score is PureJaxRL's statistic: the mean return of the training episodes that ended in
the last ``WINDOW`` updates (``window_score``).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import numpy as np
from scipy import stats

from overlap_jax.run import config, loggers, rows, train
from overlap_jax.core.trainer import make_train

WINDOW = 10  # updates whose finished episodes make a seed's score

USER_OPTIMISATION = {"xla_backend_optimization_level": 3, "xla_cpu_use_fusion_emitters": True}
"""What XLA:CPU compiles with by default (the suite's conftest turns both off for compile speed):
the jitted learning tests compile with it, as a user's run does, and run about 3x faster."""


@dataclass(frozen=True)
class Check:
    """One learning test: its layout (``overrides`` without ``seeds``), how many seeds it trains
    and what it needs of them. ``runner="jit"``: ``make_train`` vmapped over the rows and jitted
    with ``USER_OPTIMISATION``; ``"jit-suite"``: the same with the process's XLA flags (in the
    suite its fast compile: for a program that compiles far longer than it trains; measure its
    rates with the suite's ``XLA_FLAGS``); ``"cli"``: ``train.run``, the CLI's own program (host
    envs)."""

    name: str
    overrides: tuple[str, ...]
    seeds: int
    threshold: float
    need: int
    runner: str = "jit"

    @property
    def layout(self) -> str:
        """The overrides as one canonical string (a key given twice: the last value; ``seed``
        left out): what identifies a measurement of this layout in a rates CSV."""
        return layout_key(self.overrides)

    def config(self, seeds: int | None = None) -> config.Config:
        return config.load([*self.overrides, f"seeds={seeds or self.seeds}"])

    def scores(self, seeds: int | None = None) -> tuple[np.ndarray, list[str]]:
        """Per row (algo-major, then seed) its score and its algo, ``seeds`` seeds per algo."""
        cfg = self.config(seeds)
        rs = rows.rows(cfg)
        if self.runner == "cli":
            mem = loggers.InMemory()
            train.run(cfg, None, log=lambda *_: None, loggers=[mem])
            a = mem.arrays()
        else:
            keys, hyper = rows.row_inputs(cfg, rs)
            opts = USER_OPTIMISATION if self.runner == "jit" else None
            fn = jax.jit(jax.vmap(make_train(cfg)), compiler_options=opts)
            a = jax.device_get(fn(keys, hyper)[1])
        score = window_score(np.asarray(a["episode_return"]), np.asarray(a["episodes"]))
        algos = [r.hyper.get("algo", cfg.static.algo) for r in rs]
        return score, algos

    def verdict(self, score: np.ndarray, algos: list[str]) -> dict[str, int]:
        """Per algo, how many of its seeds reached the threshold."""
        return {a: int(sum(s >= self.threshold for s, b in zip(score, algos) if b == a))
                for a in dict.fromkeys(algos)}

    def assert_passes(self) -> None:
        score, algos = self.scores()
        reached = self.verdict(score, algos)
        print(self.name, dict(zip(algos, np.round(score, 1))), reached)
        bad = {a: k for a, k in reached.items() if k < self.need}
        assert not bad, (f"{self.name}: seeds at >= {self.threshold} per algo {reached}, "
                         f"need {self.need} of {self.seeds}; scores {np.round(score, 1).tolist()}")


def layout_key(overrides) -> str:
    """``key=value`` overrides, the last value of a repeated key kept, ``seed`` dropped, in the
    order keys first appear."""
    d: dict[str, str] = {}
    for o in overrides:
        k, _, v = o.partition("=")
        d[k] = v
    return " ".join(f"{k}={v}" for k, v in d.items() if k != "seed")


def window_score(returns: np.ndarray, episodes: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Per row: the mean return of the episodes that ended in the last ``window`` updates
    (``returns`` [rows, updates] is each update's mean over its ``episodes`` finished ones); a row
    whose episodes all outlast the window (CartPole's 8 envs at 500 steps end in step) keeps the
    last finished episodes' mean, which the trainer carries in ``episode_return``."""
    ret, n = returns[:, -window:], episodes[:, -window:]
    total = n.sum(1)
    return np.where(total > 0, (ret * n).sum(1) / np.maximum(total, 1), returns[:, -1])


def failure_probability(rate: float, n: int, need: int) -> float:
    """P(fewer than ``need`` of ``n`` independent seeds pass) when each fails with ``rate``."""
    return float(stats.binom.sf(n - need, n, rate))


def upper_rate(failures: int, trials: int, confidence: float = 0.95) -> float:
    """One-sided Clopper-Pearson upper bound of a rate seen as ``failures`` in ``trials``."""
    if failures >= trials:
        return 1.0
    return float(stats.beta.ppf(confidence, failures + 1, trials - failures))


CARTPOLE_SGD = Check("cartpole-sgd", ("env=cartpole", "sweep.algo=[ppo,bppo]", "total_steps=150000", "eval_every=0"),
                     seeds=3, threshold=475, need=1)
CARTPOLE_PPO_BRAX = Check("cartpole-ppo-brax", ("env=cartpole", "algo=ppo", "total_steps=150000",
                                                "conventions=brax", "unroll_length=8", "eval_every=0"),
                          seeds=3, threshold=475, need=1)
CARTPOLE_NATURAL = Check("cartpole-natural", ("env=cartpole", "sweep.algo=[trpo,btrpo_natural]",
                                              "total_steps=75000", "eval_every=0", "num_envs=4",
                                              "num_steps=16"), seeds=3, threshold=475, need=1)
LUNAR_LANDER = Check("lunar-lander-ppo", ("env=lunar_lander", "algo=ppo", "total_steps=30720",
                                          "eval_every=0", "progress=false"),
                     seeds=3, threshold=-100, need=1, runner="cli")

BREAKOUT_MINATAR = Check("breakout-minatar-ppo", ("env=gymnax:Breakout-MinAtar", "algo=ppo", "num_envs=8",
                                                "num_steps=64", "lr=1e-3", "total_steps=8192", "eval_every=0"),
                         seeds=3, threshold=0.6, need=1)

PROCGEN_COINRUN = Check("procgen-coinrun-ppo", ("env=procgen:coinrun", "algo=ppo", "network.frame_pool=8",
                                                "num_envs=16", "num_steps=64", "total_steps=32768", "eval_every=0"),
                        seeds=5, threshold=4.0, need=1)

MEMORY_CHAIN_GRU = Check("memory-chain-gru", ("env=memory_chain", "sweep.algo=[ppo,bppo]", "network.core=gru",
                                            "network.core_size=32", "num_envs=8", "num_steps=32",
                                            "minibatches=2", "total_steps=6144", "eval_every=0"),
                         seeds=3, threshold=0.8, need=2, runner="jit-suite")

CHECKS = {c.name: c for c in (CARTPOLE_SGD, CARTPOLE_PPO_BRAX, CARTPOLE_NATURAL, LUNAR_LANDER,
                              BREAKOUT_MINATAR, PROCGEN_COINRUN, MEMORY_CHAIN_GRU)}
