"""Train the whole-body controller (the project's main job).

    python experiments/train_wbc.py                   # "default": full schedule on a GPU, a CPU run that finishes otherwise
    python experiments/train_wbc.py --preset smoke    # CPU, < 3 min: checkpoint, metrics, plots, video
    python experiments/train_wbc.py --preset full     # the long GPU schedule
    python experiments/train_wbc.py --resume runs/wbc/<run>   # continue a killed run (same config)
    python experiments/train_wbc.py --preset full --init-from checkpoints/wbc --task.reward.ee-still -20
        # a new run that starts from a trained policy (fine-tuning with other rewards / commands)
    python experiments/train_wbc.py --preset smoke --task.mode decoupled --ppo.num-envs 32

`--preset` picks the defaults (`get_config`); every field of `TrainWBCConfig` is then a flag of
its own, nested configs with their prefix: `--ppo.total-env-steps`, `--task.command.top-down-prob`,
`--task.randomization.ee-force-max`, ... (`--help` lists them with the preset's values). A run in
another `--task.mode` than the preset's is named after it (`<name>-<mode>`) unless `--name` is given.

Outputs go to `runs/wbc/<timestamp>-<name>/`: config.json, metrics.jsonl, tb/ (tensorboard),
checkpoints/ (orbax), plots/*.png, rollout.mp4. Evaluate with `experiments/eval_wbc.py RUN_DIR`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Annotated, Literal

os.environ.setdefault("MUJOCO_GL", "egl")
if not __package__:  # `python experiments/train_wbc.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402

from experiments.cli import Flat, parse_with_preset  # noqa: E402
from wbc import report  # noqa: E402
from wbc.networks import NetworkConfig  # noqa: E402
from wbc.policy import make_policy  # noqa: E402
from wbc.ppo.config import PPOConfig, config_from_dict  # noqa: E402
from wbc.ppo.loop import train  # noqa: E402
from wbc.task.config import TaskConfig  # noqa: E402
from wbc.task.env import WholeBodyEnv, make_randomization_fn  # noqa: E402

Preset = Literal["default", "smoke", "cpu", "full"]


@dataclasses.dataclass(frozen=True)
class TrainWBCConfig:
    """One WBC training run.

    Attributes:
      name: run name (the run folder's suffix).
      task: the training task.
      ppo: the trainer (sizes, schedule, networks).
      run_root: parent of run folders.
      max_minutes: wall-clock budget from the start (build and compile included); then
        checkpoint and stop. None: no budget.
      video: render a rollout video at the end.
      video_seconds: length of that video [s].
      init_from: a run directory (or a shipped folder such as checkpoints/wbc) whose policy
        (params and normaliser) starts this run; None: fresh networks.
    """

    name: str = "wbc"
    task: TaskConfig = TaskConfig()
    ppo: PPOConfig = PPOConfig()
    run_root: str = "runs/wbc"
    max_minutes: float | None = None
    video: bool = True
    video_seconds: float = 6.0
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
            entropy_coef=0.005,  # at 0.01 the action std grows instead of settling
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


@dataclasses.dataclass(frozen=True)
class Args:
    """Command line of train_wbc: a preset's run config, any of its fields overridden by a flag.

    Attributes:
      preset: the defaults ("default": "full" on a GPU, "cpu" otherwise); read first.
      resume: a run directory to continue (its saved task and PPO configs are used).
      progress: rich progress bar (off: a log line every 10 iterations).
      run: the run config (flags without a prefix: `--name`, `--ppo.*`, `--task.*`, ...).
    """

    preset: Preset = "default"
    resume: str | None = None
    progress: bool = True
    run: Annotated[TrainWBCConfig, Flat] = TrainWBCConfig()

    def __post_init__(self):
        if self.run.init_from is not None and self.resume is not None:
            raise ValueError("--init-from starts a new run; --resume continues one: pass only one")


PRESETS = {p: (lambda p=p: Args(run=get_config(p))) for p in ("default", "smoke", "cpu", "full")}


def parse_args(argv: list[str] | None = None) -> Args:
    return parse_with_preset(Args, PRESETS, argv, description=__doc__)


def run_config(args: Args) -> TrainWBCConfig:
    """The run's config: `args.run`, named after its mode where only the mode left the preset's."""
    cfg, base = args.run, get_config(args.preset)
    if cfg.task.mode != base.task.mode and cfg.name == base.name:
        cfg = dataclasses.replace(cfg, name=f"{cfg.name}-{cfg.task.mode}")
    return cfg


def main(args: Args) -> Path:
    return run(run_config(args), resume=args.resume, progress=args.progress)


if __name__ == "__main__":
    main(parse_args())
