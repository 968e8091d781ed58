"""Rollout: a `lax.scan` of the stochastic policy through the batched training env.

The observation normaliser is updated with each step's observations *before* they are
normalised and acted on (as rsl_rl), and the normalised observations are what the
`Transition` stores, so the PPO epochs see exactly what the behaviour policy saw.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.wrappers import TrainingEnv, TrainingState
from wbc.networks import PPONetworks, gaussian_log_prob
from wbc.normalizer import ObsNormalizer
from wbc.types import Params, Transition


def sample_action(
    nets: PPONetworks, params: Params, obs_actor: jax.Array, key: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Sample from the Gaussian policy.

    Args:
      nets: the networks.
      params: their params.
      obs_actor: (B, actor_size) normalised actor obs.
      key: PRNG key.

    Returns:
      (action (B, A), log_prob (B,), mean (B, A), log_std (B, A)).
    """
    mean, log_std = nets.policy(params, obs_actor)
    action = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
    return action, gaussian_log_prob(action, mean, log_std), mean, log_std


def rollout(
    env: TrainingEnv,
    nets: PPONetworks,
    params: Params,
    normalizer: ObsNormalizer,
    env_state: TrainingState,
    key: jax.Array,
    unroll_length: int,
) -> tuple[TrainingState, ObsNormalizer, Transition]:
    """Run the behaviour policy for `unroll_length` steps.

    Args:
      env: the batched training env.
      nets: actor and critic.
      params: their params (fixed during the rollout).
      normalizer: observation statistics, updated along the way.
      env_state: batched env state to start from.
      key: PRNG key for the action noise.
      unroll_length: T.

    Returns:
      (final env state, updated normaliser, `Transition` with leaves [T, B, ...]).
    """

    def step(carry, key_t):
        state, norm = carry
        obs = state.env.obs
        norm = norm.update(obs.actor, obs.critic)
        obs_actor = norm.normalize_actor(obs.actor)  # (B, actor_size)
        obs_critic = norm.normalize_critic(obs.critic)  # (B, critic_size)
        action, log_prob, mean, log_std = sample_action(nets, params, obs_actor, key_t)
        value = nets.value(params, obs_critic)  # (B,)
        nxt = env.step(state, action)
        next_value = nets.value(params, norm.normalize_critic(nxt.final_obs.critic))  # (B,)
        transition = Transition(
            obs_actor=obs_actor,
            obs_critic=obs_critic,
            action=action,
            log_prob=log_prob,
            action_mean=mean,
            action_log_std=log_std,
            value=value,
            next_value=next_value,
            reward=nxt.env.reward.astype(jnp.float32),
            done=nxt.env.done.astype(jnp.float32),
            truncated=nxt.env.truncated.astype(jnp.float32),
            episode_return=nxt.episode.ended_return,
            episode_length=nxt.episode.ended_length.astype(jnp.float32),
            metrics=nxt.env.metrics,
        )
        return (nxt, norm), transition

    keys = jax.random.split(key, unroll_length)
    (env_state, normalizer), traj = jax.lax.scan(step, (env_state, normalizer), keys)
    return env_state, normalizer, traj
