"""The PPO train step: `make_train_step(cfg, env, nets, opt)` returns one pure function,
`train_step(state) -> (state, metrics)`: rollout, GAE, `num_updates_per_batch` epochs of
minibatch updates with the adaptive or linear learning rate (`wbc.ppo.state`).

It is jitted once, at the boundary in `wbc.ppo.loop.train`, with `donate_argnums=0` and fixed
in/out shardings (so it never recompiles when a sharding or a weak type flips, which brax's PPO
does).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import optax
from jax.sharding import Mesh

from envs.wrappers import TrainingEnv
from wbc.networks import PPONetworks
from wbc.ppo.config import PPOConfig
from wbc.ppo.losses import PPOBatch, compute_gae, ppo_loss
from wbc.ppo.rollout import rollout
from wbc.ppo.sharding import shuffle_minibatches
from wbc.ppo.state import TrainState
from wbc.types import Metrics


def adapt_learning_rate(lr: jax.Array, kl: jax.Array, cfg: PPOConfig) -> jax.Array:
    """rsl_rl's adaptive rule: /1.5 when KL > 2 desired, *1.5 when 0 < KL < desired / 2."""
    lower = jnp.maximum(cfg.min_learning_rate, lr / 1.5)
    higher = jnp.minimum(cfg.max_learning_rate, lr * 1.5)
    lr = jnp.where(kl > 2.0 * cfg.desired_kl, lower, lr)
    return jnp.where((kl < 0.5 * cfg.desired_kl) & (kl > 0.0), higher, lr)


def _all_finite(tree: Any) -> jax.Array:
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.asarray(True)


def make_train_step(
    cfg: PPOConfig,
    env: TrainingEnv,
    nets: PPONetworks,
    opt: optax.GradientTransformation,
    *,
    mesh: Mesh | None = None,
) -> Callable[[TrainState], tuple[TrainState, Metrics]]:
    """Build the pure train step: rollout, GAE, `num_updates_per_batch` epochs of minibatch SGD.

    Args:
      cfg: trainer config.
      env: the batched training env (its `num_envs` must equal `cfg.num_envs`).
      nets: actor and critic.
      opt: the gradient transformation from `make_optimizer`.
      mesh: the 1-D env mesh the state is sharded over (None: unsharded).

    Returns:
      `train_step(state) -> (state, metrics)`; metrics are replicated scalars (`train/...`, the
      env's `reward/...` etc. averaged over the rollout, and `train/nonfinite`).
    """
    if env.num_envs != cfg.num_envs:
        raise ValueError(f"env has {env.num_envs} envs but cfg.num_envs = {cfg.num_envs}")
    num_shards = 1 if mesh is None else mesh.size
    if cfg.num_envs % num_shards or cfg.batch_size % (num_shards * cfg.num_minibatches):
        raise ValueError(
            f"num_envs={cfg.num_envs} must be a multiple of the {num_shards} devices and "
            f"num_envs * unroll_length={cfg.batch_size} a multiple of devices * num_minibatches="
            f"{num_shards * cfg.num_minibatches}"
        )
    grad_fn = jax.value_and_grad(functools.partial(ppo_loss, nets=nets, cfg=cfg), has_aux=True)

    def minibatch_update(carry, mb: PPOBatch):
        params, opt_state, lr = carry
        (_, metrics), grads = grad_fn(params, mb)
        if cfg.lr_schedule == "adaptive":
            lr = adapt_learning_rate(lr, metrics["train/approx_kl"], cfg)
        updates, opt_state = opt.update(grads, opt_state, params)
        updates = jax.tree.map(lambda u: -lr * u, updates)
        params = optax.apply_updates(params, updates)
        metrics = dict(metrics, **{"train/grad_norm": optax.global_norm(grads)})
        return (params, opt_state, lr), metrics

    def train_step(state: TrainState) -> tuple[TrainState, Metrics]:
        key, key_rollout, key_sgd = jax.random.split(state.key, 3)
        env_state, normalizer, traj = rollout(
            env,
            nets,
            state.params,
            state.normalizer,
            state.env_state,
            key_rollout,
            cfg.unroll_length,
        )
        advantages, returns = compute_gae(
            traj.reward,
            traj.value,
            traj.next_value,
            traj.done,
            traj.truncated,
            gamma=cfg.gamma,
            gae_lambda=cfg.gae_lambda,
        )
        batch = PPOBatch(**traj.experience(), advantage=advantages, returns=returns)  # [T, B, ...]
        lr = state.learning_rate
        if cfg.lr_schedule == "linear":
            frac = state.iteration.astype(jnp.float32) / cfg.num_iterations
            lr = jnp.asarray(cfg.learning_rate * (1.0 - frac), jnp.float32)

        def epoch(carry, key_epoch):
            minibatches = shuffle_minibatches(
                batch, key_epoch, cfg.num_minibatches, num_shards, mesh
            )
            return jax.lax.scan(minibatch_update, carry, minibatches)

        (params, opt_state, lr), sgd_metrics = jax.lax.scan(
            epoch,
            (state.params, state.opt_state, lr),
            jax.random.split(key_sgd, cfg.num_updates_per_batch),
        )
        metrics = {k: jnp.mean(v) for k, v in sgd_metrics.items()}
        finite = _all_finite(params) & _all_finite(list(metrics.values()))
        metrics.update(_rollout_metrics(traj, advantages, returns))
        metrics["train/learning_rate"] = lr
        metrics["train/action_std"] = jnp.mean(
            jnp.exp(nets.policy(params, traj.obs_actor[0, :1])[1])
        )
        metrics["train/nonfinite"] = 1.0 - finite.astype(jnp.float32)
        new_state = TrainState(
            params=params,
            opt_state=opt_state,
            normalizer=normalizer,
            env_state=env_state,
            key=key,
            learning_rate=lr,
            iteration=state.iteration + 1,
        )
        return new_state, metrics

    return train_step


def _rollout_metrics(traj: Any, advantages: jax.Array, returns: jax.Array) -> Metrics:
    done = traj.done
    episodes = jnp.sum(done)
    denom = jnp.maximum(episodes, 1.0)
    var_ret = jnp.var(returns)
    metrics = {
        "train/reward_mean": jnp.mean(traj.reward),
        "train/episodes": episodes,
        "train/episode_return": jnp.sum(done * traj.episode_return) / denom,
        "train/episode_length": jnp.sum(done * traj.episode_length) / denom,
        "train/truncation_fraction": jnp.sum(traj.truncated) / denom,
        "train/value_mean": jnp.mean(traj.value),
        "train/advantage_std": jnp.std(advantages),
        "train/explained_variance": 1.0
        - jnp.var(returns - traj.value) / jnp.maximum(var_ret, 1e-8),
    }
    for name, value in traj.metrics.items():
        metrics[name] = jnp.mean(value)
    return metrics
