"""The IMPALA CNN's cost as the trainer pays it: a gradient step over a minibatch of frames and a
rollout step's forward pass, each vmapped over R rows with per-row parameters (as every row of a
grid has its own networks), for each conv implementation (``Conv.impl``: ``lax`` is
``lax.conv_general_dilated``, which under vmap with per-row kernels becomes a grouped
convolution; ``patches`` is image patches times the kernel matrix, a batched matmul).

    python experiments/conv_bench.py --rows 1,3 --batch 2048 --frames 64 --repeats 5

Why (2026-12-21, H100): the Procgen program (12 rows, 3 rows per sequential chunk, batch 64 x 256,
3 epochs of 8 minibatches of 2,048 frames, two IMPALA CNNs per row) did not finish its first
25-update chunk (1.2M env steps) in about 250 s with the GPU at 100%: a tenth or less of what its
FLOPs (~20 TFLOP per row and update) should take. This script separates the CNN from the env.

Prints per implementation and row count: ms per gradient step, ms per rollout forward, and the
frames/s they imply (rows x batch / time). Implementations alternate within a repeat; medians.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from overlap_jax.core.networks import ImpalaCNN  # noqa: E402


def programs(impl: str, rows: int, batch: int, frames: int, side: int = 64):
    """(params, grad_step, forward, x_train, x_roll): jitted and vmapped over ``rows``; an impl
    ``<conv>+map`` maps over the rows with ``lax.map`` instead (one row's program, R times in
    sequence), which keeps each conv ungrouped."""
    conv, _, over = impl.partition("+")
    net = ImpalaCNN(conv_impl=conv)
    x1 = jnp.zeros((1, side, side, 3), jnp.float32)
    params = jax.vmap(net.init, in_axes=(0, None))(jax.random.split(jax.random.key(0), rows), x1)
    x_train = jax.random.uniform(jax.random.key(1), (rows, batch, side, side, 3))
    x_roll = jax.random.uniform(jax.random.key(2), (rows, frames, side, side, 3))

    def loss(p, x):  # a scalar of every feature, so the backward pass covers every conv
        return jnp.mean(jnp.square(net.apply(p, x)))

    rowwise = (lambda f: lambda *a: jax.lax.map(lambda t: f(*t), a)) if over == "map" else jax.vmap
    grad_step = jax.jit(rowwise(jax.grad(loss)))
    forward = jax.jit(rowwise(net.apply))
    return params, grad_step, forward, x_train, x_roll


def timed(f, *args) -> float:
    t = time.perf_counter()
    jax.block_until_ready(f(*args))
    return time.perf_counter() - t


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rows", default="1,3")
    p.add_argument("--impls", default="lax,patches,lax+map")
    p.add_argument("--batch", type=int, default=2048, help="frames per gradient step (a minibatch)")
    p.add_argument("--frames", type=int, default=64, help="frames per rollout forward (num_envs)")
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    print(f"jax {jax.__version__} on {jax.devices()[0].device_kind}; IMPALA CNN, 64x64x3 frames")
    for rows in (int(r) for r in a.rows.split(",")):
        progs = {i: programs(i, rows, a.batch, a.frames) for i in a.impls.split(",")}
        t_compile = {}
        for i, (params, g, f, xt, xr) in progs.items():
            t_compile[i] = timed(g, params, xt) + timed(f, params, xr)
        times = {i: ([], []) for i in progs}
        for _ in range(a.repeats):
            for i, (params, g, f, xt, xr) in progs.items():
                times[i][0].append(timed(g, params, xt))
                times[i][1].append(timed(f, params, xr))
        for i, (tg, tf) in times.items():
            mg, mf = float(np.median(tg)), float(np.median(tf))
            print(f"rows={rows} impl={i:8s} grad {1e3 * mg:8.2f} ms ({rows * a.batch / mg:,.0f} frames/s) | "
                  f"rollout forward {1e3 * mf:7.2f} ms ({rows * a.frames / mf:,.0f} frames/s) | "
                  f"first calls {t_compile[i]:.1f} s")


if __name__ == "__main__":
    main()
