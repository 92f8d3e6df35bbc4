"""Running mean / variance of observations (parallel Welford merge), kept in the train state."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

Array = jax.Array


@struct.dataclass
class RunningStats:
    mean: Array
    var: Array
    count: Array  # float, the number of samples merged so far

    @classmethod
    def create(cls, shape: tuple[int, ...]) -> "RunningStats":
        return cls(jnp.zeros(shape), jnp.ones(shape), jnp.zeros(()))

    def update(self, batch: Array) -> "RunningStats":
        """Merge a batch whose trailing axes match ``mean``; all leading axes are samples."""
        x = batch.reshape((-1,) + self.mean.shape)
        n = jnp.asarray(x.shape[0], jnp.float32)
        b_mean = jnp.mean(x, axis=0)
        b_var = jnp.var(x, axis=0)
        total = self.count + n
        inv_total = 1.0 / total  # multiply by reciprocals: see optim.py on vmap exactness
        delta = b_mean - self.mean
        mean = self.mean + delta * (n * inv_total)
        m2 = self.var * self.count + b_var * n + jnp.square(delta) * (self.count * n * inv_total)
        return RunningStats(mean, m2 * inv_total, total)

    def normalize(self, x: Array, clip: float = 10.0) -> Array:
        return jnp.clip((x - self.mean) / jnp.sqrt(self.var + 1e-8), -clip, clip)
