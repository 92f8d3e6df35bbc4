"""A function that, vmapped, runs its rows one after another (``lax.map``) instead of as one
batched computation; not vmapped, it is the function itself.

Why: every row of a grid has its own networks, so under the program's vmap over rows each
convolution has per-row kernels and XLA lowers it to a grouped convolution, whose backward pass
is slow on GPUs. Measured on an H200 (experiments/conv_bench.py: the IMPALA CNN, minibatches of
2,048 64x64x3 frames, jax 0.11.2, 2026-12-24), one gradient step took 16.8 ms for 1 row, 700 ms
for 3 vmapped rows and 49.8 ms for the same 3 rows mapped; 1,421 ms against 192 ms at 12 rows.
The rollout's forward pass stays vmapped: it was the faster so (2.4 ms against 4.1 ms, 3 rows).

``rowwise(f)`` is ``jax.custom_batching.custom_vmap`` whose batching rule maps the function
itself over the batched arguments, so a second vmap level is mapped too, and the unbatched
arguments are closed over, not copied. Values ``f`` closes over (the rows' hyperparameters)
become explicit arguments first (``f`` is traced to a jaxpr and its constants passed in), so
they are mapped with the rows.
Each row runs the operations of a single-row program. Not differentiable: wrap a gradient.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
from jax.custom_batching import custom_vmap
from jax.extend.core import ClosedJaxpr, jaxpr_as_fun


def rowwise(f: Callable[..., Any]) -> Callable[..., Any]:
    """``f`` whose vmap is a ``lax.map`` over the batched axis (the rows); see the module."""

    def call(*args):
        leaves, in_tree = jax.tree.flatten(args)
        traced, out_shape = jax.make_jaxpr(lambda *x: f(*jax.tree.unflatten(in_tree, x)),
                                           return_shape=True)(*leaves)
        out = _mapped(traced.jaxpr)(list(traced.consts), leaves)
        return jax.tree.unflatten(jax.tree.structure(out_shape), out)

    return call


def _mapped(jaxpr) -> Callable[..., Any]:
    """``jaxpr`` evaluated on ``(consts, leaves)``, as a ``custom_vmap`` of both."""

    @custom_vmap
    def mapped(consts, leaves):
        return jaxpr_as_fun(ClosedJaxpr(jaxpr, consts))(*leaves)

    @mapped.def_vmap
    def _rule(axis_size: int, in_batched, consts, args):
        del axis_size  # the batched leaves carry it
        leaves, tree = jax.tree.flatten((consts, args))
        flags = jax.tree.leaves(in_batched)

        def one(row):
            it = iter(row)
            return mapped(*jax.tree.unflatten(tree, [next(it) if b else x for x, b in zip(leaves, flags)]))

        out = jax.lax.map(one, [x for x, b in zip(leaves, flags) if b])
        return out, jax.tree.map(lambda _: True, out)

    return mapped
