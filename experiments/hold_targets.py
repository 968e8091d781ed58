"""Hold world EE targets through a controller in C MuJoCo, as the grasp experts ask the WBC to.

    python experiments/hold_targets.py --reach-orientation top_down --ee-heights 0.3,0.45,0.6
    python experiments/hold_targets.py --checkpoint runs/wbc/<run> --out /tmp/hold

The grid eval (`experiments/eval_wbc.py`) runs the training model in MJX and holds each EE goal
in the moving command frame. The experts instead hold a *world* target (the object) and
re-express it in the command frame every control step, on the scenes' full model (C MuJoCo,
self-contacts; `--collisions feet --solver fast` gives the training env's model instead). This
script measures that loop: for each reach target of `wbc.evaluate.EvalConfig`'s grid (heights x
distances x yaws, fixed in the world at the start pose), zero twist, gripper open, it reports
the world EE error and sway over the last `--measure-seconds` and the trunk's drift. Writes
`hold.json` into `--out` and prints a one-line summary.

The grid flags are `EvalConfig`'s own; of them the reach set's apply here (`--ee-heights
--ee-distances --ee-yaws --reach-orientation --episode-seconds --measure-seconds`), the walk,
push and mode fields do not. Controller flags: `experiments.cli.ControllerArgs` (default the
shipped WBC, its arm residual as trained).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Annotated, Literal

if not __package__:  # `python experiments/hold_targets.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax.numpy as jnp
import mujoco
import numpy as np

from envs import robot
from envs.math import quat_to_mat
from experiments.cli import ControllerArgs, Flat, parse
from wbc.command import Command
from wbc.controller import command_frame
from wbc.eval.grid import EvalConfig, reach_targets
from wbc.eval.stats import window_sway
from wbc.task.config import FALL_HEIGHT, FALL_UPRIGHT, CommandConfig, TaskConfig
from wbc.task.env import WholeBodyEnv
from wbc.teleop.experts.config import expert_config_for
from wbc.teleop.experts.poses import base_pose, ee_pose, world_to_command

CONTROL_HZ = 50.0


@dataclasses.dataclass(frozen=True)
class HoldConfig:
    """One sweep of held world targets.

    Attributes:
      collisions: "full": the scenes' robot (self-contacts); "feet": the training env's.
      solver: "accurate": the scenes' solver; "fast": the training env's (`SolverSettings.fast`).
      out: folder of `hold.json`.
      grid: the reach targets and timing (`EvalConfig` validates heights > 0 and
        0 < measure_seconds <= episode_seconds).
      control: the low-level controller.
    """

    collisions: Literal["full", "feet"] = "full"
    solver: Literal["accurate", "fast"] = "accurate"
    out: Path = Path(".")
    grid: Annotated[EvalConfig, Flat] = EvalConfig(
        ee_heights=(0.3, 0.45, 0.6), reach_orientation="top_down", pushes=False
    )
    control: Annotated[ControllerArgs, Flat] = ControllerArgs()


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


def main(argv: list[str] | None = None) -> dict:
    cfg = parse(HoldConfig, argv, description=__doc__)
    grid, ctl = cfg.grid, cfg.control
    controller = ctl.make(demo=False)
    solver = robot.SolverSettings.fast() if cfg.solver == "fast" else robot.SolverSettings()
    model = robot.load_model(cfg.collisions, solver=solver)
    cmd_cfg = expert_config_for(controller).command  # the frame its commands are in
    # The policy's own env gives the grid's poses; the default task's for other controllers.
    env = getattr(controller, "env", None) or WholeBodyEnv(TaskConfig())
    orientation, seconds = grid.reach_orientation, grid.episode_seconds
    results = [
        hold_one(
            model,
            controller,
            cmd_cfg,
            target_rotation(env, t, orientation),
            t,
            seconds,
            grid.measure_seconds,
        )
        for t in map(np.asarray, reach_targets(grid, cmd_cfg.frame_height))
    ]
    out = {
        "checkpoint": str(ctl.checkpoint),
        "controller": ctl.controller,
        "arm_residual_gain": getattr(controller, "arm_residual_gain", None),
        "orientation": orientation,
        "collisions": cfg.collisions,
        "solver": cfg.solver,
        "seconds": seconds,
        "measure_seconds": grid.measure_seconds,
        **summary(results),
        "per_target": [dataclasses.asdict(r) for r in results],
    }
    cfg.out.mkdir(parents=True, exist_ok=True)
    (cfg.out / "hold.json").write_text(json.dumps(out, indent=2) + "\n")
    print(
        f"{ctl.checkpoint} ({ctl.controller}, {orientation}, {cfg.collisions} collisions, "
        f"{cfg.solver} solver, {out['targets']} targets): world EE err "
        f"{out['ee_err_cm']['median']:.1f} / {out['ee_err_cm']['p90']:.1f} cm, sway "
        f"{out['sway_cm']['median']:.1f} / {out['sway_cm']['p90']:.1f} cm, base drift "
        f"{out['base_drift_cm']['median']:.1f} / {out['base_drift_cm']['p90']:.1f} cm "
        f"(median / p90), falls {out['falls']}"
    )
    return out


if __name__ == "__main__":
    main()
