"""The WBC trainer's anchor: Brax PPO on MuJoCo Playground's `Go1JoystickFlatTerrain`.

Needs the optional `playground` and `brax` packages (imported lazily). Holds the adapter from a
Playground env to `envs.base.Env` (so our trainer and wrappers run on Go1 too), the env and
Brax PPO settings Playground documents for Go1, and the two work-arounds the anchor needs on the
device machine (no network, jax without `device_put_replicated`), each named where it is made.
"""

from __future__ import annotations

import contextlib
import functools
import struct as pystruct
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from envs.base import Observation, ObservationSpec, State
from wbc.networks import NetworkConfig
from wbc.ppo.config import PPOConfig

GO1 = "Go1JoystickFlatTerrain"
GO1_MESHES = ("trunk", "hip", "thigh", "thigh_mirror", "calf")
# Where placeholder Go1 meshes go when mujoco_menagerie is absent (never into site-packages).
PLACEHOLDER_MENAGERIE = Path(tempfile.gettempdir()) / "wildlma-menagerie-placeholders"


@struct.dataclass
class PlaygroundInfo:
    """Carry of a wrapped Playground env: its own info dict and our time-limit counter."""

    inner: Any
    step: jax.Array


class PlaygroundEnv:
    """Adapter from a MuJoCo Playground `MjxEnv` to the `envs.base.Env` protocol.

    Playground envs have no time limit (brax's EpisodeWrapper adds it); here `step` counts
    control steps and sets `truncated`/`done` at `episode_length`. Dict observations map to
    `Observation(actor=obs[actor_key], critic=obs[critic_key])`. Playground binds its physics
    model as `env.unwrapped._mjx_model`, so `*_with_model` swap that attribute for the duration
    of the trace, exactly as Playground's own domain-randomisation wrapper does.
    """

    def __init__(
        self,
        env: Any,
        episode_length: int,
        actor_key: str = "state",
        critic_key: str = "privileged_state",
    ):
        self._env = env
        self._episode_length = int(episode_length)
        self._actor_key, self._critic_key = actor_key, critic_key
        size = env.observation_size
        if isinstance(size, dict):
            self._spec = ObservationSpec(
                actor=int(np.prod(size[actor_key])), critic=int(np.prod(size[critic_key]))
            )
        else:
            self._spec = ObservationSpec(actor=int(size), critic=int(size))

    @property
    def observation_spec(self) -> ObservationSpec:
        return self._spec

    @property
    def action_size(self) -> int:
        return int(self._env.action_size)

    @property
    def episode_length(self) -> int:
        return self._episode_length

    @property
    def mjx_model(self) -> Any:
        return self._env.mjx_model

    def _obs(self, obs: Any) -> Observation:
        if isinstance(obs, dict):
            return Observation(actor=obs[self._actor_key], critic=obs[self._critic_key])
        return Observation(actor=obs, critic=obs)

    def _call_with_model(self, model: Any, fn, *args):
        inner = self._env.unwrapped
        old = inner._mjx_model
        inner._mjx_model = model
        try:
            return fn(*args)
        finally:
            inner._mjx_model = old

    def _metrics(self, metrics: dict) -> dict:
        return {k: jnp.asarray(v, jnp.float32) for k, v in metrics.items()}

    def reset_with_model(self, model: Any, key: jax.Array) -> State:
        s = self._call_with_model(model, self._env.reset, key)
        zero = jnp.zeros(())
        return State(
            data=s.data,
            obs=self._obs(s.obs),
            reward=zero,
            done=zero,
            truncated=zero,
            info=PlaygroundInfo(inner=s.info, step=jnp.zeros((), jnp.int32)),
            metrics=self._metrics(s.metrics),
        )

    def step_with_model(self, model: Any, state: State, action: jax.Array) -> State:
        from mujoco_playground._src import mjx_env

        inner_state = mjx_env.State(
            data=state.data,
            obs={self._actor_key: state.obs.actor, self._critic_key: state.obs.critic},
            reward=state.reward,
            done=jnp.zeros(()),
            metrics=dict(state.metrics),
            info=state.info.inner,
        )
        s = self._call_with_model(model, self._env.step, inner_state, action)
        step = state.info.step + 1
        terminated = s.done > 0
        timeout = step >= self._episode_length
        return State(
            data=s.data,
            obs=self._obs(s.obs),
            reward=jnp.asarray(s.reward, jnp.float32),
            done=jnp.logical_or(terminated, timeout).astype(jnp.float32),
            truncated=jnp.logical_and(timeout, jnp.logical_not(terminated)).astype(jnp.float32),
            info=PlaygroundInfo(inner=s.info, step=step),
            metrics=self._metrics(s.metrics),
        )

    def reset(self, key: jax.Array) -> State:
        return self.reset_with_model(self.mjx_model, key)

    def step(self, state: State, action: jax.Array) -> State:
        return self.step_with_model(self.mjx_model, state, action)


def _placeholder_stl() -> bytes:
    """A binary STL of one tiny tetrahedron."""
    v = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]], np.float32)
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    blob = b"placeholder".ljust(80, b" ") + pystruct.pack("<I", len(faces))
    for f in faces:
        blob += pystruct.pack("<3f", 0, 0, 0) + v[list(f)].tobytes() + b"\0\0"
    return blob


def ensure_go1_meshes() -> bool:
    """Point Playground at placeholder Go1 meshes when mujoco_menagerie lacks them.

    Why: `registry.load(GO1)` calls `mjx_env.ensure_menagerie_exists()`, which git-clones
    mujoco_menagerie into site-packages when `mjx_env.MENAGERIE_PATH` is missing (the device
    machine has no network: the clone fails), and `go1.base.get_assets()` then reads the STLs
    under `MENAGERIE_PATH / "unitree_go1" / "assets"`. The Go1 XMLs use these meshes only for
    contype=0 visual geoms of bodies with explicit inertials, so tiny placeholders leave the
    physics unchanged. Both upstream functions read the module attribute at call time, so it is
    redirected to `PLACEHOLDER_MENAGERIE` (a temporary folder) instead of writing into the
    installed package. Returns True if placeholders are in use.
    """
    from mujoco_playground._src import mjx_env

    def has_meshes(root: Path) -> bool:
        return all((root / "unitree_go1" / "assets" / f"{m}.stl").exists() for m in GO1_MESHES)

    if Path(mjx_env.MENAGERIE_PATH) == PLACEHOLDER_MENAGERIE:
        return True
    if has_meshes(Path(mjx_env.MENAGERIE_PATH)):
        return False
    assets = PLACEHOLDER_MENAGERIE / "unitree_go1" / "assets"
    assets.mkdir(parents=True, exist_ok=True)
    for m in GO1_MESHES:
        (assets / f"{m}.stl").write_bytes(_placeholder_stl())
    mjx_env.MENAGERIE_PATH = PLACEHOLDER_MENAGERIE
    return True


@contextlib.contextmanager
def device_put_replicated_shim() -> Iterator[bool]:
    """`jax.device_put_replicated` for Brax while the block runs; yields True if it was missing.

    Why: Brax 0.14.2's `training/agents/ppo/train.py` replicates its training state with
    `jax.device_put_replicated`, which jax >= 0.10 no longer has (AttributeError at the start of
    `ppo.train`; google/brax#671). The stand-in broadcasts along a leading device axis and
    `jax.device_put`s with a sharding over that axis, what the removed function did.
    """
    if hasattr(jax, "device_put_replicated"):
        yield False
        return

    def device_put_replicated(x, devices):
        devices = list(devices)
        mesh = jax.sharding.Mesh(np.asarray(devices), ("d",))
        sharding = NamedSharding(mesh, P("d"))

        def put(a):
            a = jnp.asarray(a)
            return jax.device_put(jnp.broadcast_to(a, (len(devices),) + a.shape), sharding)

        return jax.tree.map(put, x)

    jax.device_put_replicated = device_put_replicated
    try:
        yield True
    finally:
        del jax.device_put_replicated


def load_go1(tiny: bool) -> tuple[Any, Any, Any]:
    """Playground Go1 joystick env (impl="jax"), its randomizer and Brax PPO defaults.

    MJX `impl="jax"`: the warp implementation cannot be carried to the device machine.
    """
    from mujoco_playground import registry
    from mujoco_playground.config import locomotion_params

    ensure_go1_meshes()
    env_cfg = registry.get_default_config(GO1)
    env_cfg.impl = "jax"
    if tiny:
        env_cfg.episode_length = 50
    env = registry.load(GO1, config=env_cfg)
    ppo_params = locomotion_params.brax_ppo_config(GO1, impl="jax")
    return env, registry.get_domain_randomizer(GO1), ppo_params


def go1_ppo_config(ppo_params: Any, num_envs: int) -> PPOConfig:
    """Our `PPOConfig` mirroring Playground's Brax Go1 settings (same batch and SGD shape)."""
    net = ppo_params.network_factory
    return PPOConfig(
        num_envs=num_envs,
        unroll_length=int(ppo_params.unroll_length),
        num_minibatches=int(ppo_params.num_minibatches),
        num_updates_per_batch=int(ppo_params.num_updates_per_batch),
        learning_rate=float(ppo_params.learning_rate),
        lr_schedule="constant",
        gamma=float(ppo_params.discounting),
        gae_lambda=0.95,
        clip_eps=float(ppo_params.get("clipping_epsilon", 0.3)),
        value_clip=None,
        value_coef=0.5,
        entropy_coef=float(ppo_params.entropy_cost),
        reset_mode="cached",  # as Playground's wrap_for_brax_training (full_reset=False)
        max_grad_norm=float(ppo_params.max_grad_norm),
        network=NetworkConfig(
            actor_hidden=tuple(net.policy_hidden_layer_sizes),
            critic_hidden=tuple(net.value_hidden_layer_sizes),
            activation="silu",  # brax's default (swish)
        ),
    )


def playground_training_env(
    env: Any, randomizer: Any, num_envs: int, episode_length: int
) -> tuple[Callable, Callable]:
    """(step, reset) of `env` through Playground's own brax training wrappers (the anchor's env
    path), `reset` taking one key for the whole batch."""
    from mujoco_playground import wrapper

    benv = wrapper.wrap_for_brax_training(
        env,
        episode_length=episode_length,
        action_repeat=1,
        randomization_fn=functools.partial(
            randomizer, rng=jax.random.split(jax.random.PRNGKey(0), num_envs)
        ),
    )
    return benv.step, lambda key: benv.reset(jax.random.split(key, num_envs))


def measure_brax_ppo(num_envs: int, tiny: bool, intervals: int) -> dict:
    """Training env-steps/s of Brax PPO on Playground Go1 with its documented defaults.

    Evaluations off; timed between progress callbacks after the first two (which pay Brax's two
    compiles). Where `num_envs` differs from Playground's 8192, one unroll per SGD batch is kept
    (`batch_size = num_envs / num_minibatches`, as 256 = 8192 / 32 in its defaults).
    """
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo
    from mujoco_playground import wrapper

    env, randomizer, p = load_go1(tiny)
    p = p.copy_and_resolve_references() if hasattr(p, "copy_and_resolve_references") else p
    params = dict(p)
    net = dict(params.pop("network_factory"))
    params["num_envs"] = num_envs
    params["batch_size"] = num_envs // int(params["num_minibatches"])
    if tiny:
        params.update(
            unroll_length=4, num_minibatches=2, num_updates_per_batch=1, batch_size=num_envs // 2
        )
        params["num_resets_per_eval"] = 1
        net = dict(net, policy_hidden_layer_sizes=(32, 32), value_hidden_layer_sizes=(32, 32))
        params["episode_length"] = 50
    resets = max(int(params.get("num_resets_per_eval", 0)), 1)
    per_train_step = params["batch_size"] * params["unroll_length"] * params["num_minibatches"]
    interval_steps = resets * per_train_step  # one training step per epoch
    params["num_evals"] = intervals + 1
    params["num_timesteps"] = intervals * interval_steps
    stamps: list[tuple[float, int]] = []

    def progress(step, metrics):
        del metrics
        stamps.append((time.perf_counter(), int(step)))

    t_start = time.perf_counter()
    with device_put_replicated_shim() as shimmed:
        ppo.train(
            environment=env,
            wrap_env_fn=wrapper.wrap_for_brax_training,
            randomization_fn=randomizer,
            network_factory=functools.partial(ppo_networks.make_ppo_networks, **net),
            progress_fn=progress,
            run_evals=False,
            **params,
        )
    total_s = time.perf_counter() - t_start
    if len(stamps) < 3:
        raise RuntimeError(f"brax PPO reported {len(stamps)} intervals; need >= 3 to skip compiles")
    steady = stamps[1:]  # intervals 1 and 2 include brax's two compiles
    dt = steady[-1][0] - steady[0][0]
    steps = steady[-1][1] - steady[0][1]
    return {
        "steps_per_s": steps / dt,
        "timed_env_steps": steps,
        "first_two_intervals_s": stamps[1][0] - t_start,
        "total_s": total_s,
        "brax_params": {k: v for k, v in params.items() if isinstance(v, int | float | bool)},
        "device_put_replicated_shim": shimmed,
    }
