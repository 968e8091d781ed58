"""Sharding of PPO training: a 1-D device mesh over the envs, and minibatches cut per device.

Envs are sharded over a 1-D device mesh with axis name "env" (`make_mesh`); params, optimiser
state, normaliser and keys are replicated. Each device's slice of a rollout is shuffled locally and
every minibatch takes an equal share from every device (`shuffle_minibatches`), so the epochs move
no experience between devices; gradients and normaliser statistics are global reductions that XLA
turns into all-reduces. With one device this is plain single-device training.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from envs.wrappers import TrainingEnv, TrainingState
from wbc.ppo.losses import PPOBatch
from wbc.ppo.state import TrainState

ENV_AXIS = "env"


def constrain(x: jax.Array, mesh: Mesh | None, spec: P) -> jax.Array:
    """`x` constrained to `spec` on `mesh` (unchanged without a mesh)."""
    if mesh is None:
        return x
    return jax.lax.with_sharding_constraint(x, NamedSharding(mesh, spec))


def shuffle_minibatches(
    batch: PPOBatch, key: jax.Array, num_minibatches: int, num_shards: int, mesh: Mesh | None
) -> PPOBatch:
    """[T, B, ...] -> [M, N / M, ...] minibatches, shuffled within each device's env slice.

    B is split as (num_shards, B / num_shards) matching the env sharding; each shard's T * B / D
    transitions are permuted locally and minibatch m takes the m-th block of every shard.
    """
    keys = jax.random.split(key, num_shards)

    def per_leaf(x):
        t, b = x.shape[:2]
        rest = x.shape[2:]
        x = jnp.swapaxes(x, 0, 1)  # [B, T, ...]
        x = jnp.reshape(x, (num_shards, (b // num_shards) * t) + rest)  # [D, n_local, ...]
        x = constrain(x, mesh, P(ENV_AXIS))
        return x

    local = jax.tree.map(per_leaf, batch)
    n_local = jax.tree.leaves(local)[0].shape[1]
    perms = jax.vmap(lambda k: jax.random.permutation(k, n_local))(keys)  # [D, n_local]

    def permute(x):
        x = jax.vmap(lambda xi, pi: jnp.take(xi, pi, axis=0))(x, perms)
        rest = x.shape[2:]
        x = jnp.reshape(x, (num_shards, num_minibatches, n_local // num_minibatches) + rest)
        x = jnp.swapaxes(x, 0, 1)  # [M, D, n_local / M, ...]
        x = constrain(x, mesh, P(None, ENV_AXIS))
        return jnp.reshape(x, (num_minibatches, -1) + rest)  # [M, N / M, ...]

    return jax.tree.map(permute, local)


def make_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A 1-D mesh with axis "env" over `devices` (default: all, across hosts)."""
    devices = list(jax.devices() if devices is None else devices)
    return Mesh(np.asarray(devices), (ENV_AXIS,))


def env_state_shardings(state: TrainingState, env: TrainingEnv, mesh: Mesh) -> Any:
    """NamedShardings of a batched env state: batched leaves on the "env" axis, the rest replicated."""
    axes = env.env_axes(state)
    return jax.tree.map(
        lambda ax, x: None if x is None else NamedSharding(mesh, P(ENV_AXIS) if ax == 0 else P()),
        axes,
        state,
        is_leaf=lambda x: x is None,
    )


def shard_env_state(state: TrainingState, env: TrainingEnv, mesh: Mesh) -> TrainingState:
    """`state` constrained to `env_state_shardings` (inside jit)."""
    shardings = env_state_shardings(state, env, mesh)
    return jax.tree.map(jax.lax.with_sharding_constraint, state, shardings)


def train_state_shardings(abstract: TrainState, env: TrainingEnv, mesh: Mesh) -> TrainState:
    """NamedShardings for a train state: env state on the "env" axis, the rest replicated."""
    replicated = NamedSharding(mesh, P())
    shardings = jax.tree.map(lambda _: replicated, abstract.replace(env_state=None))
    return shardings.replace(env_state=env_state_shardings(abstract.env_state, env, mesh))
