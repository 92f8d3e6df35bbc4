"""Actor and critic networks (flax linen) and their action distributions (distrax).

Discrete action spaces get a Categorical head. Continuous ones get a diagonal Gaussian over a
*pre-squash* variable u; the environment receives ``tanh(u)`` (``squash="tanh"``) or
``clip(u, -1, 1)`` (``squash="clip"``). The trainer stores u, so log-probabilities and ratios
are exact: the tanh Jacobian is the same under pi_old and pi_theta and cancels in r.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import distrax
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from overlap_jax.core import cores

Array = jax.Array

ACTIVATIONS = {"tanh": nn.tanh, "relu": nn.relu, "silu": nn.silu, "elu": nn.elu}
INITS = ("orthogonal", "lecun_uniform")
"""Weight initialisations: ``orthogonal`` (gain sqrt(2) for hidden layers, a small gain for the
policy output, 1 for the value output: the usual PPO choice) or ``lecun_uniform`` for every
layer, output included (brax.training's networks). Biases start at zero either way."""


def orthogonal(scale: float = 1.0):
    """Orthogonal initialiser (as ``flax.linen.initializers.orthogonal``) by modified
    Gram-Schmidt in plain array ops.

    Why not flax's: it calls LAPACK's QR, and an XLA:CPU program holding several of those
    batched under ``vmap`` (one per layer: our seeds-vmapped init) was seen to hang forever in
    ``block_until_ready`` (jax 0.10.2, 2 cores; every seed-vmapped Brax config hung 5/5).
    """

    def init(key, shape, dtype=jnp.float32):
        # a dense kernel is [in, out]; a conv kernel [kh, kw, in, out] is orthogonal as the
        # [kh * kw * in, out] matrix (flax's column_axis=-1)
        rows, cols = int(np.prod(shape[:-1])), shape[-1]
        n, m = max(rows, cols), min(rows, cols)
        a = jax.random.normal(key, (n, m), jnp.float32)

        def column(j, q):
            v = q[:, j]
            # remove the components along the previous (already orthonormal) columns
            mask = (jnp.arange(m) < j).astype(q.dtype)
            v = v - q @ (mask * (q.T @ v))
            v = v - q @ (mask * (q.T @ v))  # twice is enough (Kahan's "twice is enough")
            return q.at[:, j].set(v / jnp.linalg.norm(v))

        q = jax.lax.fori_loop(0, m, column, a)
        if rows < cols:
            q = q.T
        return (scale * q).reshape(shape).astype(dtype)

    return init


def _kernel(weight_init: str, gain: float):
    return orthogonal(gain) if weight_init == "orthogonal" else nn.initializers.lecun_uniform()


class Conv(nn.Module):
    """A 2-D convolution, NHWC, its kernel [kh, kw, in, out] as ``nn.Conv``'s. On CPU it is computed
    as image patches times the kernel matrix: XLA:CPU runs a convolution inside a loop (the SGD
    epochs' scan) 5-7x slower than outside one, a matmul not (measured, jax 0.10, 10x10 frames);
    elsewhere it is ``lax.conv_general_dilated`` (cuDNN on GPU). Both compute the same sums.
    ``impl`` (``auto`` | ``lax`` | ``patches``) forces one of the two (experiments/conv_bench.py
    times both: under the trainer's vmap over rows a conv with per-row kernels becomes a grouped
    convolution, which need not be cuDNN's fast path)."""

    features: int
    kernel_size: tuple[int, int]
    strides: tuple[int, int] = (1, 1)
    padding: str = "SAME"
    kernel_init: Callable = nn.initializers.lecun_uniform()
    impl: str = "auto"

    @nn.compact
    def __call__(self, x: Array) -> Array:
        kh, kw = self.kernel_size
        kernel = self.param("kernel", self.kernel_init, (kh, kw, x.shape[-1], self.features))
        bias = self.param("bias", nn.initializers.zeros, (self.features,))
        dims = ("NHWC", "HWIO", "NHWC")
        impl = self.impl if self.impl != "auto" else ("patches" if jax.default_backend() == "cpu" else "lax")
        if impl == "lax":
            y = jax.lax.conv_general_dilated(x, kernel, self.strides, self.padding, dimension_numbers=dims)
            return y + bias
        patches = jax.lax.conv_general_dilated_patches(x, (kh, kw), self.strides, self.padding,
                                                       dimension_numbers=dims)
        # the patches' features are ordered (in, kh, kw)
        return patches @ kernel.transpose(2, 0, 1, 3).reshape(-1, self.features) + bias


TORSOS = ("mlp", "impala", "nature", "small")
"""What turns an observation into features before the hidden layers: ``mlp`` (none: the
observation, flattened), ``impala`` (Espeholt et al. 2018's CNN: three stacks of 16, 32, 32
channels, each a 3x3 conv, a 3x3 max-pool of stride 2 and two residual blocks, then ReLU and a
256-unit dense layer with ReLU), ``nature`` (the DQN CNN, Mnih et al. 2015: 32 8x8/4, 64 4x4/2,
64 3x3/1 VALID convs, then a 512-unit dense layer with ReLU) or ``small`` (a small Nature-style
CNN, the MinAtar baselines' (Young & Tian 2019): one 16-channel 3x3/1 VALID conv, ReLU, a
128-unit dense layer with ReLU). Actor and critic each have their own torso (docs/envs.md says
why)."""

NATURE_MIN_SIZE = 36  # the smallest frame side the nature CNN's VALID convs leave a pixel of
SMALL_FRAMES = 32  # null torso: frames with a side below this (MinAtar's 10x10) get ``small``


def pooled_shape(shape: Sequence[int], frame_pool: int = 1) -> tuple[int, ...]:
    """The frame shape the CNN sees after ``Torso``'s ``frame_pool`` x ``frame_pool`` mean pool
    (vectors unchanged)."""
    if len(shape) != 3 or frame_pool == 1:
        return tuple(shape)
    return (shape[0] // frame_pool, shape[1] // frame_pool, shape[2])


def torso_for(torso: str | None, shape: Sequence[int]) -> str:
    """The torso in force for observations of ``shape``: ``torso``, or (null) ``mlp`` for vectors,
    ``small`` for frames with a side under ``SMALL_FRAMES`` (MinAtar), ``impala`` for larger ones."""
    if torso:
        return torso
    if len(shape) != 3:
        return "mlp"
    return "small" if min(shape[:2]) < SMALL_FRAMES else "impala"


def torso_floats(torso: str, shape: Sequence[int]) -> int:
    """Activations one forward pass of ``torso`` keeps per observation of ``shape`` (floats; what
    the memory planner counts for a CNN: each conv, pool and residual output, and the dense)."""
    if torso == "impala":
        (h, w, _), total = shape, 0
        for c in (16, 32, 32):
            total += h * w * c  # the conv
            h, w = -(-h // 2), -(-w // 2)
            total += 9 * h * w * c  # the pool, then 2 residual blocks of (relu, conv, relu, conv) + sum
        return total + h * w * 32 + 256
    if torso == "nature":
        (h, w, _), total = shape, 0
        for c, k, st in ((32, 8, 4), (64, 4, 2), (64, 3, 1)):
            h, w = (h - k) // st + 1, (w - k) // st + 1
            total += 2 * h * w * c  # conv, relu
        return total + 512
    if torso == "small":
        h, w, _ = shape
        return 2 * (h - 2) * (w - 2) * 16 + 128
    return 0


class ImpalaCNN(nn.Module):
    """Espeholt et al. 2018's CNN (``TORSOS``); frames [..., H, W, C] -> 256 features."""

    weight_init: str = "orthogonal"
    conv_impl: str = "auto"  # Conv.impl

    @nn.compact
    def __call__(self, x: Array) -> Array:
        def conv(c):
            return Conv(c, (3, 3), padding="SAME", kernel_init=_kernel(self.weight_init, np.sqrt(2.0)),
                        impl=self.conv_impl)

        for c in (16, 32, 32):
            x = conv(c)(x)
            x = nn.max_pool(x, (3, 3), strides=(2, 2), padding="SAME")
            for _ in range(2):  # residual blocks: x + conv(relu(conv(relu(x))))
                y = conv(c)(nn.relu(x))
                x = x + conv(c)(nn.relu(y))
        x = nn.relu(x).reshape(x.shape[:-3] + (-1,))
        return nn.relu(nn.Dense(256, kernel_init=_kernel(self.weight_init, np.sqrt(2.0)))(x))


class NatureCNN(nn.Module):
    """The DQN CNN (Mnih et al. 2015; ``TORSOS``); frames [..., H, W, C] -> 512 features."""

    weight_init: str = "orthogonal"

    @nn.compact
    def __call__(self, x: Array) -> Array:
        for c, k, st in ((32, 8, 4), (64, 4, 2), (64, 3, 1)):
            x = nn.relu(Conv(c, (k, k), (st, st), padding="VALID",
                                kernel_init=_kernel(self.weight_init, np.sqrt(2.0)))(x))
        x = x.reshape(x.shape[:-3] + (-1,))
        return nn.relu(nn.Dense(512, kernel_init=_kernel(self.weight_init, np.sqrt(2.0)))(x))


class SmallCNN(nn.Module):
    """A small Nature-style CNN (MinAtar's; ``TORSOS``); frames [..., H, W, C] -> 128 features."""

    weight_init: str = "orthogonal"

    @nn.compact
    def __call__(self, x: Array) -> Array:
        x = nn.relu(Conv(16, (3, 3), padding="VALID", kernel_init=_kernel(self.weight_init, np.sqrt(2.0)))(x))
        x = x.reshape(x.shape[:-3] + (-1,))
        return nn.relu(nn.Dense(128, kernel_init=_kernel(self.weight_init, np.sqrt(2.0)))(x))


CNNS = {"impala": ImpalaCNN, "nature": NatureCNN, "small": SmallCNN}


class Torso(nn.Module):
    """Observations -> features: frames (``obs_rank`` 3) are cast to float32 and multiplied by
    ``obs_scale`` here, inside the program (the rollout stores them as the env gives them:
    uint8), then go through the CNN; ``mlp`` flattens them. Any leading batch axes."""

    torso: str = "mlp"
    obs_rank: int = 1
    obs_scale: float = 1.0
    weight_init: str = "orthogonal"
    frame_pool: int = 1  # frames: the mean of each k x k block before the CNN (``pooled_shape``)

    @nn.compact
    def __call__(self, obs: Array) -> Array:
        scale = self.obs_scale
        if self.obs_rank != 3:  # vectors (or other ranks, flattened)
            x = obs.astype(jnp.float32) * scale if scale != 1.0 else obs.astype(jnp.float32)
            return x if self.obs_rank == 1 else x.reshape(x.shape[:x.ndim - self.obs_rank] + (-1,))
        lead = obs.shape[:-3]
        x = obs.reshape((-1,) + obs.shape[-3:])  # the pools and convs see one batch axis
        if self.frame_pool > 1:  # before any torso, mlp too: the trainer's frame_shape is pooled
            x, scale = block_sums(x, self.frame_pool), scale / self.frame_pool ** 2
        x = x.astype(jnp.float32)
        if scale != 1.0:
            x = x * scale
        x = x.reshape(x.shape[0], -1) if self.torso == "mlp" else CNNS[self.torso](self.weight_init)(x)
        return x.reshape(lead + x.shape[-1:])


def block_sums(frames: Array, k: int) -> Array:
    """The sum of each k x k block of frames [N, H, W, C] (k divides H and W: the config checks
    it): integer frames summed exactly in int32, others in float32. Why not ``nn.avg_pool``:
    XLA:CPU's reduce_window took 2.6 ms for 80 CoinRun frames at k = 8, the integer sum 0.14 ms
    (2-core AMD EPYC, 2026-12-24), and the pool ran in every forward pass of both torsos."""
    n, h, w, c = frames.shape
    acc = jnp.int32 if jnp.issubdtype(frames.dtype, jnp.integer) else jnp.float32
    return frames.reshape(n, h // k, k, w // k, k, c).astype(acc).sum(axis=(2, 4))


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    activation: str = "tanh"
    out_scale: float = 1.0  # orthogonal init only: the output layer's gain
    weight_init: str = "orthogonal"  # see INITS

    @nn.compact
    def __call__(self, x: Array) -> Array:
        act = ACTIVATIONS[self.activation]

        def kernel(gain):
            return _kernel(self.weight_init, gain)

        for h in self.hidden:
            x = act(nn.Dense(h, kernel_init=kernel(np.sqrt(2.0)))(x))
        return nn.Dense(self.out, kernel_init=kernel(self.out_scale))(x)


class Core(nn.Module):
    """The recurrent core between a torso and a head (``cores.CORES``): a dense layer of ``size``
    units with the network's activation, then the cell, over sequences [B, L, F] whose state
    restarts after each step marked ``done`` (``cores.unroll``). Returns (state after the last
    step, outputs [B, L, size]). The input weights follow ``weight_init``; the recurrent ones are
    orthogonal per gate block (our QR-free ``orthogonal``), biases zero."""

    kind: str = "gru"
    size: int = 128
    activation: str = "tanh"
    weight_init: str = "orthogonal"

    @nn.compact
    def __call__(self, state, x: Array, done: Array):
        k, h = cores.GATES[self.kind], self.size
        x = ACTIVATIONS[self.activation](nn.Dense(h, kernel_init=_kernel(self.weight_init, np.sqrt(2.0)))(x))

        def blocks(key, shape, dtype=jnp.float32):  # [H, k H]: k orthogonal [H, H] blocks
            keys = jax.random.split(key, k)
            return jnp.concatenate([orthogonal(1.0)(q, (h, h), dtype) for q in keys], axis=-1)

        w = cores.CellWeights(self.param("wi", _kernel(self.weight_init, 1.0), (h, k * h)),
                              self.param("bi", nn.initializers.zeros, (k * h,)),
                              self.param("wh", blocks, (h, k * h)),
                              self.param("bh", nn.initializers.zeros, (k * h,)))
        return cores.unroll(self.kind, w, state, x, done)


class Actor(nn.Module):
    """Outputs distribution parameters: logits (discrete) or (mean, std) (continuous)."""

    action_dim: int
    discrete: bool
    hidden: Sequence[int] = (64, 64)
    activation: str = "tanh"
    std_type: str = "param"  # "param": state-independent log-std; "state": softplus head
    init_std: float = 1.0
    min_std: float = 1e-3
    weight_init: str = "orthogonal"  # see INITS
    torso: str = "mlp"  # see TORSOS: this network's own
    obs_rank: int = 1  # 3 for frames [H, W, C]
    obs_scale: float = 1.0  # frames: multiplied by it in the torso (1/255 for uint8 pixels)
    frame_pool: int = 1  # frames: Torso's mean pool
    core: str = "none"  # cores.CORES: this network's own (recurrent: __call__ takes sequences)
    core_size: int = 128

    @nn.compact
    def __call__(self, obs: Array, state=None, done: Array | None = None):
        """Feed-forward (``core="none"``): obs [..., *obs_shape] -> distribution parameters.
        Recurrent: sequences obs [B, L, ...], the core's ``state`` at their start and ``done``
        [B, L] -> (state after them, distribution parameters [B, L, ...])."""
        obs = Torso(self.torso, self.obs_rank, self.obs_scale, self.weight_init, self.frame_pool)(obs)
        if not cores.recurrent(self.core):
            return self.head(obs)
        state, obs = Core(self.core, self.core_size, self.activation, self.weight_init)(state, obs, done)
        return state, self.head(obs)

    def head(self, obs: Array):
        if self.discrete:
            return MLP(self.hidden, self.action_dim, self.activation, 0.01, self.weight_init)(obs)
        if self.std_type == "param":
            mean = MLP(self.hidden, self.action_dim, self.activation, 0.01, self.weight_init)(obs)
            log_std = self.param(
                "log_std", nn.initializers.constant(np.log(self.init_std)), (self.action_dim,)
            )
            std = jnp.broadcast_to(jnp.exp(log_std), mean.shape) + self.min_std
            return mean, std
        out = MLP(self.hidden, 2 * self.action_dim, self.activation, 0.01, self.weight_init)(obs)
        mean, pre_std = jnp.split(out, 2, axis=-1)
        # softplus(x + c) = init_std at x = 0 (the head starts near zero)
        shift = np.log(np.expm1(max(self.init_std - self.min_std, 1e-6)))
        return mean, jax.nn.softplus(pre_std + shift) + self.min_std


class Critic(nn.Module):
    hidden: Sequence[int] = (64, 64)
    activation: str = "tanh"
    weight_init: str = "orthogonal"  # see INITS
    torso: str = "mlp"  # see TORSOS: the critic's own, not the actor's
    obs_rank: int = 1
    obs_scale: float = 1.0
    frame_pool: int = 1
    core: str = "none"  # cores.CORES: the critic's own, not the actor's
    core_size: int = 128

    @nn.compact
    def __call__(self, obs: Array, state=None, done: Array | None = None):
        """V(s), feed-forward or over sequences as ``Actor.__call__``."""
        obs = Torso(self.torso, self.obs_rank, self.obs_scale, self.weight_init, self.frame_pool)(obs)
        if not cores.recurrent(self.core):
            return MLP(self.hidden, 1, self.activation, 1.0, self.weight_init)(obs)[..., 0]
        state, obs = Core(self.core, self.core_size, self.activation, self.weight_init)(state, obs, done)
        return state, MLP(self.hidden, 1, self.activation, 1.0, self.weight_init)(obs)[..., 0]


ENTROPY_ESTIMATES = ("gaussian", "tanh_sample")


def tanh_log_det_jacobian(u: Array) -> Array:
    """log(1 - tanh(u)^2), elementwise, without cancellation at large |u|."""
    return 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))


@dataclass(frozen=True)
class ActionHead:
    """How distribution parameters become distrax distributions and env actions."""

    discrete: bool
    squash: str = "tanh"  # continuous only: "tanh" or "clip"

    def dist(self, dist_params) -> distrax.Distribution:
        if self.discrete:
            return distrax.Categorical(logits=dist_params)
        mean, std = dist_params
        return distrax.MultivariateNormalDiag(mean, std)

    def env_action(self, raw_action: Array) -> Array:
        """Map the stored (pre-squash) sample to the action the environment receives."""
        if self.discrete:
            return raw_action
        if self.squash == "tanh":
            return jnp.tanh(raw_action)
        return jnp.clip(raw_action, -1.0, 1.0)

    def entropy(self, dist_params, estimate: str = "gaussian", noise: Array | None = None) -> Array:
        """Entropy per sample. ``estimate="gaussian"``: the exact entropy of the distribution
        the trainer samples from (for continuous actions the pre-squash Gaussian's).
        ``"tanh_sample"`` (``squash="tanh"`` only): the entropy of the squashed action tanh(u),
        H(u) + E[log |d tanh(u)/du|], the expectation estimated at the one reparameterised
        sample u = mean + std * noise (brax.training's estimate; ``noise`` standard normal)."""
        base = self.dist(dist_params).entropy()
        if self.discrete or estimate == "gaussian":
            return base
        mean, std = dist_params
        return base + jnp.sum(tanh_log_det_jacobian(mean + std * noise), axis=-1)

    def noise(self, dist_params, raw_action: Array) -> Array | None:
        """The standard-normal draw behind a stored (pre-squash) sample of ``dist_params``,
        (u - mean) / std, as a constant (no gradient): ``mean' + std' * noise`` is then a
        reparameterised sample of another Gaussian without a new key (what ``entropy``'s
        ``tanh_sample`` estimate reads in the update). None for discrete actions."""
        if self.discrete:
            return None
        mean, std = dist_params
        return jax.lax.stop_gradient((raw_action - mean) / std)

    def mode(self, dist_params) -> Array:
        """Deterministic action (argmax / mean), as a raw (pre-squash) sample."""
        if self.discrete:
            return jnp.argmax(dist_params, axis=-1)
        return dist_params[0]
