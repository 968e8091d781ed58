"""Pytree aliases and the experience records (`Experience`, `Transition`) of the WBC trainer."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
from flax import struct

Params = Any
"""A Flax params pytree (nested dicts of arrays)."""

Metrics = dict[str, jax.Array]
"""Named scalars (or per-env arrays) for logging; keys are namespaced (`train/...`)."""

PRNGKey = jax.Array
"""A raw uint32 (2,) key from `jax.random.PRNGKey` (raw keys checkpoint as plain arrays)."""


@struct.dataclass
class Experience:
    """What the behaviour policy saw and did. Leaves lead with the batch axes: (B, ...) for one
    step, [T, B, ...] for a rollout, (N, ...) in a minibatch; shapes below are per element.

    Observations are stored *normalised* with the statistics the behaviour policy used, so the
    first PPO epoch sees an importance ratio of exactly 1.

    Attributes:
      obs_actor: (actor_size,) normalised actor observation at s_t.
      obs_critic: (critic_size,) normalised critic observation at s_t.
      action: (A,) sampled (unclipped) action.
      log_prob: () log-probability of `action` under the behaviour policy.
      action_mean: (A,) behaviour Gaussian mean (for the KL of the adaptive LR).
      action_log_std: (A,) behaviour Gaussian log-std.
      value: () V(s_t) under the behaviour critic.
    """

    obs_actor: jax.Array
    obs_critic: jax.Array
    action: jax.Array
    log_prob: jax.Array
    action_mean: jax.Array
    action_log_std: jax.Array
    value: jax.Array

    def experience(self) -> dict[str, jax.Array]:
        """The `Experience` fields by name, to carry them into a derived batch."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(Experience)}


@struct.dataclass
class Transition(Experience):
    """One step of experience for every env (the `Experience` fields, each (B, ...), and what
    followed); a rollout stacks these to [T, B, ...].

    Attributes:
      next_value: (B,) V(s_{t+1}) of the *pre-reset* next observation (truncation bootstrap).
      reward: (B,) r_t.
      done: (B,) 1.0 where the episode ended at t+1 (termination or truncation).
      truncated: (B,) 1.0 where it ended by the time limit only.
      episode_return: (B,) return of the episode that ended here (valid where `done`).
      episode_length: (B,) length of the episode that ended here (valid where `done`).
      metrics: env logging metrics of this step, each (B,).
    """

    next_value: jax.Array
    reward: jax.Array
    done: jax.Array
    truncated: jax.Array
    episode_return: jax.Array
    episode_length: jax.Array
    metrics: Metrics = struct.field(default_factory=dict)
