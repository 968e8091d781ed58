"""A trained WBC policy: the policy function of params, and its loader from a run directory (or
the shipped `checkpoints/wbc/`).

A run directory written by `experiments/train_wbc.py` holds `config.json` with the PPO config
under "ppo" and the task config under "run"/"task"; this rebuilds both, the networks and the
deterministic policy function, without constructing the env or the trainer (no optax, no MJX env).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp

from wbc.checkpoint import load_policy
from wbc.networks import PPONetworks, make_networks
from wbc.normalizer import ObsNormalizer
from wbc.ppo.config import PPOConfig, config_from_dict
from wbc.task.config import TaskConfig, action_size
from wbc.task.observation import observation_spec
from wbc.types import Params


def make_policy(
    params: Params, normalizer: ObsNormalizer, nets: PPONetworks, deterministic: bool = True
) -> Callable[..., jax.Array]:
    """A policy function for evaluation and deployment.

    Args:
      params: `{"actor", ...}` params (may be traced: the function closes over them).
      normalizer: observation statistics (read only).
      nets: the networks.
      deterministic: act with the Gaussian mean; else sample (then pass a key).

    Returns:
      `policy(obs_actor (..., actor_size), key=None) -> action (..., A)`.
    """

    def policy(obs_actor: jax.Array, key: jax.Array | None = None) -> jax.Array:
        mean, log_std = nets.policy(params, normalizer.normalize_actor(obs_actor))
        if deterministic:
            return mean
        if key is None:
            raise ValueError("a stochastic policy needs a PRNG key")
        return mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)

    return policy


@dataclasses.dataclass(frozen=True)
class WBCPolicy:
    """Attributes:
    task: the task config it was trained on (mode, gains, obs history, command frame).
    ppo: the trainer config (network sizes).
    policy: `obs_actor (..., actor_size) -> action (..., A)`, deterministic.
    step: training iteration of the checkpoint.
    run_dir: the folder it was loaded from.
    nets: the networks `policy` applies.
    params: their params (numpy leaves).
    normalizer: the observation statistics `policy` applies.
    """

    task: TaskConfig
    ppo: PPOConfig
    policy: Callable[[jax.Array], jax.Array]
    step: int
    run_dir: Path
    nets: PPONetworks
    params: Params
    normalizer: ObsNormalizer


def task_config_from_run(config: dict) -> TaskConfig:
    try:
        task = config["run"]["task"]
    except KeyError as e:
        raise ValueError(
            f"config.json has no run/task section (not a train_wbc run): {e}"
        ) from None
    return config_from_dict(TaskConfig, task)


def load_wbc(run_dir: str | Path, step: int | None = None) -> WBCPolicy:
    """Load the policy of a train_wbc run directory.

    Raises:
      FileNotFoundError: no checkpoint there (the message names the folder).
      ValueError: the config does not describe a WBC task or its sizes do not match the params.
    """
    run_dir = Path(run_dir)
    if not (run_dir / "config.json").exists():
        raise FileNotFoundError(f"{run_dir}: no config.json (expected a train_wbc run directory)")
    ckpt = load_policy(run_dir, step)
    task = task_config_from_run(ckpt.config)
    ppo = PPOConfig.from_dict(ckpt.config["ppo"])
    nets = make_networks(ppo.network, observation_spec(task), action_size(task.mode))
    expected = jax.tree.map(lambda x: x.shape, jax.eval_shape(nets.init, jax.random.PRNGKey(0)))
    got = jax.tree.map(lambda x: x.shape, ckpt.params)
    if expected != got:
        raise ValueError(
            f"{run_dir}: checkpoint param shapes {got} do not match the config's {expected}"
        )
    policy = make_policy(ckpt.params, ckpt.normalizer, nets, deterministic=True)
    return WBCPolicy(
        task=task,
        ppo=ppo,
        policy=policy,
        step=ckpt.step,
        run_dir=run_dir,
        nets=nets,
        params=ckpt.params,
        normalizer=ckpt.normalizer,
    )
