"""What the scripted experts read from the sim and aim with: trunk and EE poses, the command
frame, hand contacts, finger geometry, and the gripper orientations of their targets."""

from __future__ import annotations

import mujoco
import numpy as np

from envs import robot
from envs.math import axis_angle_to_mat, mat_to_quat, wrap_angle, yaw_of_mat
from wbc.controller import command_frame
from wbc.task.config import CommandConfig

TOP_DOWN = axis_angle_to_mat([0, 1, 0], np.pi / 2)  # gripper x axis pointing down
FORWARD = np.eye(3)


def top_down(yaw: float) -> np.ndarray:
    """(3, 3) gripper pointing down, jaws closing along world (-sin yaw, cos yaw)."""
    return axis_angle_to_mat([0, 0, 1], yaw) @ TOP_DOWN


def grasp_yaw(obj) -> float:
    """Gripper yaw that closes the jaws across the object's narrow horizontal side."""
    yaw = obj.yaw
    if obj.shape == "box" and obj.size[0] < obj.size[1]:
        yaw -= np.pi / 2
    return wrap_angle(2 * yaw) / 2  # the parallel gripper is symmetric under a half turn


def oblique(heading: float, pitch: float) -> np.ndarray:
    """(3, 3) gripper approach axis along `heading` tilted `pitch` [rad] below the horizontal
    (pi/2 is `top_down(heading)`), jaws closing horizontally."""
    return axis_angle_to_mat([0, 0, 1], heading) @ axis_angle_to_mat([0, 1, 0], pitch)


def base_pose(model, data) -> tuple[np.ndarray, float]:
    """Trunk (xy (2,), heading [rad]) in the world."""
    trunk = model.body(robot.TRUNK_BODY).id
    return data.xpos[trunk][:2].copy(), yaw_of_mat(data.xmat[trunk].reshape(3, 3))


def world_to_command(
    model: mujoco.MjModel, data: mujoco.MjData, pos: np.ndarray, rot: np.ndarray, cfg: CommandConfig
) -> tuple[np.ndarray, np.ndarray]:
    """World EE pose -> EE pose in the command frame (`wbc.controller.command_frame`).

    Args:
      pos: (3,) world EE position.
      rot: (3, 3) world EE rotation.
      cfg: the command-frame definition (`frame_forward`, `frame_height`).

    Returns:
      (position (3,), quaternion (4,)) in the command frame of the robot's trunk.
    """
    origin, frame_rot = command_frame(data, model.body(robot.TRUNK_BODY).id, cfg)
    return frame_rot.T @ (np.asarray(pos) - origin), mat_to_quat(frame_rot.T @ rot)


def hand_and_fixed_geoms(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(ngeom,) masks, a property of the model only: the hand's geoms (the arm's last link and
    everything under it) and the geoms welded to the world (floor, tables, walls, shelf boards;
    not objects or doors)."""
    hand_root = robot.RobotIndex.from_model(model).link06_body
    under = np.zeros(model.nbody, bool)
    for b in range(model.nbody):  # parents come before children in a compiled model
        under[b] = b == hand_root or (b > 0 and under[model.body_parentid[b]])
    return under[model.geom_bodyid], model.body_weldid[model.geom_bodyid] == 0


def hand_on_fixed_surface(data: mujoco.MjData, masks: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether the hand touches a geom welded to the world (`masks`: `hand_and_fixed_geoms`)."""
    hand, fixed = masks
    g1, g2 = data.contact.geom1[: data.ncon], data.contact.geom2[: data.ncon]
    return bool(np.any((hand[g1] & fixed[g2]) | (hand[g2] & fixed[g1])))


def ee_pose(model, data) -> tuple[np.ndarray, np.ndarray]:
    """EE site (position (3,), rotation (3, 3)) in the world."""
    i = model.site(robot.EE_SITE).id
    return data.site_xpos[i].copy(), data.site_xmat[i].reshape(3, 3).copy()


def finger_boxes(
    model: mujoco.MjModel, data: mujoco.MjData
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The colliding finger boxes in the EE site's frame: (centre (3,), rotation (3, 3), half
    sizes (3,)) each, at the current finger opening."""
    site = model.site(robot.EE_SITE).id
    p, R = data.site_xpos[site], data.site_xmat[site].reshape(3, 3)
    boxes = []
    for joint in robot.FINGER_JOINTS:
        b = model.jnt_bodyid[model.joint(joint).id]  # the body each finger joint moves
        body = model.body(b).name
        for g in range(model.ngeom):
            if model.geom_bodyid[g] != b or model.geom_contype[g] == 0:
                continue
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
                raise ValueError(
                    f"finger geom {g} of {body!r} is not a box; finger_drop assumes boxes"
                )
            Rg = data.geom_xmat[g].reshape(3, 3)
            boxes.append((R.T @ (data.geom_xpos[g] - p), R.T @ Rg, model.geom_size[g].copy()))
    if not boxes:
        raise ValueError(f"no colliding finger geoms on the bodies of {robot.FINGER_JOINTS}")
    return boxes


def finger_drop(boxes, rot: np.ndarray) -> float:
    """How far [m] the fingers reach below the EE site when the EE has world rotation `rot`."""
    lowest = min(float((rot @ c)[2] - np.abs((rot @ q)[2]) @ h) for c, q, h in boxes)
    return -lowest
