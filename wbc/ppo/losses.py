"""PPO losses: truncation-aware GAE and the clipped surrogate/value/entropy objective.

All functions are pure and shape-documented; GAE works on time-major [T, B] arrays.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from wbc.networks import PPONetworks, gaussian_entropy, gaussian_kl, gaussian_log_prob
from wbc.ppo.config import PPOConfig
from wbc.types import Experience, Metrics, Params


def compute_gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    dones: jax.Array,
    truncations: jax.Array,
    *,
    gamma: float,
    gae_lambda: float,
) -> tuple[jax.Array, jax.Array]:
    """Generalised advantage estimation with correct time-limit bootstrapping.

    With `term = done * (1 - truncated)`:
      delta_t = r_t + gamma * (1 - term_t) * V(s'_t) - V(s_t)
      A_t = delta_t + gamma * lambda * (1 - done_t) * A_{t+1}
    where s'_t is the *pre-reset* successor of s_t, so a truncated step bootstraps from the
    value of the state it timed out in, a terminated step does not bootstrap, and no
    advantage flows across an episode boundary.

    Args:
      rewards: [T, B] r_t.
      values: [T, B] V(s_t).
      next_values: [T, B] V(s'_t) of the pre-reset successor.
      dones: [T, B] 1.0 where the episode ended after step t.
      truncations: [T, B] 1.0 where it ended by the time limit only (subset of dones).
      gamma: discount.
      gae_lambda: GAE lambda.

    Returns:
      (advantages [T, B], returns [T, B]) with returns = advantages + values.
    """
    terminal = dones * (1.0 - truncations)
    deltas = rewards + gamma * (1.0 - terminal) * next_values - values  # [T, B]
    carry_mask = gamma * gae_lambda * (1.0 - dones)  # [T, B]

    def backward(adv_next, x):
        delta, mask = x
        adv = delta + mask * adv_next
        return adv, adv

    _, advantages = jax.lax.scan(
        backward, jnp.zeros_like(values[0]), (deltas, carry_mask), reverse=True
    )
    return advantages, advantages + values


def normalize_advantages(adv: jax.Array, eps: float = 1e-8) -> jax.Array:
    """(N,) -> (N,) zero-mean, unit-std advantages."""
    return (adv - jnp.mean(adv)) / (jnp.std(adv) + eps)


def clipped_surrogate(
    log_ratio: jax.Array, advantages: jax.Array, clip_eps: float
) -> tuple[jax.Array, jax.Array]:
    """PPO's clipped policy objective as a loss to minimise.

    Args:
      log_ratio: (N,) log pi(a|s) - log pi_old(a|s).
      advantages: (N,) advantages.
      clip_eps: ratio clip.

    Returns:
      (loss (), clip_fraction ()) with loss = -mean(min(r A, clip(r, 1 +- eps) A)).
    """
    ratio = jnp.exp(log_ratio)
    unclipped = ratio * advantages
    clipped = jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * advantages
    loss = -jnp.mean(jnp.minimum(unclipped, clipped))
    clip_fraction = jnp.mean((jnp.abs(ratio - 1.0) > clip_eps).astype(jnp.float32))
    return loss, clip_fraction


def value_loss(
    values: jax.Array, old_values: jax.Array, returns: jax.Array, value_clip: float | None
) -> jax.Array:
    """Squared value error, optionally clipped around the behaviour values (PPO2 / rsl_rl).

    Args:
      values: (N,) V(s) under the current critic.
      old_values: (N,) V(s) under the behaviour critic.
      returns: (N,) GAE returns.
      value_clip: clip of values - old_values; None for the plain squared error.

    Returns:
      () mean of max((V - R)^2, (V_clipped - R)^2), or of (V - R)^2 when unclipped.
    """
    err = jnp.square(values - returns)
    if value_clip is None:
        return jnp.mean(err)
    clipped = old_values + jnp.clip(values - old_values, -value_clip, value_clip)
    return jnp.mean(jnp.maximum(err, jnp.square(clipped - returns)))


@struct.dataclass
class PPOBatch(Experience):
    """A flat minibatch of experience: the `Experience` fields, each (N, ...), and its GAE targets.

    Attributes:
      advantage: (N,) GAE advantages.
      returns: (N,) GAE returns.
    """

    advantage: jax.Array
    returns: jax.Array


def ppo_loss(
    params: Params, batch: PPOBatch, *, nets: PPONetworks, cfg: PPOConfig
) -> tuple[jax.Array, Metrics]:
    """Clipped PPO loss: surrogate + value_coef * value loss - entropy_coef * entropy.

    Args:
      params: `{"actor", "critic"}` params.
      batch: a flat minibatch.
      nets: the actor and critic.
      cfg: clip, value clip, coefficients, advantage normalisation.

    Returns:
      (loss (), metrics) with `train/...` scalars, including `train/approx_kl`, the mean
      KL(pi_old || pi) that drives the adaptive learning rate.
    """
    mean, log_std = nets.policy(params, batch.obs_actor)  # (N, A) each
    log_prob = gaussian_log_prob(batch.action, mean, log_std)  # (N,)
    adv = batch.advantage
    if cfg.normalize_advantage:
        adv = normalize_advantages(adv)
    policy_loss, clip_fraction = clipped_surrogate(log_prob - batch.log_prob, adv, cfg.clip_eps)
    values = nets.value(params, batch.obs_critic)  # (N,)
    v_loss = value_loss(values, batch.value, batch.returns, cfg.value_clip)
    entropy = jnp.mean(gaussian_entropy(log_std))
    loss = policy_loss + cfg.value_coef * v_loss - cfg.entropy_coef * entropy
    kl = jnp.mean(gaussian_kl(batch.action_mean, batch.action_log_std, mean, log_std))
    metrics = {
        "train/loss": loss,
        "train/policy_loss": policy_loss,
        "train/value_loss": v_loss,
        "train/entropy": entropy,
        "train/approx_kl": jax.lax.stop_gradient(kl),
        "train/clip_fraction": clip_fraction,
    }
    return loss, metrics
