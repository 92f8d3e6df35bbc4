"""Recurrent cores: the GRU and LSTM cells as pure functions of their weights, their state, and
the unroll over a sequence that restarts the state where an episode ended.

A core sits between a network's torso and its head (``networks.Core`` declares the weights and
calls ``unroll``). Its state lives in the rollout's carry (``TrainState.core``), one per env and
network; the update re-runs ``unroll`` over each stored sequence from the state stored at its
start (docs/recurrent.md). Both read the same functions, so the update's first forward pass
reproduces the rollout's log-probabilities to float32 rounding.

The reset rule, the one place it is written: after the step whose episode ended (terminated or
truncated), the state becomes ``initial_state`` (zeros) before the next observation is read.
The cell's output at the step itself still comes from the episode's own state.

The input projection of every step is one matmul outside the time loop (``unroll``); only the
recurrent matmul [B, H] x [H, k H] runs per step.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

Array = jax.Array

CORES = ("none", "gru", "lstm")
"""``network.core``: ``none`` (feed-forward), ``gru`` (Cho et al. 2014) or ``lstm`` (Hochreiter &
Schmidhuber 1997), each after a dense layer of ``core_size`` units."""

GATES = {"gru": 3, "lstm": 4}
"""Blocks of ``size`` columns in each cell's fused weights (GRU: reset, update, candidate; LSTM:
input, forget, cell, output)."""


class CellWeights(NamedTuple):
    """A cell's fused weights: ``wi`` [F, k H] and ``bi`` [k H] on the input, ``wh`` [H, k H]
    and ``bh`` [k H] on the state (k = ``GATES[kind]``)."""

    wi: Array
    bi: Array
    wh: Array
    bh: Array


def recurrent(core: str) -> bool:
    """Whether ``network.core`` names a recurrent core."""
    return core != "none"


def initial_state(core: str, size: int, batch: int) -> Any:
    """The state of ``batch`` fresh sequences: zeros [batch, size] (GRU: h; LSTM: (c, h))."""
    zero = jnp.zeros((batch, size), jnp.float32)
    return (zero, zero) if core == "lstm" else zero


def reset(state: Any, done: Array) -> Any:
    """``state`` [B, ...] with the rows where ``done`` [B] back at ``initial_state`` (zeros)."""
    return jax.tree.map(lambda s: jnp.where(done[:, None], jnp.zeros_like(s), s), state)


def state_floats(core: str, size: int) -> int:
    """Floats of one env's state of one network's core."""
    return 0 if not recurrent(core) else (2 if core == "lstm" else 1) * size


def activation_floats(core: str, size: int) -> int:
    """Floats one step of a core keeps for its backward pass: the dense layer's output, the
    gates and the state (the memory planner's count)."""
    return 0 if not recurrent(core) else (1 + GATES[core] + state_floats(core, size) // size) * size


def gru_cell(gi: Array, h: Array, w: CellWeights) -> Array:
    """One GRU step from the projected input ``gi`` = x wi + bi [B, 3H]: r, z gates, candidate
    n = tanh(gi_n + r * (h wh_n + bh_n)), h' = (1 - z) n + z h."""
    gh = h @ w.wh + w.bh
    ir, iz, i_n = jnp.split(gi, 3, axis=-1)
    hr, hz, h_n = jnp.split(gh, 3, axis=-1)
    r, z = jax.nn.sigmoid(ir + hr), jax.nn.sigmoid(iz + hz)
    n = jnp.tanh(i_n + r * h_n)
    return (1.0 - z) * n + z * h


def lstm_cell(gi: Array, state: tuple[Array, Array], w: CellWeights) -> tuple[Array, Array]:
    """One LSTM step from the projected input ``gi`` [B, 4H]: (c, h) -> (c', h')."""
    c, h = state
    i, f, g, o = jnp.split(gi + h @ w.wh + w.bh, 4, axis=-1)
    c = jax.nn.sigmoid(f) * c + jax.nn.sigmoid(i) * jnp.tanh(g)
    return c, jax.nn.sigmoid(o) * jnp.tanh(c)


def output(core: str, state: Any) -> Array:
    """What a cell passes to the head: h (the LSTM's second component)."""
    return state[1] if core == "lstm" else state


def unroll(core: str, w: CellWeights, state: Any, x: Array, done: Array) -> tuple[Any, Array]:
    """The cell over sequences: ``x`` [B, L, F] (batch-major), ``done`` [B, L] (the episode ended
    at that step), ``state`` [B, ...] at the first step. Returns the state after the last step
    (reset where it ended an episode) and the outputs [B, L, H]."""
    cell = lstm_cell if core == "lstm" else gru_cell
    if x.shape[1] == 1:  # one step (the rollout's, the evaluation's): no loop in the program
        s = cell(x[:, 0] @ w.wi + w.bi, state, w)
        return reset(s, done[:, 0]), output(core, s)[:, None]
    gi = jnp.swapaxes(x @ w.wi + w.bi, 0, 1)  # every step's input projection at once, time-major

    def step(s, inputs):
        g, d = inputs
        s = cell(g, s, w)
        return reset(s, d), output(core, s)

    state, ys = jax.lax.scan(step, state, (gi, jnp.swapaxes(done, 0, 1)))
    return state, jnp.swapaxes(ys, 0, 1)
