"""Experts for the articulated scene parts: the button plate and the door."""

from __future__ import annotations

import numpy as np

from envs.math import axis_angle_to_mat
from envs.scenes.base import joint_qpos
from envs.scenes.button_press import TRAVEL
from envs.scenes.door_open import HANDLE_OFFSET
from wbc.teleop.experts.config import Phase
from wbc.teleop.experts.poses import FORWARD
from wbc.teleop.experts.script import ScriptedExpert


class ButtonExpert(ScriptedExpert):
    """Closed fist in front of the plate, push through it, hold, back off."""

    def script(self):
        v = self.variant
        y, z = v.button_yz
        tip = 0.03  # finger tips lie this far ahead of the EE site
        off = self.offset * np.array([0, 2, 2])
        R = FORWARD
        pre = np.array([v.face_x - tip - 0.08, y, z]) + off
        press = np.array([v.face_x - tip + TRAVEL + 0.012, y, z]) + off
        return [
            Phase("close", None, gripper=1.0, tol=None, timeout=0.4, min_time=0.4),
            Phase("front", lambda m, d: (pre, R), tol=0.02, timeout=4.0),
            Phase("press", lambda m, d: (press, R), tol=0.01, timeout=2.0, min_time=0.8,
                  check=lambda m, d: self.scene.success(m, d, v)),
            Phase("back", lambda m, d: (pre, R), tol=0.03, timeout=2.0),
        ]  # fmt: skip

    def restart_index(self) -> int:
        return 1


class DoorExpert(ScriptedExpert):
    """Hand in front of the pull bar while the base steps in, grasp it, push it along the door's
    arc, let go, back off."""

    # [m] How far ahead of the trunk the expert has the bar before it grasps: from there the arm
    # still has the reach for the 0.3 rad arc. The scene keeps the bar clear of the settling
    # robot (further than this), so the base steps in first, as an operator would (a whole-body
    # controller under base hold otherwise pushes at the edge of its reach and stalls).
    handle_reach = 0.73

    def base_goal(self, xy: np.ndarray, yaw: float) -> tuple[np.ndarray, float]:
        if not self.cfg.base_hold.enabled:
            return xy, yaw
        step = max(self.variant.door_x - HANDLE_OFFSET - self.handle_reach - float(xy[0]), 0.0)
        return np.asarray(xy) + np.array([step, 0.0]), yaw  # the panel faces -x (the robot)

    def script(self):
        v = self.variant
        s = v.hinge_side
        r = v.width - v.handle_inset  # handle's distance from the hinge axis
        bar_offset = HANDLE_OFFSET  # the bar stands off the panel towards the robot

        def handle(angle: float) -> np.ndarray:
            # Door frame rotates about +z*s at (door_x, hinge_y); handle at (-bar, -s*r) in it.
            c, sn = np.cos(s * angle), np.sin(s * angle)
            local = np.array([-bar_offset, -s * r])
            return np.array(
                [
                    v.door_x + c * local[0] - sn * local[1],
                    v.hinge_y + sn * local[0] + c * local[1],
                    v.handle_z,
                ]
            )

        def rot(angle):
            return axis_angle_to_mat([0, 0, 1], s * angle)

        def push(m, d):
            a = joint_qpos(m, d, "door_hinge") + 0.12
            return handle(a) + self.offset * [0, 1, 1], rot(a)

        pre = handle(0.0) + np.array([-0.08, 0, 0])
        return [
            Phase("front", lambda m, d: (pre, FORWARD), gripper=0.0, tol=0.02, timeout=4.0,
                  base_tol=0.04 if self.cfg.base_hold.enabled else None),
            Phase("reach", lambda m, d: (handle(0.0) + self.offset * [0, 1, 1], FORWARD), tol=0.012, timeout=2.0),
            Phase("grip", None, gripper=1.0, tol=None, timeout=0.5, min_time=0.5),
            Phase("push", push, tol=None, timeout=4.0, min_time=2.5,
                  check=lambda m, d: self.scene.success(m, d, v)),
            Phase("release", None, gripper=0.0, tol=None, timeout=0.5, min_time=0.5),
            Phase("back", lambda m, d: (pre, FORWARD), tol=0.03, timeout=2.0),
        ]  # fmt: skip
