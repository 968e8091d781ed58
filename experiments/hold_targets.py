"""Hold world EE targets through a controller in C MuJoCo, as the grasp experts ask the WBC to.

    python experiments/hold_targets.py checkpoints/wbc --orientation top_down --ee-heights 0.3,0.45,0.6
    python experiments/hold_targets.py runs/wbc/<run> --controller wbc --out /tmp/hold

The grid eval (`experiments/eval_wbc.py`) runs the training model in MJX and holds each EE goal
in the moving command frame. The experts instead hold a *world* target (the object) and
re-express it in the command frame every control step, on the scenes' full model (C MuJoCo,
self-contacts; `--collisions feet --solver fast` gives the training env's model instead). This
script measures that loop: for each reach target of `wbc.evaluate.EvalConfig`'s grid (heights x
distances x yaws, fixed in the world at the start pose), zero twist, gripper open, it reports
the world EE error and sway over the last `--measure-seconds` and the trunk's drift. Writes
`hold.json` into `--out` and prints a one-line summary.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import jax.numpy as jnp
import mujoco
import numpy as np

from envs import robot
from envs.math import quat_to_mat
from wbc.command import Command
from wbc.controller import command_frame, make_controller
from wbc.eval.grid import REACH_ORIENTATIONS, EvalConfig, reach_targets
from wbc.eval.stats import window_sway
from wbc.task import FALL_HEIGHT, FALL_UPRIGHT, CommandConfig, TaskConfig, WholeBodyEnv
from wbc.teleop.experts.config import expert_config_for
from wbc.teleop.experts.poses import base_pose, ee_pose, world_to_command

CONTROL_HZ = 50.0


@dataclasses.dataclass(frozen=True)
class HoldResult:
    """One held target: world EE error / sway over the measured window, trunk drift [m]."""

    target: tuple[float, float, float]
    ee_err: float
    sway: float
    base_drift: float
    fell: bool


def target_rotation(env: WholeBodyEnv, p_cmd: np.ndarray, orientation: str) -> np.ndarray:
    """(3, 3) EE rotation in the command frame: the grid eval's pose for a target at `p_cmd`
    (`WholeBodyEnv.pointing_quat` / `top_down_quat` without a key)."""
    pose = env.top_down_quat if orientation == "top_down" else env.pointing_quat
    return quat_to_mat(np.asarray(pose(jnp.asarray(p_cmd, jnp.float32)), np.float64))


def hold_one(
    model,
    controller,
    cmd_cfg: CommandConfig,
    rot_cmd: np.ndarray,
    p_cmd: np.ndarray,
    seconds: float,
    measure_seconds: float,
) -> HoldResult:
    """Reset the robot to its default stance, fix the target (command-frame pose `p_cmd`,
    `rot_cmd` at the start) in the world, and hold it. `cmd_cfg` is the controller's command
    frame."""
    data = mujoco.MjData(model)
    data.qpos[:] = robot.default_qpos(model)
    data.ctrl[:] = robot.default_ctrl(model)
    mujoco.mj_forward(model, data)
    controller.reset(model, data)
    trunk = model.body(robot.TRUNK_BODY).id
    origin, frame_rot = command_frame(data, trunk, cmd_cfg)
    target = origin + frame_rot @ p_cmd
    rot_w = frame_rot @ rot_cmd
    xy0, _ = base_pose(model, data)
    substeps = int(round(1.0 / (CONTROL_HZ * model.opt.timestep)))
    steps, window = int(round(seconds * CONTROL_HZ)), int(round(measure_seconds * CONTROL_HZ))
    ee, fell = np.zeros((steps, 3)), False
    for k in range(steps):
        pos, quat = world_to_command(model, data, target, rot_w, cmd_cfg)
        cmd = Command(base_twist=np.zeros(3), ee_pos=pos, ee_quat=quat, gripper=np.asarray(0.0))
        data.ctrl[:] = controller(data, cmd)
        mujoco.mj_step(model, data, nstep=substeps)
        ee[k] = ee_pose(model, data)[0]
        # The training env's fall: trunk too low or tilted too far (`wbc.task.FALL_*`).
        fell = fell or data.xpos[trunk][2] < FALL_HEIGHT or data.xmat[trunk][8] < FALL_UPRIGHT
    last = ee[-window:]
    return HoldResult(
        target=tuple(float(x) for x in target),
        ee_err=float(np.linalg.norm(last - target, axis=1).mean()),
        # The grid eval's "EE world sway", on this one episode (every step alive).
        sway=float(window_sway(ee[:, None], np.ones((steps, 1), bool), window)[0]),
        base_drift=float(np.linalg.norm(base_pose(model, data)[0] - xy0)),
        fell=bool(fell),
    )


def summary(results: list[HoldResult]) -> dict:
    def stats(xs):
        xs = 100.0 * np.asarray(xs)  # cm
        return {
            "median": round(float(np.median(xs)), 2),
            "p90": round(float(np.percentile(xs, 90)), 2),
        }

    return {
        "targets": len(results),
        "ee_err_cm": stats([r.ee_err for r in results]),
        "sway_cm": stats([r.sway for r in results]),
        "base_drift_cm": stats([r.base_drift for r in results]),
        "falls": sum(r.fell for r in results),
    }


def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(x) for x in text.split(","))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("checkpoint", help="a run folder or checkpoints/wbc")
    p.add_argument("--controller", default="wbc", help="wbc | decoupled | module:Class")
    p.add_argument(
        "--arm-residual-gain",
        type=float,
        default=None,
        help="scale of the WBC policy's arm residual on its IK prior (default 1: as trained); "
        "--controller wbc only",
    )
    p.add_argument("--orientation", default="top_down", choices=REACH_ORIENTATIONS)
    p.add_argument("--ee-heights", type=_floats, default=(0.3, 0.45, 0.6))
    p.add_argument("--ee-distances", type=_floats, default=EvalConfig.ee_distances)
    p.add_argument("--ee-yaws", type=_floats, default=EvalConfig.ee_yaws)
    p.add_argument("--seconds", type=float, default=6.0)
    p.add_argument("--measure-seconds", type=float, default=2.0)
    p.add_argument(
        "--collisions",
        default="full",
        choices=("full", "feet"),
        help="full: the scenes' robot (self-contacts); feet: the training env's",
    )
    p.add_argument(
        "--solver",
        default="accurate",
        choices=("accurate", "fast"),
        help="accurate: the scenes' solver; fast: the training env's (SolverSettings.fast)",
    )
    p.add_argument("--out", default=".")
    a = p.parse_args(argv)
    if a.arm_residual_gain is not None and a.controller != "wbc":
        p.error(f"--arm-residual-gain applies to --controller wbc only, not {a.controller!r}")
    # EvalConfig validates the grid and the timing (heights > 0, 0 < measure <= seconds).
    grid = EvalConfig(
        ee_heights=a.ee_heights,
        ee_distances=a.ee_distances,
        ee_yaws=a.ee_yaws,
        episode_seconds=a.seconds,
        measure_seconds=a.measure_seconds,
        pushes=False,
    )
    controller = make_controller(a.controller, a.checkpoint, a.arm_residual_gain)
    solver = robot.SolverSettings.fast() if a.solver == "fast" else robot.SolverSettings()
    model = robot.load_model(a.collisions, solver=solver)
    cmd_cfg = expert_config_for(controller).command  # the frame its commands are in
    # The policy's own env gives the grid's poses; the default task's for other controllers.
    env = getattr(controller, "env", None) or WholeBodyEnv(TaskConfig())
    results = [
        hold_one(
            model,
            controller,
            cmd_cfg,
            target_rotation(env, t, a.orientation),
            t,
            a.seconds,
            a.measure_seconds,
        )
        for t in map(np.asarray, reach_targets(grid, cmd_cfg.frame_height))
    ]
    out = {
        "checkpoint": a.checkpoint,
        "controller": a.controller,
        "arm_residual_gain": getattr(controller, "arm_residual_gain", None),
        "orientation": a.orientation,
        "collisions": a.collisions,
        "solver": a.solver,
        "seconds": a.seconds,
        "measure_seconds": a.measure_seconds,
        **summary(results),
        "per_target": [dataclasses.asdict(r) for r in results],
    }
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / "hold.json").write_text(json.dumps(out, indent=2) + "\n")
    print(
        f"{a.checkpoint} ({a.controller}, {a.orientation}, {a.collisions} collisions, {a.solver} "
        f"solver, {out['targets']} targets): world EE err "
        f"{out['ee_err_cm']['median']:.1f} / {out['ee_err_cm']['p90']:.1f} cm, sway "
        f"{out['sway_cm']['median']:.1f} / {out['sway_cm']['p90']:.1f} cm, base drift "
        f"{out['base_drift_cm']['median']:.1f} / {out['base_drift_cm']['p90']:.1f} cm "
        f"(median / p90), falls {out['falls']}"
    )
    return out


if __name__ == "__main__":
    main()
