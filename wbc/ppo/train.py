"""PPO trainer: one jitted `train_step` (rollout + epochs of minibatch updates) and a plain loop.

Pieces, top to bottom:

* `TrainState`: everything that changes during training (params, Adam state, observation
  normaliser, batched env state, RNG key, current learning rate, iteration) as one pytree, so a
  step is `train_step(state) -> (state, metrics)`, a checkpoint is that pytree, and a seed sweep
  is `jax.vmap(train_step)`.
* `make_train_step(cfg, env, nets, opt)`: returns the pure step. It is jitted once, at the
  boundary in `train`, with `donate_argnums=0` and fixed in/out shardings (so it never
  recompiles when a sharding or a weak type flips, which brax's PPO does).
* `train(cfg, env, run_dir=...)`: the plain-Python outer loop: progress bar, tensorboard events,
  `metrics.jsonl`, deterministic evaluation, orbax checkpoints, resume, NaN/inf guard.

Learning rate: Adam's update direction comes from `optax` (grad-norm clip + scale_by_adam) and
the step size is `TrainState.learning_rate`, set per minibatch by rsl_rl's adaptive-KL rule or
per iteration by a linear decay. Keeping it in the state (not in an optax schedule) makes the
adaptive schedule a pure function of the data and checkpoints it with everything else.

Sharding: envs are sharded over a 1-D device mesh with axis name "env" (`make_mesh`); params,
optimiser state, normaliser and keys are replicated. Each device's slice of a rollout is
shuffled locally and every minibatch takes an equal share from every device, so the epochs move
no experience between devices; gradients and normaliser statistics are global reductions that
XLA turns into all-reduces. With one device this is plain single-device training.

Multi-host (several GPU hosts): call `jax.distributed.initialize()` (coordinator address,
process count and id, or let a cluster environment such as SLURM provide them) at the top of the
launch script on every host *before any other JAX call*, then call `train` unchanged on every
host: `make_mesh()` spans `jax.devices()` (all hosts' devices), the initial state is created by a
jitted function with global out-shardings (each host materialises only its shards), logged
metrics are replicated scalars every host can read, and orbax writes one checkpoint
cooperatively. `num_envs` must be a multiple of the global device count. Run the same command
with the same `run_dir` (on a shared filesystem) on every host.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from envs.base import Env
from envs.wrappers import RandomizationFn, TrainingEnv, TrainingState, wrap_for_training
from wbc.checkpoint import (
    Checkpointer,
    PolicyCheckpoint,
    load_policy,
    read_config,
    write_config,
)
from wbc.networks import PPONetworks, make_networks
from wbc.normalizer import ObsNormalizer
from wbc.policy import make_policy
from wbc.ppo.config import PPOConfig
from wbc.ppo.losses import PPOBatch, compute_gae, ppo_loss
from wbc.ppo.rollout import rollout
from wbc.types import Metrics, Params

ENV_AXIS = "env"

Callback = Callable[[int, int, dict[str, float]], None]
"""Called after every logged iteration with (iteration, env_steps, metrics)."""


class NonFiniteError(RuntimeError):
    """The loss or the params became NaN/inf; the last good checkpoint is kept."""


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


@dataclasses.dataclass(frozen=True)
class TrainResult:
    """What `train` returns.

    Attributes:
      state: the final train state.
      nets: the networks (for `make_policy`).
      history: the logged metrics, one dict per logged iteration.
      run_dir: where logs and checkpoints went.
    """

    state: TrainState
    nets: PPONetworks
    history: list[dict[str, float]]
    run_dir: Path


# -- pure pieces --------------------------------------------------------------------------------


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


def adapt_learning_rate(lr: jax.Array, kl: jax.Array, cfg: PPOConfig) -> jax.Array:
    """rsl_rl's adaptive rule: /1.5 when KL > 2 desired, *1.5 when 0 < KL < desired / 2."""
    lower = jnp.maximum(cfg.min_learning_rate, lr / 1.5)
    higher = jnp.minimum(cfg.max_learning_rate, lr * 1.5)
    lr = jnp.where(kl > 2.0 * cfg.desired_kl, lower, lr)
    return jnp.where((kl < 0.5 * cfg.desired_kl) & (kl > 0.0), higher, lr)


def _all_finite(tree: Any) -> jax.Array:
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.asarray(True)


def _constrain(x: jax.Array, mesh: Mesh | None, spec: P) -> jax.Array:
    if mesh is None:
        return x
    return jax.lax.with_sharding_constraint(x, NamedSharding(mesh, spec))


def _shuffle_minibatches(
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
        x = _constrain(x, mesh, P(ENV_AXIS))
        return x

    local = jax.tree.map(per_leaf, batch)
    n_local = jax.tree.leaves(local)[0].shape[1]
    perms = jax.vmap(lambda k: jax.random.permutation(k, n_local))(keys)  # [D, n_local]

    def permute(x):
        x = jax.vmap(lambda xi, pi: jnp.take(xi, pi, axis=0))(x, perms)
        rest = x.shape[2:]
        x = jnp.reshape(x, (num_shards, num_minibatches, n_local // num_minibatches) + rest)
        x = jnp.swapaxes(x, 0, 1)  # [M, D, n_local / M, ...]
        x = _constrain(x, mesh, P(None, ENV_AXIS))
        return jnp.reshape(x, (num_minibatches, -1) + rest)  # [M, N / M, ...]

    return jax.tree.map(permute, local)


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
        batch = PPOBatch(
            obs_actor=traj.obs_actor,
            obs_critic=traj.obs_critic,
            action=traj.action,
            log_prob=traj.log_prob,
            action_mean=traj.action_mean,
            action_log_std=traj.action_log_std,
            value=traj.value,
            advantage=advantages,
            returns=returns,
        )  # [T, B, ...]
        lr = state.learning_rate
        if cfg.lr_schedule == "linear":
            frac = state.iteration.astype(jnp.float32) / cfg.num_iterations
            lr = jnp.asarray(cfg.learning_rate * (1.0 - frac), jnp.float32)

        def epoch(carry, key_epoch):
            minibatches = _shuffle_minibatches(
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
            state = _shard_env_state(state, eval_env, mesh)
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


# -- sharding -----------------------------------------------------------------------------------


def make_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A 1-D mesh with axis "env" over `devices` (default: all, across hosts)."""
    devices = list(jax.devices() if devices is None else devices)
    return Mesh(np.asarray(devices), (ENV_AXIS,))


def _env_state_shardings(state: TrainingState, env: TrainingEnv, mesh: Mesh) -> Any:
    axes = env.env_axes(state)
    return jax.tree.map(
        lambda ax, x: None if x is None else NamedSharding(mesh, P(ENV_AXIS) if ax == 0 else P()),
        axes,
        state,
        is_leaf=lambda x: x is None,
    )


def _shard_env_state(state: TrainingState, env: TrainingEnv, mesh: Mesh) -> TrainingState:
    shardings = _env_state_shardings(state, env, mesh)
    return jax.tree.map(jax.lax.with_sharding_constraint, state, shardings)


def train_state_shardings(abstract: TrainState, env: TrainingEnv, mesh: Mesh) -> TrainState:
    """NamedShardings for a train state: env state on the "env" axis, the rest replicated."""
    replicated = NamedSharding(mesh, P())
    shardings = jax.tree.map(lambda _: replicated, abstract.replace(env_state=None))
    return shardings.replace(env_state=_env_state_shardings(abstract.env_state, env, mesh))


# -- the outer loop -----------------------------------------------------------------------------


def _check_resume_config(saved: dict[str, Any], current: dict[str, Any], run_dir: Path) -> None:
    if saved == current:
        return
    diff = _dict_diff(saved, current)
    raise ValueError(
        f"--resume: the config differs from {run_dir / 'config.json'} in {diff}; resume with the "
        "saved config (wbc.checkpoint.read_config) or start a new run directory"
    )


def _dict_diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _dict_diff(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [f"{prefix[:-1]}: {a!r} -> {b!r}"]


class _Logger:
    """metrics.jsonl + tensorboard events + rich progress bar + callbacks."""

    def __init__(self, run_dir: Path, total_steps: int, start_steps: int, progress: bool):
        from tensorboardX import SummaryWriter

        self.jsonl = (run_dir / "metrics.jsonl").open("a")
        self.writer = SummaryWriter(str(run_dir / "tb"))
        self.progress = None
        if progress:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self.progress = Progress(
                TextColumn("[bold]PPO"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("env steps  {task.fields[sps]} steps/s  reward {task.fields[reward]}"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
            )
            self.progress.start()
            self.task = self.progress.add_task(
                "train", total=total_steps, completed=start_steps, sps="-", reward="-"
            )

    def log(self, iteration: int, env_steps: int, metrics: dict[str, float]) -> None:
        row = {"iteration": iteration, "env_steps": env_steps, "time": time.time(), **metrics}
        self.jsonl.write(json.dumps(row) + "\n")
        self.jsonl.flush()
        for k, v in metrics.items():
            self.writer.add_scalar(k, v, env_steps)
        self.writer.flush()
        if self.progress is not None:
            sps = metrics.get("train/env_steps_per_s")
            self.progress.update(
                self.task,
                completed=env_steps,
                sps=f"{sps:,.0f}" if sps is not None else "-",
                reward=f"{metrics.get('train/episode_return', float('nan')):.3f}",
            )

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
        self.writer.close()
        self.jsonl.close()


def train(
    cfg: PPOConfig,
    env: Env,
    *,
    run_dir: str | Path,
    eval_env: Env | None = None,
    resume: bool = False,
    progress: bool = True,
    callbacks: Sequence[Callback] = (),
    randomization_fn: RandomizationFn | None = None,
    run_config: Mapping[str, Any] | None = None,
    mesh: Mesh | None = None,
    deadline: float | None = None,
    init_from: str | Path | None = None,
) -> TrainResult:
    """Train a PPO policy on `env`, logging and checkpointing into `run_dir`.

    Args:
      cfg: trainer config.
      env: the unbatched training env; wrapped here with `cfg.num_envs` envs.
      run_dir: output directory (`config.json`, `metrics.jsonl`, `tb/`, `checkpoints/`).
      eval_env: unbatched env for deterministic evaluation (default: `env`).
      resume: continue from the latest checkpoint in `run_dir`; the config must equal the saved.
      progress: show a rich progress bar.
      callbacks: called with (iteration, env_steps, metrics) after each logged iteration.
      randomization_fn: domain randomisation for the training envs (see `envs.wrappers`).
      run_config: extra config (e.g. the task's) stored under "run" in `config.json`.
      mesh: 1-D device mesh with axis "env" (default: all devices).
      deadline: wall-clock time (`time.time()`) at which the run stops early: the iteration
        that passes it is evaluated (if evaluations are on), checkpointed and logged as the last.
      init_from: a run directory (or a shipped checkpoint folder such as `checkpoints/wbc`) whose
        latest policy item (params + normaliser) starts a new run (`warm_start`); recorded in
        `config.json`. Ignored when resuming (the run's own checkpoint is restored).

    Returns:
      A `TrainResult`.

    Raises:
      NonFiniteError: the loss or params went NaN/inf (the message names the iteration).
      FileExistsError: `run_dir` already has checkpoints and `resume` is False.
      ValueError: `init_from`'s networks or observation sizes differ from this run's.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    mesh = make_mesh() if mesh is None else mesh
    if cfg.num_envs % mesh.size or cfg.num_eval_envs % mesh.size:
        raise ValueError(
            f"num_envs={cfg.num_envs} and num_eval_envs={cfg.num_eval_envs} must be multiples of "
            f"the {mesh.size} devices of the mesh"
        )
    full_config = {"ppo": cfg.to_dict(), "run": dict(run_config or {})}
    if init_from is not None:
        full_config["init_from"] = str(init_from)
    full_config = json.loads(json.dumps(full_config))  # tuples -> lists, as read back

    ckpt = Checkpointer(run_dir, max_to_keep=cfg.max_checkpoints)
    step = ckpt.latest_step()
    if resume:
        _check_resume_config(read_config(run_dir), full_config, run_dir)
        if step is None:
            raise FileNotFoundError(f"--resume: no checkpoint in {ckpt.directory}")
    elif step is not None:
        raise FileExistsError(
            f"{ckpt.directory} already holds checkpoints; pass resume=True or a new run_dir"
        )

    train_env = wrap_for_training(
        env, num_envs=cfg.num_envs, randomization_fn=randomization_fn, reset_mode=cfg.reset_mode
    )
    nets = make_networks(cfg.network, env.observation_spec, env.action_size)
    opt = make_optimizer(cfg)
    init_fn = functools.partial(init_train_state, cfg, train_env, nets, opt)
    key = jax.random.PRNGKey(cfg.seed)
    abstract = jax.eval_shape(init_fn, key)
    shardings = train_state_shardings(abstract, train_env, mesh)
    replicated = NamedSharding(mesh, P())

    if resume:
        assert step is not None
        target = jax.tree.map(
            lambda s, sh: jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=sh), abstract, shardings
        )
        learner, env_state, _ = ckpt.restore_state(
            step, target.replace(env_state=None), target.env_state
        )
        if env_state is None:  # dropped to move the run between machines: fresh resets
            print(
                f"resume: checkpoint {step} has no env state; the {cfg.num_envs} envs start "
                "from fresh resets (params, optimiser, normaliser and RNG are restored)",
                flush=True,
            )
            env_state = jax.jit(train_env.reset, out_shardings=shardings.env_state)(
                jax.random.fold_in(learner.key, step)
            )
        state = learner.replace(env_state=env_state)
    else:
        init = None if init_from is None else load_policy(init_from)
        if init is not None:  # check the fit (shapes only) before anything is written
            jax.eval_shape(lambda s: warm_start(s, init, opt), abstract)
        write_config(run_dir, full_config)
        state = jax.jit(init_fn, out_shardings=shardings)(key)
        if init is not None:
            state = jax.jit(
                lambda s: warm_start(s, init, opt), out_shardings=shardings, donate_argnums=0
            )(state)
            print(f"init: params and normaliser of {init_from} (iteration {init.step})", flush=True)

    step_fn = jax.jit(
        make_train_step(cfg, train_env, nets, opt, mesh=mesh),
        in_shardings=(shardings,),
        out_shardings=(shardings, replicated),
        donate_argnums=0,
    )
    eval_fn = None
    if cfg.eval_interval > 0:
        eval_wrapped = wrap_for_training(eval_env or env, num_envs=cfg.num_eval_envs)
        eval_fn = jax.jit(
            make_evaluator(eval_wrapped, nets, (eval_env or env).episode_length, mesh=mesh),
            out_shardings=replicated,
        )

    iteration = int(state.iteration)
    logger = _Logger(
        run_dir, cfg.num_iterations * cfg.batch_size, iteration * cfg.batch_size, progress
    )
    history: list[dict[str, float]] = []
    last_saved = ckpt.latest_step()
    t_start = time.time()
    try:
        while iteration < cfg.num_iterations:
            t0 = time.perf_counter()
            state, metrics_dev = step_fn(state)
            metrics = {k: float(v) for k, v in jax.device_get(metrics_dev).items()}
            dt = time.perf_counter() - t0
            iteration += 1
            if metrics.pop("train/nonfinite") > 0:
                where = (
                    f"the last good checkpoint is iteration {last_saved} in {ckpt.directory}"
                    if last_saved is not None
                    else "no checkpoint was written before it"
                )
                raise NonFiniteError(
                    f"PPO loss or params became NaN/inf at iteration {iteration} "
                    f"(env step {iteration * cfg.batch_size}); stopping, {where}. "
                    f"loss={metrics.get('train/loss')}, reward_mean={metrics.get('train/reward_mean')}"
                )
            if metrics["train/episodes"] == 0:  # no episode ended in this rollout
                del metrics["train/episode_return"], metrics["train/episode_length"]
            env_steps = iteration * cfg.batch_size
            metrics["train/iteration_time_s"] = dt
            metrics["train/env_steps_per_s"] = cfg.batch_size / dt
            out_of_time = deadline is not None and time.time() >= deadline
            last = iteration == cfg.num_iterations or out_of_time
            if eval_fn is not None and (iteration % cfg.eval_interval == 0 or last):
                key_eval = jax.random.fold_in(jax.random.PRNGKey(cfg.seed + 1), iteration)
                eval_metrics = eval_fn(state.params, state.normalizer, key_eval)
                metrics.update({k: float(v) for k, v in jax.device_get(eval_metrics).items()})
            # Checkpoint before the callbacks: a callback that stops the run keeps this iteration.
            if (cfg.checkpoint_interval and iteration % cfg.checkpoint_interval == 0) or last:
                ckpt.save(
                    iteration,
                    state.replace(env_state=None),
                    env=state.env_state,
                    params=state.params,
                    normalizer=state.normalizer,
                    meta={
                        "iteration": iteration,
                        "env_steps": env_steps,
                        "wall_time_s": time.time() - t_start,
                        "jax_version": jax.__version__,
                    },
                )
                last_saved = iteration
            if iteration % cfg.log_interval == 0 or last or "eval/episode_return" in metrics:
                history.append({"iteration": iteration, "env_steps": env_steps, **metrics})
                logger.log(iteration, env_steps, metrics)
                for cb in callbacks:
                    cb(iteration, env_steps, metrics)
            if out_of_time:
                break
    finally:
        logger.close()
        ckpt.close()
    return TrainResult(state=state, nets=nets, history=history, run_dir=run_dir)
