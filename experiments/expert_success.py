"""Success rates of the scripted experts through a low-level controller (no cameras, fast).

    python experiments/expert_success.py --tasks tabletop_grasp ground_grasp --episodes 10
    python experiments/expert_success.py --controller wbc --tasks ground_grasp --splits id

For each task and split (I.D., O.O.D.), seeds 0..N-1: sample a scene variant, build it, and run
one episode of the task's scripted expert through the controller (50 Hz control, C MuJoCo) as
`experiments/collect_demos.py` does, but without rendering or writing. Prints one JSON line per
task/split and writes `expert_success.json` into `--out` (default: $OUT or the current folder).
Controller flags (`--controller --checkpoint --arm-residual-gain`): `experiments.cli.ControllerArgs`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Annotated, Literal

if not __package__:  # `python experiments/expert_success.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from envs.scenes import SCENES, make_scene
from experiments.cli import ControllerArgs, Flat, parse
from skills.eval.closes import CloseRecorder, close_timing
from wbc.teleop.experts.config import expert_config_for
from wbc.teleop.experts.registry import make_expert
from wbc.teleop.rollout import RolloutConfig, run_episode


@dataclasses.dataclass(frozen=True)
class ExpertSuccessConfig:
    """One sweep of the scripted experts.

    Attributes:
      tasks: scene names (`envs.scenes.SCENES`).
      splits: variant splits to run.
      episodes: episodes per task and split (seeds seed..seed+N-1).
      seed: the first seed (e.g. 100000: the skills' evaluation seeds).
      out: folder of `expert_success.json` (None: $OUT, else the current folder).
      pause_before_close: [s] the pick experts' still hand before the close
        (`ExpertConfig.pause_before_close`).
      control: the low-level controller (`--controller --checkpoint --arm-residual-gain`).
    """

    tasks: tuple[str, ...] = tuple(SCENES)
    splits: tuple[Literal["id", "ood"], ...] = ("id", "ood")
    episodes: int = 10
    seed: int = 0
    out: Path | None = None
    pause_before_close: float = 0.0
    control: Annotated[ControllerArgs, Flat] = ControllerArgs(controller="decoupled")

    def __post_init__(self):
        unknown = [t for t in self.tasks if t not in SCENES]
        if unknown or not self.tasks:
            raise ValueError(f"unknown tasks {unknown}; scenes: {', '.join(SCENES)}")
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")

    @property
    def out_dir(self) -> Path:
        return self.out or Path(os.environ.get("OUT", "."))


class CloseWatch:
    """The expert as an operator whose commands also feed a `CloseRecorder` (the hand's offset
    from the pick's target at the first close, as `skills.eval.rollout` records it for a
    learned skill, so the two compare)."""

    def __init__(self, expert, closes: CloseRecorder):
        self.expert, self.closes = expert, closes

    def reset(self, model, data):
        return self.expert.reset(model, data)

    def command(self, t, model, data):
        cmd = self.expert.command(t, model, data)
        self.closes.update(cmd.gripper, model, data, t)
        return cmd

    @property
    def finished(self) -> bool:
        return self.expert.finished

    @property
    def retries(self) -> int:
        return int(getattr(self.expert, "retries", 0))


def _median_xy(offsets: list[tuple[float, float]]) -> float | None:
    return round(float(np.median([o[0] for o in offsets])), 4) if offsets else None


def success_rates(
    task: str,
    split: str,
    episodes: int,
    control: ControllerArgs,
    first_seed: int = 0,
    pause_before_close: float = 0.0,
) -> dict:
    scene = make_scene(task)
    gain = control.gain(demo=True)
    controller = control.make(demo=True)
    expert_cfg = dataclasses.replace(  # commands in the controller's frame
        expert_config_for(controller), pause_before_close=pause_before_close
    )
    ok = retries = diverged = 0
    fails = []
    timeouts, failed_checks, pushed, cut_in = Counter(), Counter(), Counter(), Counter()
    t0 = time.perf_counter()
    offsets: dict[bool, list[tuple[float, float]]] = {True: [], False: []}
    timings: dict[bool, Counter] = {True: Counter(), False: Counter()}
    for seed in range(first_seed, first_seed + episodes):
        variant = scene.sample(seed, split)
        model, data = scene.build(variant)
        expert = make_expert(scene, variant, expert_cfg, seed=seed, controller=controller)
        closes = CloseRecorder(model, variant)
        watch = CloseWatch(expert, closes)
        r = run_episode(scene, variant, model, data, controller, watch, None, RolloutConfig())
        if closes.offset is not None:
            offsets[bool(r.success)].append(closes.offset)
            timings[bool(r.success)][
                close_timing(closes.offset, closes.nearest_before, closes.nearest_after)
            ] += 1
        ok += int(r.success)
        retries += r.retries
        diverged += int(r.diverged)
        for _, phase, outcome in expert.events:
            if outcome == "timeout":
                timeouts[phase] += 1
            elif outcome == "check_failed":
                failed_checks[phase] += 1
            elif outcome == "pushed":
                pushed[phase] += 1
        if not r.success:
            fails.append(seed)
            cut_in[expert.phase] += 1
    return {
        "task": task,
        "split": split,
        "controller": control.controller,
        "arm_residual_gain": gain,
        "pause_before_close": pause_before_close,
        "success": ok,
        "episodes": episodes,
        "retries": retries,
        "diverged": diverged,
        "failed_seeds": fails,
        # Where attempts went wrong, summed over the episodes: phases that ended on their
        # timeout, not at their target; checks that failed (each one a retry, or the last
        # attempt); approaches given up because the hand pushed the object (each one a retry);
        # and the phase each failed episode was in when it ended ("done": the script ran out,
        # retries spent).
        "phase_timeouts": dict(timeouts),
        "failed_checks": dict(failed_checks),
        "pushed": dict(pushed),
        "failed_in_phase": dict(cut_in),
        # A pick's hand, horizontally from the target at the first close (median, m).
        "close_offset_xy_m": {
            "success": _median_xy(offsets[True]),
            "failure": _median_xy(offsets[False]),
        },  # fmt: skip
        # The hand's approach around that close (`skills.eval.closes.close_timing`).
        "close_timing": {"success": dict(timings[True]), "failure": dict(timings[False])},
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def main(argv: list[str] | None = None) -> list[dict]:
    cfg = parse(ExpertSuccessConfig, argv, description=__doc__)
    rows = []
    for task in cfg.tasks:
        for split in cfg.splits:
            row = success_rates(
                task, split, cfg.episodes, cfg.control, cfg.seed, cfg.pause_before_close
            )
            rows.append(row)
            print(json.dumps(row), flush=True)
    cfg.out_dir.mkdir(parents=True, exist_ok=True)
    (cfg.out_dir / "expert_success.json").write_text(json.dumps(rows, indent=2) + "\n")
    return rows


if __name__ == "__main__":
    main()
