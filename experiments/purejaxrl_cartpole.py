"""PPO against PureJaxRL's ``ppo.py`` on gymnax CartPole-v1 at PureJaxRL's own settings (issue 34).

    git clone https://github.com/luchris429/purejaxrl /tmp/purejaxrl     # not part of this repo
    python experiments/purejaxrl_cartpole.py --purejaxrl /tmp/purejaxrl --seeds 32
    python experiments/purejaxrl_cartpole.py --purejaxrl /tmp/purejaxrl --seeds 32 \\
        --variant default= --variant pjrl=conventions=purejaxrl

Both run in this process, each as one program vmapped over ``--seeds`` seeds: PureJaxRL's
``make_train`` unmodified (its ``__main__`` config, 4 envs x 128 steps, 4 epochs x 4 minibatches,
lr 2.5e-4 annealed, ent 0.01, clip 0.2, 5e5 steps), and ``overlap_jax``'s CLI program
(``train.run``) at the same layout and values with ``normalize_obs=false``, plus each
``--variant NAME=key=value,key=value`` (our options that PureJaxRL's conventions differ in; the
default variants below). The score of a seed is PureJaxRL's statistic: the mean return of the
episodes that ended in the last 10 updates. Prints, per variant, the mean and median over seeds,
the seeds >= 475, and a two-sided Mann-Whitney U test against PureJaxRL; writes the per-seed
scores to ``--out`` (CSV).

Two adapters let the unmodified file run against today's packages: PureJaxRL's ``wrappers.py``
imports ``navix`` (unused by ``ppo.py``), so an empty stand-in module is registered when it is not
installed; and gymnax 1.0 returns ``terminated, truncated`` from ``step`` where PureJaxRL (written
for gymnax 0.0.x) unpacks one ``done``, so ``ppo.py`` gets a ``gymnax.make`` whose envs return
``done = terminated or truncated``, what gymnax 0.0.x returned.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import os
import sys
import time
import types

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import jax  # noqa: E402
from scipy import stats  # noqa: E402

from overlap_jax.run import config, loggers, train  # noqa: E402

sys.path.insert(0, os.path.join(ROOT, "tests"))
import learning  # noqa: E402  (tests/learning.py: the score of a seed)

PJRL_CONFIG = {"LR": 2.5e-4, "NUM_ENVS": 4, "NUM_STEPS": 128, "TOTAL_TIMESTEPS": 5e5,
               "UPDATE_EPOCHS": 4, "NUM_MINIBATCHES": 4, "GAMMA": 0.99, "GAE_LAMBDA": 0.95,
               "CLIP_EPS": 0.2, "ENT_COEF": 0.01, "VF_COEF": 0.5, "MAX_GRAD_NORM": 0.5,
               "ACTIVATION": "tanh", "ENV_NAME": "CartPole-v1", "ANNEAL_LR": True, "DEBUG": False}
"""PureJaxRL ppo.py's ``__main__`` configuration (DEBUG off: no per-step printing)."""

OURS = ["env=cartpole", "algo=ppo", "num_envs=4", "num_steps=128", "epochs=4", "minibatches=4",
        "lr=2.5e-4", "anneal_lr=true", "gamma=0.99", "gae_lambda=0.95", "clip_eps=0.2",
        "ent_coef=0.01", "vf_coef=0.5", "max_grad_norm=0.5", "network.activation=tanh",
        "network.policy_hidden=[64,64]", "network.value_hidden=[64,64]", "network.init=orthogonal",
        "normalize_obs=false", "adam_eps=1e-5", "eval_every=0", "progress=false"]
"""Our overrides for the same layout and values (the rest of PureJaxRL's choices are our
defaults: orthogonal gains sqrt 2 / 0.01 / 1, one Adam and one global-norm clip over actor and
critic, advantages normalised per minibatch, the lr annealed per update)."""

VARIANTS = {"default": "", "vf_clip": "vf_clip=0.2", "terminate": "truncation=terminate",
            "conventions=purejaxrl": "conventions=purejaxrl"}
"""Ours as is, then each of PureJaxRL's two differing conventions alone, then both
(``conventions=purejaxrl``: vf_clip=0.2, truncation=terminate; normalize_obs=false is in OURS)."""
WINDOW = learning.WINDOW  # updates whose finished episodes make a seed's score


class _OneDone:
    """A gymnax 1.0 env whose ``step`` returns gymnax 0.0.x's ``(obs, state, reward, done, info)``."""

    def __init__(self, env):
        self._env = env

    def __getattr__(self, name):
        return getattr(self._env, name)

    def step(self, key, state, action, params=None):
        obs, state, reward, terminated, truncated, info = self._env.step(key, state, action, params)
        return obs, state, reward, terminated | truncated, info


def _gymnax_0_api():
    import gymnax

    def make(name, **kw):
        env, params = gymnax.make(name, **kw)
        return _OneDone(env), params

    return types.SimpleNamespace(make=make)


def purejaxrl_module(path: str, name: str):
    """PureJaxRL's ``purejaxrl/<name>.py`` from the checkout at ``path``, imported with the two
    adapters of the module docstring (an empty ``navix`` where it is not installed; gymnax 0.0.x's
    one ``done`` from ``step``)."""
    where = os.path.join(path, "purejaxrl")
    if where not in sys.path:
        sys.path.insert(0, where)
    try:
        importlib.import_module("navix")
    except ImportError:
        sys.modules["navix"] = types.ModuleType("navix")
    module = importlib.import_module(name)
    module.gymnax = _gymnax_0_api()
    return module


def purejaxrl_scores(path: str, seeds: int, total_steps: int, name: str = "ppo",
                     settings: dict | None = None) -> np.ndarray:
    """Per-seed scores of PureJaxRL's ``<name>.py`` (ppo.py; ppo_rnn.py: experiments/purejaxrl_rnn.py)
    at ``settings`` (default ``PJRL_CONFIG``), imported from the checkout at ``path``."""
    module = purejaxrl_module(path, name)
    cfg = dict(settings or PJRL_CONFIG, TOTAL_TIMESTEPS=float(total_steps))
    out = jax.jit(jax.vmap(module.make_train(cfg)))(jax.vmap(jax.random.PRNGKey)(np.arange(seeds)))
    info = jax.device_get(out["metrics"] if "metrics" in out else out["metric"])  # [seeds, updates, steps, envs]
    done = info["returned_episode"][:, -WINDOW:].reshape(seeds, -1)
    ret = info["returned_episode_returns"][:, -WINDOW:].reshape(seeds, -1)
    if (done.sum(1) == 0).any():
        raise RuntimeError("a PureJaxRL seed ended no episode in the last 10 updates: widen WINDOW")
    return (ret * done).sum(1) / done.sum(1)


def our_scores(overrides: list[str], seeds: int, total_steps: int) -> np.ndarray:
    """Per-seed scores of the CLI's program (``train.run``) with ``overrides``."""
    cfg = config.load(OURS + [f"seeds={seeds}", f"total_steps={total_steps}"] + overrides)
    mem = loggers.InMemory()
    train.run(cfg, None, log=lambda *_: None, loggers=[mem])
    a = mem.arrays()
    return learning.window_score(a["episode_return"], a["episodes"], WINDOW)


def against(s: np.ndarray, ref: np.ndarray | None) -> str:
    """The two-sided Mann-Whitney U test of scores ``s`` against PureJaxRL's ``ref``, as text
    ("" without a reference)."""
    if ref is None:
        return ""
    u = stats.mannwhitneyu(s, ref, alternative="two-sided")
    return f"  Mann-Whitney vs PureJaxRL: U={u.statistic:.0f} p={u.pvalue:.3f}"


def describe(name: str, s: np.ndarray, ref: np.ndarray | None, secs: float) -> str:
    return (f"{name:<22} mean {s.mean():6.1f}  median {np.median(s):6.1f}  >=475 {int((s >= 475).sum()):2d}/"
            f"{len(s)}  ({secs:5.0f} s)") + against(s, ref)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--purejaxrl", required=True, help="a checkout of github.com/luchris429/purejaxrl")
    p.add_argument("--seeds", type=int, default=32)
    p.add_argument("--total-steps", type=int, default=500_000)
    p.add_argument("--variant", action="append", default=None, metavar="NAME=k=v,k=v",
                   help=f"our variants (default: {', '.join(f'{k}={v}' for k, v in VARIANTS.items())})")
    p.add_argument("--out", default=None, help="CSV of the per-seed scores")
    a = p.parse_args(argv)
    variants = dict(v.split("=", 1) for v in a.variant) if a.variant else VARIANTS
    t = time.perf_counter()
    ref = purejaxrl_scores(a.purejaxrl, a.seeds, a.total_steps)
    print(describe("PureJaxRL ppo.py", ref, None, time.perf_counter() - t), flush=True)
    table = {"purejaxrl ppo.py": ref}
    for name, extra in variants.items():
        t = time.perf_counter()
        s = our_scores([x for x in extra.split(",") if x], a.seeds, a.total_steps)
        table[name] = s
        print(describe(f"ours {name}", s, ref, time.perf_counter() - t), flush=True)
    if a.out:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["variant", "overrides", "seed", "score"])
            for name, s in table.items():
                for i, v in enumerate(s):
                    w.writerow([name, "" if name == "purejaxrl ppo.py" else variants[name], i, round(float(v), 3)])
    return 0


if __name__ == "__main__":
    sys.exit(main())
