"""The WBC task's reward wiring: each `RewardScales` term evaluated from one control step, and the
tracking metrics logged beside them. The terms themselves are the pure functions of
`envs.rewards`; the scales (with their signs) are applied by the env.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs import math as rot
from envs import rewards as R
from envs import robot
from wbc.command import Command
from wbc.task.commands import EETrajectory
from wbc.task.config import RewardShape, reward_term_names
from wbc.task.kinematics import Kinematics, RobotSpec

TRACKING_METRICS = (
    "track/ee_pos_err",
    "track/ee_ori_err_deg",
    "track/vx_err",
    "track/vy_err",
    "track/yaw_rate_err",
    "track/base_height",
    "track/ee_world_z",
)
TERMINATION_METRICS = ("term/fall", "term/self_collision")


def reward_terms(
    spec: RobotSpec,
    shape: RewardShape,
    *,
    kin: Kinematics,
    kin0: Kinematics,
    command: Command,
    ee_traj: EETrajectory,
    last_action: jax.Array,
    action: jax.Array,
    torque: jax.Array,
    air_time: jax.Array,
    first_contact: jax.Array,
    moving: jax.Array,
    terminated: jax.Array,
    ctrl_dt: float,
) -> dict[str, jax.Array]:
    """Every reward term, unscaled, by its `RewardScales` name.

    Args:
      spec: the robot model's limits.
      shape: the kernel widths and shaping targets.
      kin, kin0: kinematics after and before the control step.
      command, ee_traj: the command scored (the one the step was taken under) and its trajectory.
      last_action, action: (A,) the previous and this step's (clipped) action.
      torque: (18,) leg + arm actuator forces [Nm].
      air_time, first_contact: (4,) per foot, as legged_gym's feet air time.
      moving: () 1 where the twist command asks the base to move.
      terminated: () 1 where the episode ended by a fall, self-collision or divergence.
      ctrl_dt: [s] control step.
    """
    sh, cmd = shape, command
    # Mean EE velocity over the control step, and whether a still hand was asked for.
    ee_vel = (kin.ee_pos_world - kin0.ee_pos_world) / ctrl_dt
    holding = (ee_traj.t >= ee_traj.duration).astype(jnp.float32) * (1.0 - moving)
    ee_ang = rot.rotation_angle(kin.ee_rot_frame, rot.quat_to_mat(cmd.ee_quat))
    q = jnp.concatenate([kin.leg_q, kin.arm_q])
    lo, hi = jnp.asarray(spec.joint_lo), jnp.asarray(spec.joint_hi)
    effort = jnp.asarray(robot.LEG_EFFORT + robot.ARM_EFFORT)
    default_leg = jnp.asarray(robot.DEFAULT_LEG_POS)
    return {
        "tracking_lin_vel": R.tracking_lin_vel(
            cmd.base_twist[:2], kin.lin_vel_yaw[:2], sh.lin_vel_sigma
        ),
        "tracking_ang_vel": R.tracking_ang_vel(
            cmd.base_twist[2], kin.ang_vel_world[2], sh.ang_vel_sigma
        ),
        "tracking_ee_pos": R.tracking_ee_pos(kin.ee_pos_frame, cmd.ee_pos, sh.ee_pos_sigma),
        "tracking_ee_pos_fine": R.tracking_ee_pos(
            kin.ee_pos_frame, cmd.ee_pos, sh.ee_pos_fine_sigma
        ),
        "tracking_ee_ori": R.tracking_ee_ori(ee_ang, sh.ee_ori_sigma),
        "lin_vel_z": R.lin_vel_z(kin.lin_vel_yaw[2]),
        "ang_vel_xy": R.ang_vel_xy(kin.ang_vel_body[:2]),
        "orientation": R.orientation(kin.gravity_body, sh.pitch_weight),
        "base_height": R.base_height(kin.base_pos[2], *sh.height_band),
        "action_rate": R.action_rate(action, last_action),
        "torques": R.torques(torque, effort),
        "joint_limits": R.joint_limits(q, lo, hi, sh.soft_joint_limit),
        "feet_air_time": R.feet_air_time(air_time, first_contact, sh.air_time_target, moving),
        "stand_still": R.stand_still(kin.leg_q - default_leg, moving),
        "feet_off_ground": R.feet_off_ground(kin.foot_contact, moving),
        "collisions": R.collisions(kin.penetration),
        "thigh_clearance": R.collisions(kin.thigh_penetration),
        "ee_still": R.ee_still(ee_vel, holding),
        "alive": R.alive(terminated),
        "termination": terminated,
    }


def tracking_metrics(kin: Kinematics, cmd: Command) -> dict[str, jax.Array]:
    """The `TRACKING_METRICS` of the state `kin` against the command `cmd` it was reached under."""
    return {
        "track/ee_pos_err": jnp.linalg.norm(kin.ee_pos_frame - cmd.ee_pos),
        "track/ee_ori_err_deg": jnp.degrees(
            rot.rotation_angle(kin.ee_rot_frame, rot.quat_to_mat(cmd.ee_quat))
        ),
        "track/vx_err": jnp.abs(kin.lin_vel_yaw[0] - cmd.base_twist[0]),
        "track/vy_err": jnp.abs(kin.lin_vel_yaw[1] - cmd.base_twist[1]),
        "track/yaw_rate_err": jnp.abs(kin.ang_vel_world[2] - cmd.base_twist[2]),
        "track/base_height": kin.base_pos[2],
        "track/ee_world_z": kin.ee_pos_world[2],
    }


def zero_metrics() -> dict[str, jax.Array]:
    """Every metric a step logs, as zeros (the reset state's, so the metrics pytree is fixed)."""
    names = [f"reward/{n}" for n in reward_term_names()]
    names += [*TRACKING_METRICS, *TERMINATION_METRICS]
    return {n: jnp.zeros(()) for n in names}
