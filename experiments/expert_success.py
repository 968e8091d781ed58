"""Success rates of the scripted experts through a low-level controller (no cameras, fast).

    python experiments/expert_success.py --tasks tabletop_grasp ground_grasp --episodes 10
    python experiments/expert_success.py --controller wbc --checkpoint checkpoints/wbc --tasks ground_grasp

For each task and split (I.D., O.O.D.), seeds 0..N-1: sample a scene variant, build it, and run
one episode of the task's scripted expert through the controller (50 Hz control, C MuJoCo) as
`experiments/collect_demos.py` does, but without rendering or writing. Prints one JSON line per
task/split and writes `expert_success.json` into `--out` (default: $OUT or the current folder).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter
from pathlib import Path

from envs.scenes import SCENES, make_scene
from wbc.controller import demo_arm_residual_gain, make_controller
from wbc.teleop.experts.config import expert_config_for
from wbc.teleop.experts.registry import make_expert
from wbc.teleop.rollout import RolloutConfig, run_episode


def success_rates(
    task: str,
    split: str,
    episodes: int,
    controller_spec: str,
    checkpoint: str,
    arm_residual_gain: float | None = None,
) -> dict:
    scene = make_scene(task)
    gain = demo_arm_residual_gain(controller_spec, arm_residual_gain)
    controller = make_controller(controller_spec, checkpoint, gain)
    expert_cfg = expert_config_for(controller)  # commands in the controller's frame
    ok = retries = diverged = 0
    fails = []
    timeouts, failed_checks, pushed, cut_in = Counter(), Counter(), Counter(), Counter()
    t0 = time.perf_counter()
    for seed in range(episodes):
        variant = scene.sample(seed, split)
        model, data = scene.build(variant)
        expert = make_expert(scene, variant, expert_cfg, seed=seed)
        r = run_episode(scene, variant, model, data, controller, expert, None, RolloutConfig())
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
        "controller": controller_spec,
        "arm_residual_gain": gain,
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
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=list(SCENES), choices=SCENES)
    p.add_argument("--splits", nargs="+", default=["id", "ood"], choices=["id", "ood"])
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--controller", default="decoupled", help="decoupled | wbc | module:Class")
    p.add_argument("--checkpoint", default="checkpoints/wbc")
    p.add_argument(
        "--arm-residual-gain",
        type=float,
        default=None,
        help="scale of the WBC policy's arm residual on its IK prior (1: as trained; default: "
        "the demonstrations' setting, wbc.controller.DEMO_ARM_RESIDUAL_GAIN); --controller wbc "
        "only",
    )
    p.add_argument("--out", default=os.environ.get("OUT", "."))
    a = p.parse_args(argv)
    if a.arm_residual_gain is not None and a.controller != "wbc":
        p.error(f"--arm-residual-gain applies to --controller wbc only, not {a.controller!r}")
    if a.episodes < 1:
        p.error(f"--episodes must be >= 1, got {a.episodes}")
    rows = []
    for task in a.tasks:
        for split in a.splits:
            row = success_rates(
                task, split, a.episodes, a.controller, a.checkpoint, a.arm_residual_gain
            )
            rows.append(row)
            print(json.dumps(row), flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "expert_success.json").write_text(json.dumps(rows, indent=2) + "\n")
    return rows


if __name__ == "__main__":
    main()
