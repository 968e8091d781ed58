"""Teleoperation modes (paper Table A6): scripted demonstrations through whole-body, decoupled and
arm-only control on targets at three heights, success and completion time.

    python experiments/teleop_modes.py --preset cpu --results docs/results/teleop_modes.json
    python experiments/teleop_modes.py --preset gpu      # more episodes, both splits (any CPU)
    python experiments/teleop_modes.py --preset smoke    # the test's tiny run

Modes: `whole_body` is the shipped WBC (`--checkpoint`) at the demonstrations' arm residual gain
(`wbc.controller.DEMO_ARM_RESIDUAL_GAIN`); `decoupled` is the paper's baseline,
`wbc.body_pose.BodyPoseController`, whose operator sets the trunk's height and pitch for the
target first and then runs the arm script (`wbc.teleop.experts.body_pose`); `arm_only` is
`wbc.controller.DecoupledController` (legs standing, IK arm). Targets: ground_grasp (floor),
tabletop_grasp (table, 0.38-0.45 m I.D.) and shelf_rearrange (shelf levels 0.75 / 1.0 m I.D.).
Every mode runs the same seeds (0..N-1), so the cells are paired.

Writes `teleop_modes.json` (per-episode records and per-cell summaries with Wilson intervals,
`skills.eval.teleop_modes`) into `--out` (default runs/teleop_modes/<preset>), and to `--results`
when given; `notebooks/teleop_modes.ipynb` reads `docs/results/teleop_modes.json`. Expected
(`cpu`, 2026-12-18): see docs/notes/teleop-modes.md.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Literal

if not __package__:  # `python experiments/teleop_modes.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from envs.scenes import make_scene
from experiments.cli import (
    DEFAULT_WBC_CHECKPOINT,
    REPO_ROOT,
    ControllerArgs,
    parse_with_preset,
    short_commit,
)
from skills.eval.teleop_modes import MODES, TARGETS, ModeEpisode, write_modes_results
from wbc.teleop.experts.body_pose import BodyPoseOperator, target_height
from wbc.teleop.experts.config import expert_config_for
from wbc.teleop.experts.registry import make_expert
from wbc.teleop.rollout import RolloutConfig, run_episode

# The controller behind each mode (`wbc.controller.make_controller` names).
MODE_CONTROLLERS = {"whole_body": "wbc", "decoupled": "body_pose", "arm_only": "decoupled"}


@dataclasses.dataclass(frozen=True)
class TeleopModesConfig:
    """One Table A6 sweep.

    Attributes:
      preset: "smoke" (the test), "cpu" (2 shared cores, ~30 min) or "gpu" (more episodes and
        both splits; it runs on CPUs too, the name is the other experiments').
      modes: teleop modes to run (`skills.eval.teleop_modes.MODES`).
      tasks: target scenes (`skills.eval.teleop_modes.TARGETS`: ground, table, shelf).
      splits: variant splits.
      episodes: episodes per mode, task and split (seeds `seed`..`seed` + N - 1, shared by modes).
      seed: first seed.
      max_seconds: episode time limit (None: the scene's).
      checkpoint: the WBC of the whole-body mode.
      out: folder of `teleop_modes.json` (None: runs/teleop_modes/<preset>).
      results: also write the JSON here (e.g. docs/results/teleop_modes.json).
    """

    preset: str = "cpu"
    modes: tuple[str, ...] = MODES
    tasks: tuple[str, ...] = tuple(TARGETS)
    splits: tuple[Literal["id", "ood"], ...] = ("id",)
    episodes: int = 20
    seed: int = 0
    max_seconds: float | None = None
    checkpoint: Path = DEFAULT_WBC_CHECKPOINT
    out: Path | None = None
    results: Path | None = None

    def __post_init__(self):
        bad = [m for m in self.modes if m not in MODES]
        if bad or not self.modes:
            raise ValueError(f"--modes: unknown {bad}; modes: {', '.join(MODES)}")
        bad = [t for t in self.tasks if t not in TARGETS]
        if bad or not self.tasks:
            raise ValueError(f"--tasks: unknown {bad}; target scenes: {', '.join(TARGETS)}")
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")
        if self.max_seconds is not None and self.max_seconds <= 0:
            raise ValueError(f"--max-seconds must be > 0, got {self.max_seconds}")

    @property
    def out_dir(self) -> Path:
        return self.out or REPO_ROOT / "runs" / "teleop_modes" / self.preset

    def control(self, mode: str) -> ControllerArgs:
        spec = MODE_CONTROLLERS[mode]
        return ControllerArgs(controller=spec, checkpoint=self.checkpoint)


PRESETS = {
    "smoke": lambda: TeleopModesConfig(tasks=("ground_grasp",), episodes=1, max_seconds=1.0),
    "cpu": lambda: TeleopModesConfig(),
    "gpu": lambda: TeleopModesConfig(splits=("id", "ood"), episodes=50),
}


def run_mode_episode(mode: str, controller, task: str, split: str, seed: int,
                     rollout: RolloutConfig) -> ModeEpisode:  # fmt: skip
    """One scripted demonstration of `task` (variant `seed` of `split`) through `controller`."""
    scene = make_scene(task)
    variant = scene.sample(seed, split)
    model, data = scene.build(variant)
    expert = make_expert(scene, variant, expert_config_for(controller), seed=seed,
                         controller=controller)  # fmt: skip
    r = run_episode(scene, variant, model, data, controller, expert, None, rollout)
    body = isinstance(expert, BodyPoseOperator)
    arm_start = expert.arm_start_s if body else 0.0
    return ModeEpisode(
        mode=mode, task=task, split=split, seed=seed, target_height_m=target_height(variant),
        success=r.success,
        # the detector's first hold, for successes (it may hold and then be lost)
        completion_s=(r.first_success_s if r.first_success_s is not None else r.seconds)
        if r.success else None,
        episode_s=r.seconds, body_pose=expert.pose if body else None,
        arm_start_s=float(arm_start) if arm_start is not None else r.seconds,
        retries=r.retries, diverged=r.diverged,
        failed_in_phase="" if r.success else expert.phase,
    )  # fmt: skip


def main(cfg: TeleopModesConfig, log=None) -> list[ModeEpisode]:
    """Run every (mode, task, split) cell; returns the episodes (also written as JSON)."""
    log = log or (lambda *a: print(*a, file=sys.stderr, flush=True))
    rollout = RolloutConfig(max_seconds=cfg.max_seconds)
    episodes: list[ModeEpisode] = []
    t0 = time.perf_counter()
    for mode in cfg.modes:
        controller = cfg.control(mode).make(demo=True)  # one per mode: the WBC compiles once
        for task in cfg.tasks:
            for split in cfg.splits:
                for seed in range(cfg.seed, cfg.seed + cfg.episodes):
                    e = run_mode_episode(mode, controller, task, split, seed, rollout)
                    episodes.append(e)
                    log(f"{mode} {task} {split} seed {seed}: success={e.success} "
                        f"t={e.completion_s} ({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    meta = dict(preset=cfg.preset, commit=short_commit(), date=time.strftime("%Y-%m-%d"),
                episodes_per_cell=cfg.episodes, splits=list(cfg.splits),
                max_seconds=cfg.max_seconds, wall_s=round(time.perf_counter() - t0, 1),
                command="python experiments/teleop_modes.py --preset " + cfg.preset)  # fmt: skip
    for path in (cfg.out_dir / "teleop_modes.json", cfg.results):
        if path is not None:
            log(f"wrote {write_modes_results(path, episodes, **meta)}")
    return episodes


if __name__ == "__main__":
    main(parse_with_preset(TeleopModesConfig, PRESETS, description=__doc__, default_preset="cpu"))
