"""Running observation normaliser: per-feature Welford statistics as a flax struct.

Written here rather than reusing brax's `running_statistics` so the trainer has no brax
dependency on jax 0.10/0.11 and the state is a small typed struct (count, mean, M2) that
checkpoints and exports as three plain arrays. Batches merge with Chan et al.'s parallel
update, which is exact for any split of the data; under `jit` with sharded inputs the batch
reductions are global, so every device holds the same statistics without explicit collectives.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class RunningStats:
    """Welford statistics of one observation vector.

    Attributes:
      count: () number of samples seen (float32; exact up to 2**24 per batch merge).
      mean: (D,) running mean.
      m2: (D,) running sum of squared deviations from the mean.
    """

    count: jax.Array
    mean: jax.Array
    m2: jax.Array

    @classmethod
    def create(cls, size: int) -> RunningStats:
        """Empty statistics for a (size,) feature vector (normalises as identity)."""
        if size <= 0:
            raise ValueError(f"RunningStats size must be positive, got {size}")
        return cls(count=jnp.zeros(()), mean=jnp.zeros((size,)), m2=jnp.zeros((size,)))

    def update(self, x: jax.Array) -> RunningStats:
        """Merge a batch.

        Args:
          x: (..., D) samples; all leading axes are batch axes.

        Returns:
          The statistics of the old samples and `x` together.
        """
        x = jnp.reshape(x, (-1, self.mean.shape[-1])).astype(jnp.float32)
        n_b = jnp.asarray(x.shape[0], jnp.float32)
        mean_b = jnp.mean(x, axis=0)
        m2_b = jnp.sum(jnp.square(x - mean_b), axis=0)
        n = self.count + n_b
        delta = mean_b - self.mean
        mean = self.mean + delta * (n_b / n)
        m2 = self.m2 + m2_b + jnp.square(delta) * (self.count * n_b / n)
        return RunningStats(count=n, mean=mean, m2=m2)

    def std(self, min_std: float = 1e-2) -> jax.Array:
        """(D,) population standard deviation, floored at `min_std` (1.0 before any data)."""
        var = jnp.where(self.count > 0, self.m2 / jnp.maximum(self.count, 1.0), 1.0)
        return jnp.maximum(jnp.sqrt(var), min_std)

    def normalize(self, x: jax.Array, clip: float = 5.0) -> jax.Array:
        """(..., D) -> (..., D) standardised and clipped to [-clip, clip]."""
        return jnp.clip((x - self.mean) / self.std(), -clip, clip)


@struct.dataclass
class ObsNormalizer:
    """Statistics for the actor and the critic observations (asymmetric actor-critic).

    Attributes:
      actor: statistics of `Observation.actor`.
      critic: statistics of `Observation.critic`.
      clip: static clip of the standardised values.
      enabled: static; when False `normalize` is the identity and `update` a no-op.
    """

    actor: RunningStats
    critic: RunningStats
    clip: float = struct.field(pytree_node=False, default=5.0)
    enabled: bool = struct.field(pytree_node=False, default=True)

    @classmethod
    def create(
        cls, actor_size: int, critic_size: int, *, clip: float = 5.0, enabled: bool = True
    ) -> ObsNormalizer:
        """Empty statistics for observations of the given flat sizes."""
        if clip <= 0:
            raise ValueError(f"ObsNormalizer clip must be positive, got {clip}")
        return cls(
            actor=RunningStats.create(actor_size),
            critic=RunningStats.create(critic_size),
            clip=clip,
            enabled=enabled,
        )

    def update(self, actor: jax.Array, critic: jax.Array) -> ObsNormalizer:
        """Merge a batch of (..., actor_size) and (..., critic_size) observations."""
        if not self.enabled:
            return self
        return self.replace(actor=self.actor.update(actor), critic=self.critic.update(critic))

    def normalize_actor(self, x: jax.Array) -> jax.Array:
        """(..., actor_size) -> normalised actor observation."""
        return self.actor.normalize(x, self.clip) if self.enabled else x

    def normalize_critic(self, x: jax.Array) -> jax.Array:
        """(..., critic_size) -> normalised critic observation."""
        return self.critic.normalize(x, self.clip) if self.enabled else x
