"""Kinematics of the robot as the WBC sees it: the quantities the observation, the action map, the
rewards and the terminations read from physics state, and the robot-alone model they come from.

`kinematics(spec, cfg, data)` reads an `mjx.Data` whose positions are computed (after
`mjx.forward`, `mjx.step`, or `robot_data`). The training env passes its physics data as it is
after a step; a deploy-time controller builds the data of the robot alone from qpos and qvel with
`robot_data`, so both run the same map.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from envs import math as rot
from envs import robot
from wbc.task.commands import command_frame
from wbc.task.config import CommandConfig, TaskConfig


def training_model(cfg: TaskConfig) -> mujoco.MjModel:
    """The robot alone, feet-only contacts, at the task's sim step and leg gains: the model the
    WBC trains in, and the one a controller computes the policy's kinematics in."""
    mj_model = robot.load_model("feet", solver=cfg.solver)
    mj_model.opt.timestep = cfg.sim_dt
    robot.set_leg_gains(mj_model, cfg.leg_kp, cfg.leg_kd)
    return mj_model


@dataclasses.dataclass(frozen=True, eq=False)
class RobotSpec:
    """Static facts of one compiled robot model that the pure maps close over.

    Attributes:
      idx: addresses and ids, looked up by name.
      thigh_points: (4, P, 3) inner-face points of each thigh in its body frame.
      joint_lo: (18,) lower limits of the leg then arm joints [rad].
      joint_hi: (18,) upper limits.
    """

    idx: robot.RobotIndex
    thigh_points: np.ndarray
    joint_lo: np.ndarray
    joint_hi: np.ndarray

    @classmethod
    def from_model(cls, mj_model: mujoco.MjModel) -> RobotSpec:
        leg_range = mj_model.jnt_range[[mj_model.joint(n).id for n in robot.LEG_JOINTS]]
        arm_range = mj_model.jnt_range[[mj_model.joint(n).id for n in robot.ARM_JOINTS]]
        return cls(
            idx=robot.RobotIndex.from_model(mj_model),
            thigh_points=robot.thigh_inner_face_points().astype(np.float32),
            joint_lo=np.concatenate([leg_range[:, 0], arm_range[:, 0]]),
            joint_hi=np.concatenate([leg_range[:, 1], arm_range[:, 1]]),
        )


@struct.dataclass
class Kinematics:
    """Quantities derived from physics state, shared by obs, rewards and terminations."""

    base_pos: jax.Array  # (3,)
    base_rot: jax.Array  # (3, 3) body -> world
    yaw: jax.Array  # ()
    gravity_body: jax.Array  # (3,) unit gravity in the body frame
    lin_vel_body: jax.Array  # (3,)
    lin_vel_yaw: jax.Array  # (3,) base velocity in the yaw frame
    ang_vel_body: jax.Array  # (3,)
    ang_vel_world: jax.Array  # (3,)
    leg_q: jax.Array  # (12,)
    leg_qd: jax.Array
    arm_q: jax.Array  # (6,)
    arm_qd: jax.Array
    finger_q: jax.Array  # ()
    feet_pos: jax.Array  # (4, 3)
    foot_contact: jax.Array  # (4,) 0/1
    ee_pos_frame: jax.Array  # (3,) EE position in the command frame
    ee_rot_frame: jax.Array  # (3, 3) EE orientation in the command frame
    ee_pos_world: jax.Array
    ee_rot_world: jax.Array
    frame_origin: jax.Array  # (3,) command frame origin (world)
    frame_rot: jax.Array  # (3, 3) command frame -> world (yaw only)
    penetration: jax.Array  # (K,) > 0 where a body part collides
    # (4,) > 0 where a thigh is within robot.THIGH_CLEARANCE of the trunk
    thigh_penetration: jax.Array


def robot_data(model: mjx.Model, qpos: jax.Array, qvel: jax.Array) -> mjx.Data:
    """Physics data of the robot alone at (`qpos` (nq,), `qvel` (nv,)): positions (kinematics)
    and the subtree CoMs and motion dofs the arm IK's Jacobian reads (com_pos). No dynamics."""
    data = mjx.make_data(model).replace(qpos=qpos, qvel=qvel)
    return mjx.com_pos(model, mjx.kinematics(model, data))


def depth_in_trunk(points, base_pos, base_rot, inflate) -> jax.Array:
    """Depth [m] of world `points` (..., 3) inside the trunk collision box grown by `inflate`
    (a scalar or broadcastable to (..., 3)); > 0 inside. The trunk's pose is `base_pos`, `base_rot`."""
    local = (points - base_pos) @ base_rot
    half = jnp.asarray(robot.TRUNK_HALF_EXTENTS) + inflate
    return jnp.min(half - jnp.abs(local), axis=-1)


def penetration_size() -> int:
    """K of `Kinematics.penetration`: arm probes in the trunk, knees, trunk and gripper at the floor."""
    return len(robot.ARM_PROBES) + len(robot.KNEES) + 2


def kinematics(spec: RobotSpec, cfg: CommandConfig, data: mjx.Data) -> Kinematics:
    """The `Kinematics` of physics `data` (qpos, qvel and the positions computed from a qpos)."""
    idx = spec.idx
    base_pos = data.qpos[idx.root_qpos : idx.root_qpos + 3]
    quat = data.qpos[idx.root_qpos + 3 : idx.root_qpos + 7]
    base_rot = rot.quat_to_mat(quat)
    yaw = rot.yaw_of(quat)
    frame_origin, frame_rot = command_frame(base_pos, yaw, cfg)
    v_world = data.qvel[idx.root_qvel : idx.root_qvel + 3]
    w_body = data.qvel[idx.root_qvel + 3 : idx.root_qvel + 6]  # free joint: angular in body
    feet_pos = data.site_xpos[idx.feet_site]
    foot_contact = (feet_pos[:, 2] - robot.FOOT_RADIUS < 0.01).astype(jnp.float32)
    ee_pos_world = data.site_xpos[idx.ee_site]
    ee_rot_world = data.site_xmat[idx.ee_site].reshape(3, 3)
    # Collisions with feet-only contacts are detected geometrically: arm probes inside the
    # (inflated) trunk box = self-collision; knees, trunk or gripper at the floor.
    probes = data.site_xpos[idx.arm_probe_site]
    inside = depth_in_trunk(probes, base_pos, base_rot, idx.arm_probe_radius[:, None])
    knees_z = data.site_xpos[idx.knee_site][:, 2]
    corners = jnp.asarray(
        [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    ) * jnp.asarray(robot.TRUNK_HALF_EXTENTS)
    trunk_low = jnp.min((corners @ base_rot.T)[:, 2]) + base_pos[2]
    penetration = jnp.concatenate(
        [
            inside,
            0.03 - knees_z,
            jnp.array([0.02 - trunk_low, 0.0 - (probes[-1, 2] - idx.arm_probe_radius[-1])]),
        ]
    )
    # Thigh inner-face points in the world, then their depth in the trunk box + clearance.
    thigh_rot = data.xmat[idx.thigh_body].reshape(-1, 3, 3)
    thigh_pts = jnp.einsum("lij,lkj->lki", thigh_rot, spec.thigh_points)
    thigh_pts = thigh_pts + data.xpos[idx.thigh_body][:, None]
    thigh_penetration = jnp.max(
        depth_in_trunk(thigh_pts, base_pos, base_rot, robot.THIGH_CLEARANCE), axis=-1
    )
    return Kinematics(
        base_pos=base_pos,
        base_rot=base_rot,
        yaw=yaw,
        gravity_body=base_rot.T @ jnp.array([0.0, 0.0, -1.0]),
        lin_vel_body=base_rot.T @ v_world,
        lin_vel_yaw=frame_rot.T @ v_world,
        ang_vel_body=w_body,
        ang_vel_world=base_rot @ w_body,
        leg_q=data.qpos[idx.leg_qpos],
        leg_qd=data.qvel[idx.leg_qvel],
        arm_q=data.qpos[idx.arm_qpos],
        arm_qd=data.qvel[idx.arm_qvel],
        finger_q=data.qpos[idx.finger_qpos[0]],
        feet_pos=feet_pos,
        foot_contact=foot_contact,
        ee_pos_frame=frame_rot.T @ (ee_pos_world - frame_origin),
        ee_rot_frame=frame_rot.T @ ee_rot_world,
        ee_pos_world=ee_pos_world,
        ee_rot_world=ee_rot_world,
        frame_origin=frame_origin,
        frame_rot=frame_rot,
        penetration=penetration,
        thigh_penetration=thigh_penetration,
    )
