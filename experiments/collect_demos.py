"""Collect scripted-expert demonstrations for one skill scene, in ACT's episode layout.

    python experiments/collect_demos.py --task tabletop_grasp --episodes 50 --split id
    python experiments/collect_demos.py --task door_open --episodes 30 --split ood --controller decoupled

Each episode: a scene variant (seeded: `--seed + i`), its scripted expert teleoperating through
`wbc.teleop.ScriptedSource` -> `Command` -> the low-level controller -> C MuJoCo at 50 Hz control;
head and wrist RGB rendered at `--record-hz` (frames, actions and proprioception are recorded at
that rate). Episodes go to `<out>/episode_{i}.hdf5` through `skills.data.write_episode` (atomic),
with the success flag of the scene's detector; `--only-success` drops failed ones. Prints a
summary (episodes, expert success rate, frames, disk size; JSON as the last line, also written to
`<out>/summary.json`) and writes `<out>/contact_sheet.png` (head | wrist frames of a few episodes).

Controllers (`--controller --checkpoint --arm-residual-gain`, `experiments.cli.ControllerArgs`):
`wbc` (the default: `wbc.controller.WholeBodyPolicyController` on the shipped whole-body policy,
as the paper collects; its legs, and so the trunk's height and pitch, come from the policy, and
its arm from the policy's IK arm prior with the learned residual scaled by `--arm-residual-gain`,
default `wbc.controller.DEMO_ARM_RESIDUAL_GAIN`: the residual makes the hand sway),
`decoupled` (`wbc.controller.DecoupledController`: arm by DLS IK, legs standing; the baseline,
and fast), or `module:Class` for any other `LowLevelController` (`reset(model, data)`,
`__call__(data, command) -> ctrl`). The expert's success rate depends on the controller:
docs/BENCHMARKS.md has both, per task and split.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported (headless)

import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Annotated, Literal  # noqa: E402

if not __package__:  # `python experiments/collect_demos.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from envs.render import CameraConfig, CameraRenderer  # noqa: E402
from envs.scenes import SCENES, make_scene  # noqa: E402
from experiments.cli import ControllerArgs, Flat, parse  # noqa: E402
from skills.data.episodes import EpisodeData, read_episode, write_episode  # noqa: E402
from skills.eval.media import contact_sheet as frames_sheet  # noqa: E402
from wbc.teleop.experts.config import expert_config_for  # noqa: E402
from wbc.teleop.experts.registry import make_expert  # noqa: E402
from wbc.teleop.rollout import RolloutConfig, run_episode  # noqa: E402


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    """One collection run.

    Attributes:
      task: scene name (one of envs.scenes.SCENES).
      episodes: how many episodes to run.
      split: "id" or "ood".
      seed: seed of episode 0 (episode i uses seed + i).
      out: output folder (default data/demos/<task>_<split>).
      image_size: square camera images [px].
      record_hz: recording and camera rate (divides the 50 Hz control rate).
      only_success: do not write failed episodes.
      sheet_episodes: episodes shown in the contact sheet.
      progress: show a progress bar.
      max_minutes: start no episode after this many minutes (None: run all `episodes`); the
        summary's `episodes_run` counts the episodes started, so parallel workers on a machine
        with a time limit each end with a complete summary.
      pause_before_close: [s] the pick experts hold the hand still on the object this long
        before closing (`ExpertConfig.pause_before_close`; 0: the close follows the approach).
      control: the low-level controller; its arm residual gain defaults to
        `DEMO_ARM_RESIDUAL_GAIN` (the IK arm alone, under the policy's legs).
    """

    task: str = "tabletop_grasp"
    episodes: int = 50
    split: Literal["id", "ood"] = "id"
    seed: int = 0
    out: Path | None = None
    image_size: int = 224
    record_hz: float = 25.0
    only_success: bool = False
    sheet_episodes: int = 4
    progress: bool = True
    max_minutes: float | None = None
    pause_before_close: float = 0.0
    control: Annotated[ControllerArgs, Flat] = ControllerArgs()

    def __post_init__(self):
        if self.task not in SCENES:
            raise ValueError(f"unknown task {self.task!r}; scenes: {', '.join(SCENES)}")
        if self.split not in ("id", "ood"):
            raise ValueError(f"split must be 'id' or 'ood', got {self.split!r}")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if self.max_minutes is not None and self.max_minutes <= 0:
            raise ValueError(f"max_minutes must be > 0, got {self.max_minutes}")
        if self.image_size < 16:
            raise ValueError(f"image_size must be >= 16, got {self.image_size}")

    @property
    def out_dir(self) -> Path:
        return Path(self.out) if self.out else Path("data/demos") / f"{self.task}_{self.split}"

    @classmethod
    def smoke(cls) -> CollectConfig:
        return cls(episodes=2, image_size=32, record_hz=10.0, sheet_episodes=2)


def contact_sheet(paths: list[Path], frames_per_episode: int = 6) -> np.ndarray:
    """(H, W, 3) grid: one row per episode, `frames_per_episode` head|wrist pairs across time."""
    rows = []
    for p in paths:
        ep = read_episode(p)
        rows.append(({c: ep.images[c] for c in ep.cameras}, ep.success))
    return frames_sheet(rows, frames_per_episode)


def collect(cfg: CollectConfig) -> dict:
    """Run the collection; returns the summary dict."""
    import imageio.v3 as iio
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    scene = make_scene(cfg.task)
    gain = cfg.control.gain(demo=True)
    controller = cfg.control.make(demo=True)
    expert_cfg = dataclasses.replace(  # commands in the controller's frame
        expert_config_for(controller), pause_before_close=cfg.pause_before_close
    )
    out = cfg.out_dir
    out.mkdir(parents=True, exist_ok=True)
    rollout_cfg = RolloutConfig(record_hz=cfg.record_hz)
    cam_cfg = CameraConfig(width=cfg.image_size, height=cfg.image_size, rate_hz=cfg.record_hz)
    written: list[Path] = []
    n_success, n_frames, retries = 0, 0, 0
    t0 = time.perf_counter()
    deadline = None if cfg.max_minutes is None else t0 + 60.0 * cfg.max_minutes
    n_run = 0
    columns = (TextColumn(f"{cfg.task} {cfg.split}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("success {task.fields[rate]}"), TimeRemainingColumn())  # fmt: skip
    with Progress(*columns, disable=not cfg.progress) as bar:
        job = bar.add_task("collect", total=cfg.episodes, rate="-")
        for i in range(cfg.episodes):
            if deadline is not None and time.perf_counter() >= deadline:
                break
            n_run = i + 1
            seed = cfg.seed + i
            variant = scene.sample(seed, cfg.split)
            model, data = scene.build(variant)
            expert = make_expert(scene, variant, expert_cfg, seed=seed, controller=controller)
            with CameraRenderer(model, cam_cfg) as renderer:
                r = run_episode(
                    scene, variant, model, data, controller, expert, renderer, rollout_cfg
                )
            n_success += int(r.success)
            retries += r.retries
            if r.success or not cfg.only_success:
                ep = EpisodeData(
                    qpos=r.qpos,
                    qvel=r.qvel,
                    images=r.images,
                    action=r.command,
                    command=r.command,
                    task_texts=scene.task_texts(variant),
                    task=cfg.task,
                    split=cfg.split,
                    seed=seed,
                    success=r.success,
                    fps=cfg.record_hz,
                )
                path = out / f"episode_{len(written)}.hdf5"
                write_episode(path, ep)
                written.append(path)
                n_frames += r.length
            bar.update(job, advance=1, rate=f"{n_success}/{i + 1}")
    sheet_path = None
    if written:
        sheet_path = out / "contact_sheet.png"
        iio.imwrite(sheet_path, contact_sheet(written[: cfg.sheet_episodes]))
    summary = {
        "task": cfg.task,
        "split": cfg.split,
        "controller": cfg.control.controller,
        "arm_residual_gain": gain,
        "pause_before_close": cfg.pause_before_close,
        "episodes_run": n_run,
        "episodes_written": len(written),
        "expert_success_rate": round(n_success / max(n_run, 1), 3),
        "expert_successes": n_success,
        "retries": retries,
        "frames": n_frames,
        "record_hz": cfg.record_hz,
        "image_size": cfg.image_size,
        "disk_mb": round(sum(p.stat().st_size for p in written) / 2**20, 2),
        "wall_s": round(time.perf_counter() - t0, 1),
        "out": str(out),
        "contact_sheet": str(sheet_path) if sheet_path else None,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def main(argv: list[str] | None = None) -> dict:
    cfg = parse(CollectConfig, argv, description=__doc__)
    summary = collect(cfg)
    print(f"episodes {summary['episodes_written']}/{summary['episodes_run']}  "
          f"expert success {summary['expert_success_rate']:.0%}  frames {summary['frames']}  "
          f"disk {summary['disk_mb']} MB  ({summary['wall_s']} s)  -> {summary['out']}")  # fmt: skip
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
