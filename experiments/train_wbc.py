"""Train the whole-body controller (the project's main job).

    python experiments/train_wbc.py                   # "default": full schedule on a GPU, a CPU run that finishes otherwise
    python experiments/train_wbc.py --preset smoke    # CPU, < 3 min: checkpoint, metrics, plots, video
    python experiments/train_wbc.py --preset full     # the long GPU schedule
    python experiments/train_wbc.py --resume runs/wbc/<run>   # continue a killed run (same config)
    python experiments/train_wbc.py --preset full --init-from checkpoints/wbc --reward ee_still=-20
        # a new run that starts from a trained policy (fine-tuning with other rewards / commands)

Outputs go to `runs/wbc/<timestamp>-<name>/`: config.json, metrics.jsonl, tb/ (tensorboard),
checkpoints/ (orbax), plots/*.png, rollout.mp4. Evaluate with `experiments/eval_wbc.py RUN_DIR`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Literal, TypeVar

os.environ.setdefault("MUJOCO_GL", "egl")

import jax  # noqa: E402
import tyro  # noqa: E402

from wbc import report  # noqa: E402
from wbc.networks import NetworkConfig  # noqa: E402
from wbc.ppo.config import PPOConfig, config_from_dict  # noqa: E402
from wbc.ppo.loop import train  # noqa: E402
from wbc.ppo.train import make_policy  # noqa: E402
from wbc.task import (  # noqa: E402
    Mode,
    TaskConfig,
    WholeBodyEnv,
    make_randomization_fn,
)

Preset = Literal["default", "smoke", "cpu", "full"]


@dataclasses.dataclass(frozen=True)
class TrainWBCConfig:
    """One WBC training run."""

    name: str = "wbc"
    task: TaskConfig = TaskConfig()
    ppo: PPOConfig = PPOConfig()
    run_root: str = "runs/wbc"
    # Wall-clock budget from the start (build + compile included); then checkpoint and stop.
    max_minutes: float | None = None
    video: bool = True
    video_seconds: float = 6.0
    # A run directory (or a shipped folder such as checkpoints/wbc) whose policy (params and
    # normaliser) starts this run; None: fresh networks.
    init_from: str | None = None


def full() -> TrainWBCConfig:
    """The GPU schedule: 8192 envs x 24 steps, 5 epochs x 8 minibatches, adaptive LR (rsl_rl-like)."""
    return TrainWBCConfig(
        name="full",
        ppo=PPOConfig(
            num_envs=8192,
            unroll_length=24,
            # 8 minibatches of 24 k transitions (rsl_rl's size at 4096 envs) rather than 4 of 49 k:
            # twice the gradient steps per sample; 4 x 5 learned the twist too slowly.
            num_minibatches=8,
            num_updates_per_batch=5,
            entropy_coef=0.005,  # at 0.01 the action std grew 0.50 -> 0.61 over the first run
            total_env_steps=400_000_000,
            eval_interval=50,
            num_eval_envs=256,
            checkpoint_interval=25,
            network=NetworkConfig(init_std=0.5),
        ),
    )


def cpu() -> TrainWBCConfig:
    """What a CPU-only machine can finish in ~15 min: few envs, short schedule.

    64 envs, not more: jax 0.10.2's CPU runtime deadlocks executing the MJX env vmapped over
    >= 128 envs on the 2-core machines (see `wbc.evaluate.CPU_CHUNK`).
    """
    return TrainWBCConfig(
        name="cpu",
        ppo=PPOConfig(
            num_envs=64,
            unroll_length=24,
            num_minibatches=4,
            num_updates_per_batch=4,
            total_env_steps=64 * 24 * 100,
            eval_interval=50,
            num_eval_envs=16,
            checkpoint_interval=25,
            network=NetworkConfig(actor_hidden=(256, 128), critic_hidden=(256, 128)),
        ),
    )


def smoke() -> TrainWBCConfig:
    """Seconds of training on CPU: exercises every output of a run."""
    return TrainWBCConfig(
        name="smoke",
        task=TaskConfig().smoke(),
        ppo=dataclasses.replace(
            PPOConfig().smoke(),
            num_envs=16,
            unroll_length=8,
            num_minibatches=2,
            num_updates_per_batch=2,
            total_env_steps=16 * 8 * 4,
            eval_interval=4,
            num_eval_envs=4,
            checkpoint_interval=2,
        ),
        video_seconds=1.0,
    )


def get_config(preset: Preset = "default") -> TrainWBCConfig:
    if preset == "default":
        preset = "full" if jax.default_backend() == "gpu" else "cpu"
    return {"smoke": smoke, "cpu": cpu, "full": full}[preset]()


def run(cfg: TrainWBCConfig, *, resume: str | None = None, progress: bool = True) -> Path:
    """Train, then write plots and a video. Returns the run directory.

    `cfg.max_minutes` counts from this call (env build and compile included): the iteration
    that passes it is checkpointed and ends the run, then plots and the video are written.
    """
    t0 = time.time()
    deadline = None if cfg.max_minutes is None else t0 + cfg.max_minutes * 60
    if resume:
        run_dir = Path(resume)
        saved = json.loads((run_dir / "config.json").read_text())
        cfg = dataclasses.replace(
            cfg,
            task=config_from_dict(TaskConfig, saved["run"]["task"]),
            ppo=PPOConfig.from_dict(saved["ppo"]),
            name=saved["run"].get("name", cfg.name),
            init_from=saved.get("init_from"),
        )
    else:
        run_dir = Path(cfg.run_root) / f"{time.strftime('%Y%m%d-%H%M%S')}-{cfg.name}"
    env = WholeBodyEnv(cfg.task)
    if env.action_size == 0:
        raise ValueError(
            f"mode {cfg.task.mode!r} has no learned part (arm by IK, legs standing): nothing to train"
        )
    callbacks = []
    if not progress:

        def print_line(it, steps, m):
            if it % 10 == 0 or it == 1:
                keys = (
                    "train/env_steps_per_s",
                    "train/reward_mean",
                    "track/ee_pos_err",
                    "track/vx_err",
                    "eval/episode_return",
                )
                vals = "  ".join(f"{k.split('/')[-1]}={m[k]:.4g}" for k in keys if k in m)
                print(
                    f"it {it:5d}  steps {steps:.3e}  {vals}  t={time.time() - t0:.0f}s", flush=True
                )

        callbacks.append(print_line)
    run_config = {"task": dataclasses.asdict(cfg.task), "name": cfg.name}
    print(
        f"run dir: {run_dir}  devices: {jax.devices()}  obs {env.observation_spec}  actions {env.action_size}"
    )
    result = train(
        cfg.ppo,
        env,
        run_dir=run_dir,
        resume=resume is not None,
        progress=progress,
        callbacks=callbacks,
        randomization_fn=make_randomization_fn(env),
        run_config=run_config,
        deadline=deadline,
        init_from=cfg.init_from,
    )
    done = int(result.state.iteration)
    if done < cfg.ppo.num_iterations:
        print(f"stopped: time budget of {cfg.max_minutes} min reached at iteration {done}")
    policy = make_policy(result.state.params, result.state.normalizer, result.nets)
    summary = {"train_wall_s": time.time() - t0, "run_dir": str(run_dir)}
    plots = report.plot_run(run_dir)
    summary["plots"] = [str(p) for p in plots]
    if cfg.video:
        try:
            summary["video"] = str(
                report.render_rollout(
                    env, policy, run_dir / "rollout.mp4", seconds=cfg.video_seconds
                )
            )
        except RuntimeError as e:  # no GL on this machine: say so, keep the run
            summary["video_error"] = str(e)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    return run_dir


T = TypeVar("T")


@dataclasses.dataclass(frozen=True)
class Args:
    """Command line of train_wbc."""

    preset: Preset = "default"
    resume: str | None = None  # a run directory to continue
    init_from: str | None = None  # a run (or checkpoints/wbc) whose policy starts a new run
    mode: Mode | None = None  # whole_body | decoupled (arm_only has nothing to learn)
    num_envs: int | None = None
    total_env_steps: int | None = None
    max_minutes: float | None = None
    seed: int | None = None
    eval_interval: int | None = None  # 0: no periodic evaluation (saves its compile)
    name: str | None = None
    reward: tuple[str, ...] = ()  # RewardScales overrides NAME=VALUE, e.g. tracking_ee_pos_fine=2
    command: tuple[str, ...] = ()  # CommandConfig number overrides NAME=VALUE, e.g. top_down_prob=1
    randomization: tuple[str, ...] = ()  # RandomizationConfig overrides, e.g. ee_force_max=20
    video: bool = True
    progress: bool = True


def override_scalars(config: T, items: tuple[str, ...], flag: str) -> T:
    """`config` (a frozen dataclass) with each "NAME=VALUE" of `items` applied to its number fields.

    Unknown names, non-number fields and bad values raise a ValueError that names `flag`.
    """
    known = {
        f.name
        for f in dataclasses.fields(config)
        if isinstance(getattr(config, f.name), (int, float))
        and not isinstance(getattr(config, f.name), bool)
    }
    over = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or name not in known:
            raise ValueError(
                f"{flag} {item!r}: expected NAME=VALUE with NAME one of {sorted(known)}"
            )
        try:
            over[name] = float(value)
        except ValueError:
            raise ValueError(f"{flag} {item!r}: {value!r} is not a number") from None
    return dataclasses.replace(config, **over)


def main(args: Args) -> Path:
    cfg = get_config(args.preset)
    ppo_over = {
        k: v
        for k, v in (
            ("num_envs", args.num_envs),
            ("total_env_steps", args.total_env_steps),
            ("seed", args.seed),
            ("eval_interval", args.eval_interval),
        )
        if v is not None
    }
    if ppo_over:
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **ppo_over))
    if args.mode is not None:
        cfg = dataclasses.replace(
            cfg, task=dataclasses.replace(cfg.task, mode=args.mode), name=f"{cfg.name}-{args.mode}"
        )
    # --reward / --command / --randomization NAME=VALUE: numbers of the TaskConfig field so named.
    for field in ("reward", "command", "randomization"):
        items = getattr(args, field)
        if items:
            section = override_scalars(getattr(cfg.task, field), items, f"--{field}")
            cfg = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, **{field: section}))
    if args.name:
        cfg = dataclasses.replace(cfg, name=args.name)
    if args.init_from is not None and args.resume is not None:
        raise ValueError("--init-from starts a new run; --resume continues one: pass only one")
    cfg = dataclasses.replace(
        cfg, max_minutes=args.max_minutes, video=args.video, init_from=args.init_from
    )
    return run(cfg, resume=args.resume, progress=args.progress)


if __name__ == "__main__":
    main(tyro.cli(Args))
