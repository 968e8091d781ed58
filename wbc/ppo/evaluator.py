"""Deterministic evaluation during training: one episode per eval env, the mean policy."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax.sharding import Mesh

from envs.wrappers import TrainingEnv
from wbc.networks import PPONetworks
from wbc.normalizer import ObsNormalizer
from wbc.policy import make_policy
from wbc.ppo.sharding import shard_env_state
from wbc.types import Metrics, Params


def make_evaluator(
    eval_env: TrainingEnv, nets: PPONetworks, num_steps: int, *, mesh: Mesh | None = None
) -> Callable[[Params, ObsNormalizer, jax.Array], Metrics]:
    """Deterministic policy rollout over one episode per env (not jitted; jit at the call site).

    Returns:
      `evaluate(params, normalizer, key) -> metrics` with `eval/episode_return`,
      `eval/episode_length`, `eval/done_fraction` and every env metric averaged over the steps
      of each env's first episode as `eval/<name>`.
    """

    def evaluate(params: Params, normalizer: ObsNormalizer, key: jax.Array) -> Metrics:
        state = eval_env.reset(key)
        if mesh is not None:
            state = shard_env_state(state, eval_env, mesh)
        policy = make_policy(params, normalizer, nets, deterministic=True)
        b = eval_env.num_envs
        metric_zeros = jax.tree.map(lambda x: jnp.zeros((b,)), state.env.metrics)

        def step(carry, _):
            state, alive, ret, length, sums = carry
            nxt = eval_env.step(state, policy(state.env.obs.actor))
            ret = ret + alive * nxt.env.reward
            length = length + alive
            sums = jax.tree.map(lambda s, m: s + alive * m, sums, nxt.env.metrics)
            alive = alive * (1.0 - nxt.env.done)
            return (nxt, alive, ret, length, sums), None

        init = (state, jnp.ones((b,)), jnp.zeros((b,)), jnp.zeros((b,)), metric_zeros)
        (_, alive, ret, length, sums), _ = jax.lax.scan(step, init, None, length=num_steps)
        metrics = {
            "eval/episode_return": jnp.mean(ret),
            "eval/episode_return_std": jnp.std(ret),
            "eval/episode_length": jnp.mean(length),
            "eval/done_fraction": 1.0 - jnp.mean(alive),
        }
        for name, s in sums.items():
            metrics[f"eval/{name}"] = jnp.mean(s / jnp.maximum(length, 1.0))
        return metrics

    return evaluate
