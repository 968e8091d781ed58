"""The PPO outer loop, plain Python: `train(cfg, env, run_dir=...)` builds the jitted train
step and evaluator, then logs (`metrics.jsonl`, tensorboard, progress bar), evaluates, checkpoints
(orbax), resumes and guards against NaN/inf.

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
import optax
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from envs.base import Env
from envs.wrappers import RandomizationFn, TrainingEnv, wrap_for_training
from wbc.checkpoint import Checkpointer, load_policy, read_config, write_config
from wbc.networks import PPONetworks, make_networks
from wbc.ppo.config import PPOConfig
from wbc.ppo.evaluator import make_evaluator
from wbc.ppo.logger import RunLogger
from wbc.ppo.sharding import make_mesh, train_state_shardings
from wbc.ppo.state import TrainState, init_train_state, make_optimizer, warm_start
from wbc.ppo.train import make_train_step

Callback = Callable[[int, int, dict[str, float]], None]
"""Called after every logged iteration with (iteration, env_steps, metrics)."""


class NonFiniteError(RuntimeError):
    """The loss or the params became NaN/inf; the last good checkpoint is kept."""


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


@dataclasses.dataclass(frozen=True)
class TrainSetup:
    """The pieces a sharded train step is built from.

    Attributes:
      env: the batched training env (`cfg.num_envs` envs, randomised if asked).
      nets: actor and critic for the env's observation spec and action size.
      opt: the gradient transformation (`make_optimizer`).
      init: `init(key) -> TrainState`, pure (jit it with `out_shardings=shardings`).
      abstract: the shapes and dtypes of `init`'s state.
      shardings: NamedShardings of that state on the mesh (`train_state_shardings`).
    """

    env: TrainingEnv
    nets: PPONetworks
    opt: optax.GradientTransformation
    init: Callable[[jax.Array], TrainState]
    abstract: TrainState
    shardings: TrainState


def setup_training(
    cfg: PPOConfig, env: Env, mesh: Mesh, randomization_fn: RandomizationFn | None = None
) -> TrainSetup:
    """Wrap `env` for training and build the networks, optimiser, initialiser and shardings."""
    train_env = wrap_for_training(
        env, num_envs=cfg.num_envs, randomization_fn=randomization_fn, reset_mode=cfg.reset_mode
    )
    nets = make_networks(cfg.network, env.observation_spec, env.action_size)
    opt = make_optimizer(cfg)
    init_fn = functools.partial(init_train_state, cfg, train_env, nets, opt)
    abstract = jax.eval_shape(init_fn, jax.random.PRNGKey(cfg.seed))
    shardings = train_state_shardings(abstract, train_env, mesh)
    return TrainSetup(train_env, nets, opt, init_fn, abstract, shardings)


def _restored_state(ckpt: Checkpointer, step: int, setup: TrainSetup) -> TrainState:
    """The train state of checkpoint `step`, placed on `setup.shardings`."""
    target = jax.tree.map(
        lambda s, sh: jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=sh),
        setup.abstract,
        setup.shardings,
    )
    learner, env_state, _ = ckpt.restore_state(
        step, target.replace(env_state=None), target.env_state
    )
    if env_state is None:  # dropped to move the run between machines: fresh resets
        print(
            f"resume: checkpoint {step} has no env state; the {setup.env.num_envs} envs start "
            "from fresh resets (params, optimiser, normaliser and RNG are restored)",
            flush=True,
        )
        env_state = jax.jit(setup.env.reset, out_shardings=setup.shardings.env_state)(
            jax.random.fold_in(learner.key, step)
        )
    return learner.replace(env_state=env_state)


def _fresh_state(
    setup: TrainSetup,
    key: jax.Array,
    init_from: str | Path | None,
    run_dir: Path,
    full_config: dict[str, Any],
) -> TrainState:
    """A new run's state (warm-started from `init_from`'s policy if given); writes `config.json`
    once the checkpoint is known to fit."""
    opt, shardings = setup.opt, setup.shardings
    init = None if init_from is None else load_policy(init_from)
    if init is not None:  # check the fit (shapes only) before anything is written
        jax.eval_shape(lambda s: warm_start(s, init, opt), setup.abstract)
    write_config(run_dir, full_config)
    state = jax.jit(setup.init, out_shardings=shardings)(key)
    if init is not None:
        state = jax.jit(
            lambda s: warm_start(s, init, opt), out_shardings=shardings, donate_argnums=0
        )(state)
        print(f"init: params and normaliser of {init_from} (iteration {init.step})", flush=True)
    return state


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

    setup = setup_training(cfg, env, mesh, randomization_fn)
    nets, shardings = setup.nets, setup.shardings
    replicated = NamedSharding(mesh, P())
    if resume:
        assert step is not None
        state = _restored_state(ckpt, step, setup)
    else:
        state = _fresh_state(setup, jax.random.PRNGKey(cfg.seed), init_from, run_dir, full_config)

    step_fn = jax.jit(
        make_train_step(cfg, setup.env, nets, setup.opt, mesh=mesh),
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
    logger = RunLogger(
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
