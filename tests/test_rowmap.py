"""``update_rows``: SGD's gradients mapped over the vmapped rows (``overlap_jax.core.rowmap``) give what
the vmapped gradients give, keep every convolution ungrouped, and ``auto`` picks them for the
IMPALA CNN on a GPU only."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from overlap_jax.core import networks
from overlap_jax.core.rowmap import rowwise
from overlap_jax.core.trainer import Trainer, seed_keys

from conftest import load
from helpers import assert_trees_close

MINATAR = ["env=gymnax:Breakout-MinAtar", "algo=bppo", "num_envs=2", "num_steps=8", "epochs=2",
           "minibatches=2", "total_steps=16", "eval_every=0", "network.policy_hidden=[16]",
           "network.value_hidden=[16]"]


def _eqns(jaxpr, primitive: str) -> list[dict]:
    """The params of every ``primitive`` equation in ``jaxpr``, nested ones too."""
    out = []
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == primitive:
            out.append(eqn.params)
        for v in eqn.params.values():
            for sub in (v if isinstance(v, (list, tuple)) else [v]):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    out += _eqns(inner, primitive)
    return out


def _convs(jaxpr) -> list[tuple[int, int]]:
    """(feature_group_count, batch_group_count) of every convolution in ``jaxpr``."""
    return [(p["feature_group_count"], p["batch_group_count"]) for p in _eqns(jaxpr, "conv_general_dilated")]


def test_mapped_gradients_equal_vmapped_ones_under_two_vmaps_a_scan_and_closures():
    """A per-row loss closing over a float and an int of its row, inside a scan, under two vmap
    levels: the mapped gradients equal the vmapped ones, and each row equals its program alone."""
    def prog(w, xs, c, n, wrap):
        def body(w, x):
            loss = lambda w, x: (jnp.sum(jnp.tanh(x @ w) * c) ** 2 + n, c)  # noqa: E731
            (v, _), g = wrap(jax.value_and_grad(loss, has_aux=True))(w, x)
            return w - 0.1 * g, v
        return jax.lax.scan(body, w, xs)

    k = jax.random.split(jax.random.key(0), 2)
    w = jax.random.normal(k[0], (2, 3, 4, 5))
    xs = jax.random.normal(k[1], (2, 3, 6, 7, 4))
    c, n = jnp.arange(6.0).reshape(2, 3), jnp.arange(6).reshape(2, 3)
    run = lambda wrap: jax.jit(jax.vmap(jax.vmap(lambda *a: prog(*a, wrap))))(w, xs, c, n)  # noqa: E731
    mapped, vmapped = run(rowwise), run(lambda f: f)
    assert_trees_close(mapped, vmapped)
    alone = jax.jit(lambda *a: prog(*a, lambda f: f))(w[1, 2], xs[1, 2], c[1, 2], n[1, 2])
    assert_trees_close(jax.tree.map(lambda x: x[1, 2], mapped), alone)
    # not vmapped at all, it is the function itself
    assert_trees_close(jax.jit(lambda *a: prog(*a, rowwise))(w[0, 0], xs[0, 0], c[0, 0], n[0, 0]),
                       jax.jit(lambda *a: prog(*a, lambda f: f))(w[0, 0], xs[0, 0], c[0, 0], n[0, 0]))


def test_mapped_cnn_gradients_keep_every_convolution_ungrouped():
    """Vmapped per-row kernels become grouped convolutions (the slow backward pass on GPUs);
    mapped, every convolution of the forward and backward pass has groups of 1."""
    cnn = networks.ImpalaCNN(conv_impl="lax")  # the GPU's convolutions (CPU: patches, no groups)
    x = jnp.zeros((3, 4, 16, 16, 3))
    params = jax.vmap(cnn.init, in_axes=(0, None))(jax.random.split(jax.random.key(0), 3), x[0])
    grad = jax.grad(lambda p, x: jnp.sum(cnn.apply(p, x)))
    grouped = _convs(jax.make_jaxpr(jax.vmap(grad))(params, x).jaxpr)
    mapped = _convs(jax.make_jaxpr(jax.vmap(rowwise(grad)))(params, x).jaxpr)
    assert grouped and any(g != (1, 1) for g in grouped)
    assert len(mapped) == len(grouped) and all(g == (1, 1) for g in mapped)


@pytest.mark.parametrize("algo", ["bppo", "trpo"])
def test_an_update_with_mapped_rows_equals_the_vmapped_one(algo):
    """MinAtar's CNN, 3 rows, one update (rollout, epochs of minibatches, or the natural step's
    critic epochs): ``update_rows=map`` and ``vmap`` give the same parameters to float32 rounding."""
    out, loops = {}, {}
    for mode in ("map", "vmap"):
        cfg = load(*MINATAR, f"algo={algo}", f"update_rows={mode}")
        tr = Trainer(cfg.static)
        assert tr.model.rows_mapped == (mode == "map")
        h = cfg.hyper.as_arrays()
        states = jax.vmap(lambda k: tr.init(k, h))(seed_keys(0, 3))
        step = jax.vmap(lambda st: tr.update(st, h)[0].params)
        out[mode] = jax.jit(step)(states)
        loops[mode] = len(_eqns(jax.make_jaxpr(step)(states).jaxpr, "scan"))
    assert loops["map"] > loops["vmap"]  # the rows' lax.map, inside the minibatch scan
    assert_trees_close(out["map"], out["vmap"])
    assert not np.allclose(np.asarray(jax.tree.leaves(out["map"])[0][0]),
                           np.asarray(jax.tree.leaves(out["map"])[0][1]))  # the rows differ


def test_auto_maps_the_impala_cnn_on_a_gpu_only(monkeypatch):
    impala = (*MINATAR, "network.torso=impala")
    assert not Trainer(load(*impala).static).model.rows_mapped  # the CPU
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    assert Trainer(load(*impala).static).model.rows_mapped
    assert not Trainer(load(*impala, "update_rows=vmap").static).model.rows_mapped
    assert not Trainer(load(*MINATAR).static).model.rows_mapped  # the small CNN: faster vmapped
    assert Trainer(load(*MINATAR, "update_rows=map").static).model.rows_mapped
    assert not Trainer(load("env=cartpole").static).model.rows_mapped  # an MLP
