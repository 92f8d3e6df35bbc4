"""Devices: the row axis of a program split over a 1-D mesh of the local devices.

Every program of a run is ``jit(shard_map(vmap(fn)))`` over a ``Mesh`` with one axis, ``rows``;
inputs are placed with ``NamedSharding`` and each device runs the vmapped program on its own
rows, with no communication. R is padded to a multiple of the device count with copies of the
last row; padding never reaches an output (``unpad``).
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from overlap_jax.envs.base import AXIS  # "rows"; declared with the envs: the host bridge needs it


def row_mesh(devices: Sequence[Any] | None = None) -> Mesh:
    """A 1-D mesh (axis ``rows``) over ``devices`` (default: all local devices)."""
    return Mesh(np.asarray(list(devices or jax.local_devices())), (AXIS,))


def pad_rows(tree: Any, size: int) -> Any:
    """Pad the leading axis of every leaf to ``size`` with copies of the last row."""
    def pad(x):
        n = x.shape[0]
        if n == size:
            return x
        return jnp.concatenate([x, jnp.repeat(x[-1:], size - n, axis=0)])
    return jax.tree.map(pad, tree)


def place(tree: Any, mesh: Mesh) -> Any:
    """Put ``tree`` (leading row axis) on ``mesh``, the row axis split over its devices."""
    return jax.device_put(tree, NamedSharding(mesh, P(AXIS)))


def sharded(fn: Callable, mesh: Mesh, in_axes: tuple[int | None, ...],
            donate: tuple[int, ...] = ()) -> Callable:
    """``jit(shard_map(vmap(fn, in_axes)))``: arguments with ``in_axes`` 0 and every output have a
    leading row axis, split over the mesh (``None``: one value, replicated); each device runs the
    vmapped program on its own rows, with no communication."""
    specs = tuple(P(AXIS) if a == 0 else P() for a in in_axes)
    # check_vma=False: there are no collectives to check, and loops that start from constants
    # (the evaluation's while_loop) would otherwise need pcast on every carry
    f = jax.shard_map(jax.vmap(fn, in_axes=in_axes), mesh=mesh, in_specs=specs, out_specs=P(AXIS),
                      check_vma=False)
    shardings = tuple(NamedSharding(mesh, sp) for sp in specs)
    return jax.jit(f, in_shardings=shardings, out_shardings=NamedSharding(mesh, P(AXIS)),
                   donate_argnums=donate)


def unpad(tree: Any, n: int) -> Any:
    """The first ``n`` rows of every leaf (drops the padding)."""
    return jax.tree.map(lambda x: x[:n], tree)
