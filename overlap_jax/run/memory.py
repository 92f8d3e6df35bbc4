"""Memory planning: how many rows fit on a device, and the sequential spans of rows when they
do not all fit.

The footprint of one row is estimated from shapes (``jax.eval_shape`` of the train state and of
one rollout step, nothing compiles) and printed; after compiling, the program's own figure
(``compiled_bytes``) is checked and the plan redone if the estimate was short, or far too long
for a plan of several spans (``replan``). Rows
that would not fit in the device memory (or ``memory_limit_mb``) train as sequential spans of
rows, all of one padded shape, so they share one compiled program.
"""

from __future__ import annotations

import math
import os
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh

from overlap_jax.core.options import ConfigError
from overlap_jax.run.schema import Config
from overlap_jax.core import cores
from overlap_jax.core.networks import torso_floats
from overlap_jax.core.options import Hyper
from overlap_jax.core.rollout import Transition


def tree_bytes(tree: Any) -> int:
    return int(sum(math.prod(x.shape) * np.dtype(x.dtype).itemsize for x in jax.tree.leaves(tree)))


def estimate_row_bytes(trainer: Any, hyper: Hyper, updates_per_call: int, n_metrics: int) -> int:
    """Device bytes one row needs while training, estimated from shapes (nothing compiles).

    The state is counted three times (the input, the output and the scan's working copy), the
    rollout's transitions four times (the trajectory, the flattened batch, the permuted
    minibatch copy and GAE's temporaries; frames at their own dtype, uint8 for pixels), the
    networks' activations over the whole batch 1.25 times (the diagnostics' full-batch passes and
    the minibatch backward passes), a CNN torso's (``cnn_bytes``), plus the metrics of one call.
    On XLA:CPU this came out 1.1-1.8x above ``memory_analysis()`` of the compiled program
    (MountainCar, CartPole; 8k-33k batches; 64- and 256-wide networks); for the IMPALA CNN on
    CPU 0.57x (coinrun, 4 envs x 16 steps: 475 MiB against 828: the CPU's conv as patches holds
    ~9x each conv's input, not counted), where the compiled figure's check replans. Env
    internals that never leave a step (MJX contact buffers) are not in it: the compiled
    program's own figure is checked after compiling (``compiled_bytes``). A recurrent core adds
    its per-step activations to the networks' and its states (``core_bytes``; the state per env
    the rollout carries is in the train state).
    """
    s = trainer.static
    state = jax.eval_shape(trainer.init, jax.random.PRNGKey(0), hyper)
    traj = s.num_steps * tree_bytes(jax.eval_shape(lambda st: transition_shapes(trainer, st), state))
    core = 2 * cores.activation_floats(s.core, s.core_size)  # actor and critic, per step
    activations = s.batch_size * (sum(s.policy_hidden) + sum(s.value_hidden) + core) * 4
    return int(3 * tree_bytes(state) + 4 * traj + 1.25 * activations + cnn_bytes(trainer)
               + core_bytes(trainer) + 4 * updates_per_call * n_metrics)


def core_bytes(trainer: Any) -> int:
    """A recurrent core's states at the sequences' starts (float32, actor and critic), in the
    batch and in its permuted minibatch copy; 0 for a feed-forward policy."""
    s = trainer.static
    return int(2 * 4 * 2 * cores.state_floats(s.core, s.core_size) * s.num_sequences)


def cnn_bytes(trainer: Any) -> int:
    """A CNN torso's activations (float32): kept for the backward pass of one minibatch through
    actor and critic (each its own torso), twice for their gradients, plus one minibatch-sized
    chunk of a full-batch pass (``Trainer.batched``); 0 for an MLP. The frames themselves are in
    the trajectory at their own dtype (uint8 for pixels: ``transition_shapes``)."""
    per_obs = torso_floats(trainer.torso, trainer.frame_shape)
    return int(4 * per_obs * trainer.static.minibatch_size * (2 * 2 + 1))


def transition_shapes(trainer: Any, state: Any) -> Transition:
    """One rollout step's ``Transition`` (for its shapes) from the policy alone: the env's step
    is not traced, which on MJX costs seconds; what it returns has the observation's shape and
    the dtypes that ``VecEnv.step`` gives (float32 rewards and returns, bool flags, int32 steps)."""
    vs = state.env_state
    if trainer.recurrent:  # as ``recurrent_rollout`` stores it: V(final obs), not the observation
        dist_params, value, _ = trainer.model.step(state.params, vs.obs, state.core)
        final = None
        final_value = value if trainer.spec.truncates and trainer.static.truncation == "bootstrap" else None
    else:
        dist_params, value = trainer.model.apply(state.params, vs.obs)
        final = vs.obs if trainer.spec.truncates else None  # as ``rollout`` stores it
        final_value = None
    dist = trainer.head.dist(dist_params)
    raw = dist.sample(seed=state.key)
    logp = dist.log_prob(raw)
    reward = jnp.zeros(vs.t.shape, jnp.float32)
    flag = jnp.zeros(vs.t.shape, bool)
    return Transition(vs.obs, raw, logp, value, reward, flag, flag, final, dist_params, reward, vs.t,
                      final_value)


def compiled_bytes(compiled: Any) -> int | None:
    """Per-device bytes of a compiled program (arguments + outputs + temporaries - aliased),
    or None where the backend does not report them."""
    try:
        m = compiled.memory_analysis()
        return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
                   - m.alias_size_in_bytes)
    except Exception:  # not every backend / version reports it
        return None


LONG = 2.0
"""How far the estimate may exceed the compiled figure per row before a plan of several spans
is redone with fewer: the estimate errs long by design (1.1-1.8x on XLA:CPU's MLPs), but on
MuJoCo Playground's DM Control layout (983,040-transition batches, a 5 x 256 critic) it counted
the critic's activations over the whole batch and came out 3.4-3.7x above the compiled program
(H100, 2026-12-24: humanoid_walk 10,012 MiB a row against 2,705 measured; 5 spans where 2 fit)."""


def replan(p: Plan, n_rows: int, n_devices: int, used: int | None, grow: bool = True) -> Plan | None:
    """A new plan from the compiled program's measured ``used`` bytes per device (+10%), or None
    where the current one stands: fewer rows per span where ``used`` exceeds the budget (and a
    span can be split further); with ``grow``, more rows per span where the plan has several
    spans, the estimate per row is over ``LONG`` times the measured one and fewer spans fit."""
    per_dev = p.rows_per_span // n_devices
    if used is None:
        return None
    measured = math.ceil(1.1 * used / per_dev)
    if used > p.budget_bytes:
        if per_dev <= 1:
            return None
    elif not (grow and p.n_spans > 1 and p.per_row_bytes > LONG * used / per_dev):
        return None
    new = plan(n_rows, measured, p.budget_bytes, n_devices, p.budget_source)
    if used <= p.budget_bytes and new.n_spans >= p.n_spans:
        return None
    return new._replace(basis="measured on the compiled program, +10%")


def _available_ram() -> int:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def device_budget(cfg: Config, mesh: Mesh) -> tuple[int, str]:
    """Bytes one device of ``mesh`` may use for rows, and where the number comes from.
    ``memory_limit_mb`` is taken as given (per device); otherwise 80% of what the device
    reports free (GPU: ``memory_stats()``; CPU: available RAM shared by the CPU devices),
    leaving room for XLA's workspace."""
    if cfg.memory_limit_mb is not None:
        return int(cfg.memory_limit_mb * 2**20), "memory_limit_mb"
    dev = mesh.devices.flat[0]
    stats = dev.memory_stats() if hasattr(dev, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        free = stats["bytes_limit"] - stats.get("bytes_in_use", 0)
        return int(0.8 * free), f"{dev.platform} memory_stats"
    return int(0.8 * _available_ram() / mesh.devices.size), "available RAM"


class Plan(NamedTuple):
    """How R rows are trained: ``n_spans`` sequential passes of one program over ``rows_per_span``
    rows (padded, a multiple of the device count), covering rows [a, b) each (``spans``). A *span*
    is a set of rows; a *chunk* is ``k`` updates of one compiled call (``program.py``)."""

    per_row_bytes: int
    budget_bytes: int
    budget_source: str
    rows_per_span: int
    spans: list[tuple[int, int]]
    basis: str = "estimated from shapes"

    @property
    def n_spans(self) -> int:
        return len(self.spans)


def plan(n_rows: int, per_row_bytes: int, budget_bytes: int, n_devices: int,
         budget_source: str = "") -> Plan:
    """Split ``n_rows`` into the fewest equal spans whose rows fit ``budget_bytes`` per device.
    All spans have one padded shape, so they share one compiled program. When even one row
    per device does not fit, that is the plan (and ``check_fits`` refuses it)."""
    fit = max(1, budget_bytes // max(per_row_bytes, 1))  # rows per device
    per_dev = math.ceil(n_rows / n_devices)
    n_spans = math.ceil(per_dev / fit)
    size = math.ceil(per_dev / n_spans) * n_devices  # rows per span, padded
    spans = [(a, min(a + size, n_rows)) for a in range(0, n_rows, size)]
    return Plan(per_row_bytes, budget_bytes, budget_source, size, spans)


def check_fits(p: Plan, n_devices: int, used: int | None = None) -> None:
    """``ConfigError`` (one line, with the numbers) when one row per device exceeds the budget:
    by the plan's figure (the estimate, or a replan's measured one), or by ``used``, the
    compiled program's bytes per device, where its span holds one row per device already (no
    smaller plan exists). Such a run fails when it allocates (RESOURCE_EXHAUSTED on a GPU,
    the OOM killer on a CPU), after compiling."""
    mib, per_dev = 2**20, p.rows_per_span // n_devices
    if p.per_row_bytes > p.budget_bytes:
        need, basis = p.per_row_bytes, p.basis
    elif used is not None and used > p.budget_bytes and per_dev <= 1:
        need, basis = used, "measured on the compiled program"
    else:
        return
    raise ConfigError(f"one row needs ~{need / mib:,.0f} MiB per device ({basis}) but the budget is "
                      f"{p.budget_bytes / mib:,.0f} MiB per device ({p.budget_source}), and a row cannot be "
                      "split: lower num_envs, num_steps or the network sizes (or set memory_limit_mb= where "
                      "the budget is wrong)")


def describe(p: Plan, n_rows: int, n_devices: int) -> str:
    mib = 2**20
    per_dev = math.ceil(n_rows / n_devices)
    text = (f"memory: ~{p.per_row_bytes / mib:.1f} MiB per row ({p.basis}), "
            f"{n_rows} rows on {n_devices} device(s) = ~{per_dev * p.per_row_bytes / mib:.1f} MiB "
            f"per device; budget {p.budget_bytes / mib:.0f} MiB per device ({p.budget_source})")
    if p.n_spans > 1:
        text += f" -> {p.n_spans} sequential spans of {p.rows_per_span} rows"
    return text


def plan_record(p: Plan) -> dict[str, Any]:
    """``p`` as checkpoint metadata (JSON): a resumed run keeps its rows' spans."""
    return {"per_row_bytes": p.per_row_bytes, "budget_bytes": p.budget_bytes,
            "budget_source": p.budget_source, "rows_per_span": p.rows_per_span,
            "spans": [list(x) for x in p.spans], "basis": p.basis}


def plan_from_record(d: dict[str, Any]) -> Plan:
    return Plan(int(d["per_row_bytes"]), int(d["budget_bytes"]), str(d["budget_source"]),
                int(d.get("rows_per_span", d.get("rows_per_chunk"))),  # the older checkpoints' key
                [tuple(x) for x in d["spans"]],
                str(d.get("basis", "from the checkpoint")))
