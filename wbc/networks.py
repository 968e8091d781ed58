"""Policy and value networks of the whole-body controller (asymmetric actor-critic).

The actor is an MLP on the (normalised) actor observation that outputs the mean of a diagonal
Gaussian whose log-std is a learned, state-independent vector (as rsl_rl / legged_gym). The
distribution is *tanh-free*: sampled actions are unbounded and the env is responsible for
clipping/scaling them into joint targets, which keeps log-probabilities exact and avoids the
tanh-Gaussian's saturation at joint limits. The log-std is clipped to
[`min_log_std`, `max_log_std`] where it is read, so a runaway entropy bonus cannot blow it up.
The critic is an MLP on the privileged critic observation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Literal

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs.base import ObservationSpec
from wbc.types import Params

Activation = Literal["elu", "relu", "tanh", "silu", "gelu"]

_ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "elu": nn.elu,
    "relu": nn.relu,
    "tanh": nn.tanh,
    "silu": nn.silu,
    "gelu": nn.gelu,
}


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """Sizes of the actor and critic MLPs.

    Attributes:
      actor_hidden: hidden layer widths of the actor (rsl_rl's legged default).
      critic_hidden: hidden layer widths of the critic.
      activation: nonlinearity between hidden layers.
      init_std: initial action standard deviation (rsl_rl `init_noise_std`).
      min_log_std: lower clip of the log-std when it is read.
      max_log_std: upper clip of the log-std when it is read.
      layer_norm: LayerNorm after every hidden Dense (off by default, as rsl_rl).
    """

    actor_hidden: tuple[int, ...] = (512, 256, 128)
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    activation: Activation = "elu"
    init_std: float = 1.0
    min_log_std: float = -5.0
    max_log_std: float = 2.0
    layer_norm: bool = False

    def __post_init__(self):
        for name in ("actor_hidden", "critic_hidden"):
            widths = getattr(self, name)
            if not isinstance(widths, tuple) or not widths or any(w <= 0 for w in widths):
                raise ValueError(
                    f"NetworkConfig.{name} must be a non-empty tuple of positive ints, got {widths!r}"
                )
        if self.activation not in _ACTIVATIONS:
            raise ValueError(
                f"NetworkConfig.activation={self.activation!r} not in {sorted(_ACTIVATIONS)}"
            )
        if self.init_std <= 0:
            raise ValueError(f"NetworkConfig.init_std must be positive, got {self.init_std}")
        if not self.min_log_std < jnp.log(self.init_std) < self.max_log_std:
            raise ValueError(
                f"log(init_std)={float(jnp.log(self.init_std)):.3f} must lie in "
                f"(min_log_std, max_log_std)=({self.min_log_std}, {self.max_log_std})"
            )

    def smoke(self) -> NetworkConfig:
        """Tiny networks for tests and laptops."""
        return dataclasses.replace(self, actor_hidden=(32, 32), critic_hidden=(32, 32))


class MLP(nn.Module):
    """Dense stack; the last layer is linear.

    Attributes:
      hidden: widths of the hidden layers.
      out_size: width of the output layer.
      activation: name of the hidden nonlinearity.
      layer_norm: LayerNorm after each hidden Dense.
      out_scale: std multiplier of the output layer's LeCun init (small for policy means).

    Hidden layers use orthogonal init with gain sqrt(2) (rsl_rl's); the output layer a LeCun
    (fan-in, truncated normal) init scaled by `out_scale`.
    """

    hidden: Sequence[int] = (256, 256)
    out_size: int = 1
    activation: str = "elu"
    layer_norm: bool = False
    out_scale: float = 1.0

    @nn.compact
    def __call__(self, x: jax.Array, *, train: bool = False) -> jax.Array:
        """(..., D_in) -> (..., out_size). `train` is unused (no dropout/batch-norm)."""
        del train
        act = _ACTIVATIONS[self.activation]
        for i, width in enumerate(self.hidden):
            x = nn.Dense(
                width, kernel_init=nn.initializers.orthogonal(jnp.sqrt(2.0)), name=f"dense_{i}"
            )(x)
            if self.layer_norm:
                x = nn.LayerNorm(name=f"norm_{i}")(x)
            x = act(x)
        return nn.Dense(
            self.out_size,
            kernel_init=nn.initializers.variance_scaling(
                self.out_scale**2, "fan_in", "truncated_normal"
            ),
            name="out",
        )(x)


class GaussianActor(nn.Module):
    """Diagonal Gaussian policy with a state-independent log-std parameter.

    Attributes:
      action_size: action dimension A.
      hidden: MLP widths.
      activation: hidden nonlinearity.
      layer_norm: LayerNorm in the MLP.
      init_std: initial standard deviation.
      min_log_std: clip of the log-std (low).
      max_log_std: clip of the log-std (high).
    """

    action_size: int
    hidden: Sequence[int] = (512, 256, 128)
    activation: str = "elu"
    layer_norm: bool = False
    init_std: float = 1.0
    min_log_std: float = -5.0
    max_log_std: float = 2.0

    @nn.compact
    def __call__(
        self, obs: jax.Array, *, train: bool = False
    ) -> tuple[tuple[jax.Array, jax.Array], dict]:
        """(..., actor_size) -> ((mean (..., A), log_std (..., A)), aux)."""
        mean = MLP(
            self.hidden, self.action_size, self.activation, self.layer_norm, 0.01, name="mlp"
        )(obs, train=train)
        log_std = self.param(
            "log_std", nn.initializers.constant(jnp.log(self.init_std)), (self.action_size,)
        )
        log_std = jnp.clip(log_std, self.min_log_std, self.max_log_std)
        log_std = jnp.broadcast_to(log_std, mean.shape)
        return (mean, log_std), {}


class Critic(nn.Module):
    """State-value function on the privileged critic observation.

    Attributes:
      hidden: MLP widths.
      activation: hidden nonlinearity.
      layer_norm: LayerNorm in the MLP.
    """

    hidden: Sequence[int] = (512, 256, 128)
    activation: str = "elu"
    layer_norm: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array, *, train: bool = False) -> tuple[jax.Array, dict]:
        """(..., critic_size) -> (value (...,), aux)."""
        v = MLP(self.hidden, 1, self.activation, self.layer_norm, 1.0, name="mlp")(obs, train=train)
        return v[..., 0], {}


@dataclasses.dataclass(frozen=True)
class PPONetworks:
    """The actor and critic modules with the observation sizes they were built for.

    Params are `{"actor": ..., "critic": ...}`.
    """

    actor: GaussianActor
    critic: Critic
    obs_spec: ObservationSpec
    action_size: int

    def init(self, key: jax.Array) -> Params:
        """Fresh params `{"actor", "critic"}`."""
        key_actor, key_critic = jax.random.split(key)
        return {
            "actor": self.actor.init(key_actor, jnp.zeros((1, self.obs_spec.actor)))["params"],
            "critic": self.critic.init(key_critic, jnp.zeros((1, self.obs_spec.critic)))["params"],
        }

    def policy(self, params: Params, obs_actor: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(..., actor_size) normalised obs -> (mean, log_std), each (..., A)."""
        (mean, log_std), _ = self.actor.apply({"params": params["actor"]}, obs_actor)
        return mean, log_std

    def value(self, params: Params, obs_critic: jax.Array) -> jax.Array:
        """(..., critic_size) normalised obs -> (...,) value."""
        v, _ = self.critic.apply({"params": params["critic"]}, obs_critic)
        return v


def make_networks(cfg: NetworkConfig, obs_spec: ObservationSpec, action_size: int) -> PPONetworks:
    """Build the actor and critic for an env's observation spec and action size."""
    if action_size <= 0:
        raise ValueError(f"action_size must be positive, got {action_size}")
    if obs_spec.actor <= 0 or obs_spec.critic <= 0:
        raise ValueError(f"observation sizes must be positive, got {obs_spec}")
    actor = GaussianActor(
        action_size=action_size,
        hidden=cfg.actor_hidden,
        activation=cfg.activation,
        layer_norm=cfg.layer_norm,
        init_std=cfg.init_std,
        min_log_std=cfg.min_log_std,
        max_log_std=cfg.max_log_std,
    )
    critic = Critic(hidden=cfg.critic_hidden, activation=cfg.activation, layer_norm=cfg.layer_norm)
    return PPONetworks(actor=actor, critic=critic, obs_spec=obs_spec, action_size=action_size)


def gaussian_log_prob(x: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """(..., A) -> (...,) log-density of a diagonal Gaussian."""
    z = (x - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * jnp.square(z) - log_std - 0.5 * jnp.log(2.0 * jnp.pi), axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    """(..., A) -> (...,) entropy of a diagonal Gaussian (nats)."""
    return jnp.sum(log_std + 0.5 * (1.0 + jnp.log(2.0 * jnp.pi)), axis=-1)


def gaussian_kl(
    mean_p: jax.Array, log_std_p: jax.Array, mean_q: jax.Array, log_std_q: jax.Array
) -> jax.Array:
    """(..., A) -> (...,) KL(p || q) of two diagonal Gaussians."""
    var_p = jnp.exp(2.0 * log_std_p)
    var_q = jnp.exp(2.0 * log_std_q)
    return jnp.sum(
        log_std_q - log_std_p + (var_p + jnp.square(mean_p - mean_q)) / (2.0 * var_q) - 0.5, axis=-1
    )
