"""The PPO train state: everything that changes during training, as one pytree.

Params, Adam state, observation normaliser, batched env state, RNG key, current learning rate and
iteration together make `TrainState`, so a step is `train_step(state) -> (state, metrics)`, a
checkpoint is that pytree, and a seed sweep is `jax.vmap(train_step)`.

Learning rate: Adam's update direction comes from `optax` (grad-norm clip + scale_by_adam) and
the step size is `TrainState.learning_rate`, set per minibatch by rsl_rl's adaptive-KL rule or
per iteration by a linear decay. Keeping it in the state (not in an optax schedule) makes the
adaptive schedule a pure function of the data and checkpoints it with everything else.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from envs.wrappers import TrainingEnv, TrainingState
from wbc.checkpoint import PolicyCheckpoint
from wbc.networks import PPONetworks
from wbc.normalizer import ObsNormalizer
from wbc.ppo.config import PPOConfig
from wbc.types import Params


@struct.dataclass
class TrainState:
    """Everything the train step changes.

    Attributes:
      params: `{"actor", "critic"}` params.
      opt_state: optax state of the gradient transformation (clip + Adam).
      normalizer: running observation statistics.
      env_state: batched env state.
      key: raw (2,) PRNG key.
      learning_rate: () current step size.
      iteration: () completed train steps (int32).
    """

    params: Params
    opt_state: optax.OptState
    normalizer: ObsNormalizer
    env_state: TrainingState
    key: jax.Array
    learning_rate: jax.Array
    iteration: jax.Array


def make_optimizer(cfg: PPOConfig) -> optax.GradientTransformation:
    """Global-norm clip then Adam's direction; the step size is applied by the train step."""
    return optax.chain(
        optax.clip_by_global_norm(cfg.max_grad_norm), optax.scale_by_adam(eps=cfg.adam_eps)
    )


def init_train_state(
    cfg: PPOConfig,
    env: TrainingEnv,
    nets: PPONetworks,
    opt: optax.GradientTransformation,
    key: jax.Array,
) -> TrainState:
    """Fresh params, optimiser, normaliser and env state from one key."""
    key_params, key_env, key_train = jax.random.split(key, 3)
    params = nets.init(key_params)
    spec = env.observation_spec
    normalizer = ObsNormalizer.create(
        spec.actor, spec.critic, clip=cfg.obs_clip, enabled=cfg.normalize_obs
    )
    return TrainState(
        params=params,
        opt_state=opt.init(params),
        normalizer=normalizer,
        env_state=env.reset(key_env),
        key=key_train,
        learning_rate=jnp.asarray(cfg.learning_rate, jnp.float32),
        iteration=jnp.zeros((), jnp.int32),
    )


def warm_start(
    state: TrainState, init: PolicyCheckpoint, opt: optax.GradientTransformation
) -> TrainState:
    """`state` with the params and normaliser of `init` and a fresh optimiser state for them.

    The iteration, learning rate, env state and RNG stay as initialised: a new run that starts
    from a trained policy (fine-tuning with other rewards, commands or randomisation).

    Raises:
      ValueError: the checkpoint's networks or observation sizes differ from this run's (every
        mismatching leaf is named), or its normaliser settings differ.
    """

    def shapes(tree) -> dict[str, tuple[int, ...]]:
        return {
            jax.tree_util.keystr(k): np.shape(v)
            for k, v in jax.tree_util.tree_flatten_with_path(tree)[0]
        }

    run, ckpt = shapes(state.params), shapes(init.params)
    mismatch = [
        f"params{k}: run {run.get(k, 'absent')}, checkpoint {ckpt.get(k, 'absent')}"
        for k in sorted(run.keys() | ckpt.keys())
        if run.get(k) != ckpt.get(k)
    ]
    for part in ("actor", "critic"):
        n_run = getattr(state.normalizer, part).mean.shape
        n_ckpt = np.shape(getattr(init.normalizer, part).mean)
        if n_run != n_ckpt:
            mismatch.append(f"{part} observation size: run {n_run}, checkpoint {n_ckpt}")
    if mismatch:
        raise ValueError(
            "init_from: the checkpoint does not fit this run's networks / observations: "
            + "; ".join(mismatch[:8])
            + (f" (+{len(mismatch) - 8} more)" if len(mismatch) > 8 else "")
        )
    if (init.normalizer.enabled, init.normalizer.clip) != (
        state.normalizer.enabled,
        state.normalizer.clip,
    ):
        raise ValueError(
            f"init_from: normaliser enabled/clip {init.normalizer.enabled}/{init.normalizer.clip} "
            f"differ from the run's {state.normalizer.enabled}/{state.normalizer.clip}"
        )

    def like(new, ref):  # the run's dtypes, so the train step sees the state it was traced for
        return jax.tree.map(lambda x, r: jnp.asarray(x, r.dtype), new, ref)

    params = like(init.params, state.params)
    normalizer = like(init.normalizer, state.normalizer)
    return state.replace(params=params, opt_state=opt.init(params), normalizer=normalizer)
