"""Command shaping: clipping to the WBC's ranges and rate limiting, shared by every teleop source.

Whatever produces a target (hand poses, keys, a scripted expert), the command the WBC sees moves
at bounded speed: EE position and orientation by a maximum speed, the base twist by a maximum
acceleration. The gripper is binary and passes through.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs.math import axis_angle_to_mat, mat_to_quat, quat_to_mat, rotation_error
from wbc.command import Command, CommandLimits


@dataclasses.dataclass(frozen=True)
class RateLimits:
    """Maximum rates of the shaped command.

    Attributes:
      ee_speed: EE position speed [m/s].
      ee_angular_speed: EE orientation speed [rad/s].
      lin_accel: base vx / vy acceleration [m/s^2].
      yaw_accel: base yaw-rate acceleration [rad/s^2].
    """

    ee_speed: float = 0.8
    ee_angular_speed: float = 3.0
    lin_accel: float = 2.0
    yaw_accel: float = 4.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            if not getattr(self, f.name) > 0:
                raise ValueError(f"RateLimits.{f.name} must be > 0, got {getattr(self, f.name)}")


@dataclasses.dataclass(frozen=True)
class Workspace:
    """Where EE commands may go, w.r.t. the arm base (a ball shell, floor-clipped).

    Attributes:
      reach_min: minimum distance [m] from the arm base.
      reach_max: maximum distance [m] (the Z1 reaches about 0.7 m; VBC samples up to 0.95 m
        from a point ahead of the base).
      z_min: lowest EE height [m] relative to the arm base.
    """

    reach_min: float = 0.15
    reach_max: float = 0.95
    z_min: float = -0.65

    def __post_init__(self):
        if not 0 <= self.reach_min < self.reach_max:
            raise ValueError(f"Workspace needs 0 <= reach_min < reach_max, got {self}")

    def clip(self, pos: np.ndarray) -> np.ndarray:
        """Project a (3,) position into the workspace."""
        p = np.array(pos, dtype=np.float64)
        p[2] = max(p[2], self.z_min)
        r = np.linalg.norm(p)
        if r < 1e-9:
            return np.array([self.reach_min, 0.0, 0.0])
        return p * np.clip(r, self.reach_min, self.reach_max) / r


def make_command(twist, ee_pos, ee_quat, gripper) -> Command:
    """A numpy `Command` (float32) from array-likes."""
    return Command(
        base_twist=np.asarray(twist, dtype=np.float32).reshape(3),
        ee_pos=np.asarray(ee_pos, dtype=np.float32).reshape(3),
        ee_quat=np.asarray(ee_quat, dtype=np.float32).reshape(4),
        gripper=np.asarray(gripper, dtype=np.float32).reshape(()),
    )


def clip_twist(twist: np.ndarray, limits: CommandLimits) -> np.ndarray:
    """Clip a (3,) twist (vx, vy, yaw rate) to the WBC's command ranges."""
    lo = np.array([limits.vx[0], limits.vy[0], limits.yaw_rate[0]])
    hi = np.array([limits.vx[1], limits.vy[1], limits.yaw_rate[1]])
    return np.clip(twist, lo, hi)


def step_towards(prev: np.ndarray, target: np.ndarray, max_step: float) -> np.ndarray:
    """Move `prev` towards `target` by at most `max_step` (Euclidean)."""
    d = np.asarray(target, dtype=np.float64) - prev
    n = np.linalg.norm(d)
    return np.asarray(target, dtype=np.float64) if n <= max_step else prev + d * (max_step / n)


def rotate_towards(prev_quat: np.ndarray, target_quat: np.ndarray, max_angle: float) -> np.ndarray:
    """Rotate `prev_quat` towards `target_quat` by at most `max_angle` [rad] (geodesic)."""
    R0, R1 = quat_to_mat(prev_quat), quat_to_mat(target_quat)
    rv = rotation_error(R0, R1)
    angle = np.linalg.norm(rv)
    if angle <= max_angle:
        return mat_to_quat(R1)
    return mat_to_quat(axis_angle_to_mat(rv, max_angle) @ R0)


def shape_command(
    prev: Command,
    target: Command,
    dt: float,
    limits: CommandLimits,
    rate: RateLimits,
    workspace: Workspace,
) -> Command:
    """Clip `target` to the command ranges and workspace, then rate-limit it from `prev`.

    Args:
      prev: the previously issued command.
      target: the desired command.
      dt: time since `prev` [s].
      limits: base-twist ranges of the WBC.
      rate: maximum rates.
      workspace: EE workspace.

    Returns:
      The command to issue now.
    """
    if dt < 0:
        raise ValueError(f"dt must be >= 0, got {dt}")
    twist_t = clip_twist(np.asarray(target.base_twist, dtype=np.float64), limits)
    twist_p = np.asarray(prev.base_twist, dtype=np.float64)
    step = np.array([rate.lin_accel, rate.lin_accel, rate.yaw_accel]) * dt
    twist = twist_p + np.clip(twist_t - twist_p, -step, step)
    pos = step_towards(
        np.asarray(prev.ee_pos, dtype=np.float64), workspace.clip(target.ee_pos), rate.ee_speed * dt
    )
    quat = rotate_towards(prev.ee_quat, target.ee_quat, rate.ee_angular_speed * dt)
    return make_command(twist, pos, quat, target.gripper)
