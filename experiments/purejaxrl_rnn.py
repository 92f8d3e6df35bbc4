"""Recurrent PPO against PureJaxRL's ``ppo_rnn.py`` at PureJaxRL's own settings (issue 50).

    git clone https://github.com/luchris429/purejaxrl /tmp/purejaxrl     # not part of this repo
    python experiments/purejaxrl_rnn.py --purejaxrl /tmp/purejaxrl --seeds 32
    python experiments/purejaxrl_rnn.py --purejaxrl /tmp/purejaxrl --seeds 32 --env MemoryChain-bsuite
    python experiments/purejaxrl_rnn.py --purejaxrl /tmp/purejaxrl --seeds 32 --total-steps 51200 --speed 2
    # the two sides at once, one process each (each program uses about one core of XLA:CPU),
    # then the comparison from their CSVs:
    python experiments/purejaxrl_rnn.py --purejaxrl /tmp/purejaxrl --seeds 32 --side purejaxrl --out P.csv &
    python experiments/purejaxrl_rnn.py --purejaxrl /tmp/purejaxrl --seeds 32 --side ours --out O.csv
    python experiments/purejaxrl_rnn.py --combine P.csv O.csv --out BOTH.csv

Both run in this process (or, with ``--side``, one each), each as one program vmapped over
``--seeds`` seeds, one after the other: PureJaxRL's ``make_train`` unmodified (``ppo_rnn.py``'s ``__main__`` config: CartPole-v1,
4 envs x 128 steps, 4 epochs x 4 minibatches of whole 128-step env sequences, lr 2.5e-4
annealed, ent 0.01, clip 0.2, 5e5 steps; a 128-unit dense layer, a 128-unit GRU, 128-unit ReLU
heads; ``--env`` swaps the gymnax id) and ``overlap_jax``'s CLI program (``train.run``) at the
same layout and values: ``network.core=gru network.core_size=128``, 128-unit ReLU heads,
``conventions=purejaxrl`` (value clipping at 0.2, a time limit ends the return, no observation
normalisation). One difference stays: PureJaxRL's actor and critic share one GRU, ours each have
their own (docs/recurrent.md says why), so ours runs two cores. The score of a seed is
PureJaxRL's statistic, the mean return of the episodes that ended in the last 10 updates;
printed per program: mean, median, wall seconds (compile included) and env steps/s, and a
two-sided Mann-Whitney U test of ours against PureJaxRL. ``--speed R`` times instead the two
whole-training programs as single jitted programs (PureJaxRL's ``make_train``; ours
``trainer.make_train``, the same training as the CLI's chunks), compile and execution apart,
R rounds alternating which goes first. PureJaxRL's modules are imported with
``purejaxrl_cartpole.py``'s adapters (navix stand-in, gymnax 0.0.x's ``done``) and one more for
flax >= 0.8, whose ``GRUCell`` takes its size as a required ``features`` and whose
``initialize_carry`` is ``(rng, input_shape)``: ``ppo_rnn.py``'s ``nn.GRUCell()`` gets a cell whose
size is its carry's (what flax 0.7's did; the cell's computation is flax's own) and
``ScannedRNN.initialize_carry(batch, size)`` the zeros flax 0.7 returned. And one for XLA:CPU:
flax's orthogonal initialiser (LAPACK's QR) vmapped over 32 seeds hangs there (``networks.
orthogonal``'s docstring; seen here: ``ppo_rnn.py``'s init at 32 seeds made no progress in 5 min
at 5% CPU, at 2 seeds it ran), so ``ppo_rnn.py``'s ``orthogonal`` and its GRU's recurrent
initialiser are ``overlap_jax.core.networks.orthogonal`` (Gram-Schmidt: orthogonal matrices of the
same law, other draws, the same gains).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from typing import Any

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (ROOT, os.path.join(ROOT, "experiments")):
    if p not in sys.path:
        sys.path.insert(0, p)

import numpy as np  # noqa: E402
import purejaxrl_cartpole as pjc  # noqa: E402  (the adapters, the scores)

RNN_CONFIG = dict(pjc.PJRL_CONFIG)
"""PureJaxRL ppo_rnn.py's ``__main__`` configuration: ppo.py's values (DEBUG off)."""

OURS_RNN = [o for o in pjc.OURS if not o.startswith(("network.activation", "network.policy_hidden",
                                                       "network.value_hidden", "normalize_obs"))] + [
    "conventions=purejaxrl", "network.core=gru", "network.core_size=128", "network.activation=relu",
    "network.policy_hidden=[128]", "network.value_hidden=[128]"]
"""Our overrides for ppo_rnn.py's layout and values (its env: ``--env``)."""

ENVS = {"CartPole-v1": "cartpole", "MemoryChain-bsuite": "memory_chain"}


def adapt(module) -> None:
    """``ppo_rnn.py``'s flax 0.7 calls on today's flax, and its orthogonal initialiser (the
    module docstring)."""
    import flax.linen as nn
    import jax.numpy as jnp

    from overlap_jax.core.networks import orthogonal

    class GRUCell(nn.GRUCell):  # its __call__ reads the size from the carry; features is unused there
        features: int = 0
        recurrent_kernel_init: Any = orthogonal()

    class Linen:
        def __getattr__(self, name):
            return GRUCell if name == "GRUCell" else getattr(nn, name)

    module.nn = Linen()
    module.orthogonal = orthogonal
    module.ScannedRNN.initialize_carry = staticmethod(lambda batch, size: jnp.zeros((batch, size)))


def describe(name: str, s, ref, secs: float, steps: int) -> str:
    return (f"{name:<24} mean {s.mean():7.2f}  median {np.median(s):7.2f}  ({secs:5.0f} s, "
            f"{steps / secs:,.0f} env steps/s)") + pjc.against(s, ref)


def speed(a: argparse.Namespace, rounds: int) -> None:
    """Compile and execution seconds of both programs, ``rounds`` times, alternating the order."""
    import jax

    from overlap_jax.run import config, rows
    from overlap_jax.core.trainer import make_train

    module = pjc.purejaxrl_module(a.purejaxrl, "ppo_rnn")
    adapt(module)
    keys = jax.vmap(jax.random.PRNGKey)(np.arange(a.seeds))
    theirs = jax.jit(jax.vmap(module.make_train(dict(RNN_CONFIG, ENV_NAME=a.env, TOTAL_TIMESTEPS=float(a.total_steps)))))
    cfg = config.load([f"env={ENVS[a.env]}" if o.startswith("env=") else o for o in OURS_RNN]
                      + [f"seeds={a.seeds}", f"total_steps={a.total_steps}"])
    row_keys, hyper = rows.row_inputs(cfg, rows.rows(cfg))
    ours = jax.jit(jax.vmap(make_train(cfg)))
    programs = {"PureJaxRL ppo_rnn.py": (theirs, (keys,)), "ours, network.core=gru": (ours, (row_keys, hyper))}
    for r in range(rounds):
        for name in (list(programs) if r % 2 == 0 else list(programs)[::-1]):
            fn, args = programs[name]
            t = time.perf_counter()
            compiled = fn.lower(*args).compile()
            t1 = time.perf_counter()
            jax.block_until_ready(compiled(*args))
            t2 = time.perf_counter()
            steps = a.seeds * a.total_steps
            print(f"round {r}: {name:<24} compile {t1 - t:5.1f} s, run {t2 - t1:6.1f} s = "
                  f"{steps / (t2 - t1):,.0f} env steps/s", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--purejaxrl", help="a checkout of github.com/luchris429/purejaxrl")
    p.add_argument("--seeds", type=int, default=32)
    p.add_argument("--total-steps", type=int, default=500_000)
    p.add_argument("--env", default="CartPole-v1", choices=list(ENVS))
    p.add_argument("--out", default=None, help="CSV of the per-seed scores")
    p.add_argument("--speed", type=int, default=0, metavar="ROUNDS", help="time the programs instead")
    p.add_argument("--side", choices=("both", "purejaxrl", "ours"), default="both",
                   help="train one side only (its CSV: --out), to run the two at once")
    p.add_argument("--combine", nargs="+", metavar="CSV", help="compare the sides' CSVs, training nothing")
    a = p.parse_args(argv)
    if a.combine:
        return combine(a.combine, a.out)
    if not a.purejaxrl and a.side != "ours":
        p.error("--purejaxrl DIR is needed (a checkout of github.com/luchris429/purejaxrl)")
    if a.speed:
        speed(a, a.speed)
        return 0
    steps = a.seeds * a.total_steps
    scores: dict[str, np.ndarray] = {}
    ref = None
    if a.side in ("both", "purejaxrl"):
        t = time.perf_counter()
        adapt(pjc.purejaxrl_module(a.purejaxrl, "ppo_rnn"))
        ref = scores[PJRL] = pjc.purejaxrl_scores(a.purejaxrl, a.seeds, a.total_steps, "ppo_rnn",
                                                  dict(RNN_CONFIG, ENV_NAME=a.env))
        print(describe("PureJaxRL ppo_rnn.py", ref, None, time.perf_counter() - t, steps), flush=True)
    if a.side in ("both", "ours"):
        ours_overrides = [f"env={ENVS[a.env]}" if o.startswith("env=") else o for o in OURS_RNN]
        t = time.perf_counter()
        scores[OURS] = pjc.our_scores(ours_overrides, a.seeds, a.total_steps)
        print(describe("ours, network.core=gru", scores[OURS], ref, time.perf_counter() - t, steps), flush=True)
    if a.out:
        write_scores(a.out, a.env, scores)
    return 0


PJRL, OURS = "purejaxrl ppo_rnn.py", "ours gru"  # the CSV's program names


def write_scores(path: str, env: str, scores: dict[str, np.ndarray]) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["program", "env", "seed", "score"])
        for name, s in scores.items():
            for i, v in enumerate(s):
                w.writerow([name, env, i, round(float(v), 3)])


def combine(paths: list[str], out: str | None) -> int:
    """The comparison from per-side CSVs (``--side``): each side's mean, median and seeds at
    500, and the Mann-Whitney test of ours against PureJaxRL; ``out``: both sides in one CSV."""
    rows = []
    for path in paths:
        with open(path, newline="") as f:
            rows += list(csv.DictReader(f))
    envs = {r["env"] for r in rows}
    if len(envs) != 1 or {r["program"] for r in rows} != {PJRL, OURS}:
        raise SystemExit(f"--combine needs both programs' scores on one env; got {sorted(envs)} and "
                         f"{sorted({r['program'] for r in rows})}")
    scores = {name: np.array([float(r["score"]) for r in rows if r["program"] == name]) for name in (PJRL, OURS)}
    for name, s in scores.items():
        print(f"{name:<24} mean {s.mean():7.2f}  median {np.median(s):7.2f}  at 500: {int((s >= 500).sum())}/"
              f"{len(s)}  lowest {s.min():.1f}" + (pjc.against(s, scores[PJRL]) if name == OURS else ""))
    if out:
        write_scores(out, envs.pop(), scores)
    return 0


if __name__ == "__main__":
    sys.exit(main())
