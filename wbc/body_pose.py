"""Body-pose controller: the paper's decoupled teleoperation baseline (Table A6).

The operator of a decoupled robot sets the trunk's height and pitch by hand (the Unitree SDK's
body-pose mode: the pose stays until it is changed) and then drives the arm; the two are never
commanded together. `BodyPoseController` does that in simulation:

- Legs: analytic leg inverse kinematics that keeps each foot where it stands in the nominal
  stance (the feet of `robot.DEFAULT_LEG_POS`, a frame fixed to the ground under the trunk) and
  puts the trunk at a height offset and pitch from that stance. The pose set by
  `set_body_pose(height, pitch)` is approached at bounded rates, so the trunk moves smoothly and
  the feet do not slip; at the neutral pose (0, 0) the leg targets are exactly the default stance,
  so the controller then is `DecoupledController` (the arm-only baseline) joint for joint.
- Arm: `DecoupledController`'s damped-least-squares IK on the EE command (inherited, not copied).
- The base twist of the `Command` is ignored: this baseline stands. The body pose is a separate
  operator input, never part of the WBC `Command` (the learned controller chooses it itself).

The leg geometry (hip, thigh and calf offsets, link lengths) is read from the scene's model by
name, so the IK and the simulated robot cannot disagree.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from envs import robot
from wbc.command import Command
from wbc.controller import DecoupledController


@dataclasses.dataclass(frozen=True)
class BodyPoseLimits:
    """What the operator may set, and how fast the trunk goes there.

    The ranges come from the leg geometry (ROBOT_SPEC §2: 0.35 m thigh and calf, calf range
    [-2.6, -0.6] rad) around the default stance, whose feet stand 0.476 m below the hips: lowered
    by 0.18 m and pitched 0.35 rad nose down, the front legs fold to a calf angle of about -2.3
    rad and the trunk box's front lower corner stays ~0.1 m above the floor. Raising is bounded by
    the pitched legs' reach: at 0.05 m and 0.35 rad a rear calf comes within 0.05 rad of its
    -0.6 rad stop, so the box stops at 0.04 m (`tests/wbc/test_body_pose.py` checks every corner
    against the joint limits, with that margin).

    Attributes:
      height: [m] trunk height offset from the default stance (negative: lower).
      pitch: [rad] trunk pitch about its y axis (y left), positive nose down.
      height_rate: [m/s] the trunk's commanded height moves at most this fast.
      pitch_rate: [rad/s] its commanded pitch moves at most this fast.
    """

    height: tuple[float, float] = (-0.18, 0.04)
    pitch: tuple[float, float] = (-0.35, 0.35)
    height_rate: float = 0.1
    pitch_rate: float = 0.25

    def __post_init__(self):
        for name in ("height", "pitch"):
            lo, hi = getattr(self, name)
            if not lo <= 0.0 <= hi:
                raise ValueError(f"BodyPoseLimits.{name}={lo, hi} must contain 0 (lo <= 0 <= hi)")
        if self.height_rate <= 0 or self.pitch_rate <= 0:
            raise ValueError(
                f"BodyPoseLimits rates must be > 0, got height_rate={self.height_rate}, "
                f"pitch_rate={self.pitch_rate}"
            )

    def check(self, height: float, pitch: float) -> None:
        """Raise ValueError naming the value and its allowed range when a pose is outside."""
        for name, value, unit in (("height", height, "m"), ("pitch", pitch, "rad")):
            lo, hi = getattr(self, name)
            if not (np.isfinite(value) and lo <= value <= hi):
                raise ValueError(
                    f"body pose {name}={value} {unit} is outside the allowed range "
                    f"[{lo}, {hi}] {unit}"
                )


@dataclasses.dataclass(frozen=True)
class LegGeometry:
    """One leg's kinematic chain, in the frames of the XML (all joints at their body origins).

    Attributes:
      hip: (3,) hip joint (axis x) in the trunk frame.
      thigh: (3,) thigh joint (axis y) in the hip frame (only its y is nonzero).
      calf: (3,) calf joint (axis y) in the thigh frame, (0, 0, -l1).
      foot: (3,) foot centre in the calf frame, (0, 0, -l2).
    """

    hip: np.ndarray
    thigh: np.ndarray
    calf: np.ndarray
    foot: np.ndarray

    @classmethod
    def from_model(cls, model: mujoco.MjModel, leg: str) -> LegGeometry:
        def pos(body: str) -> np.ndarray:
            return model.body(f"{leg}_{body}").pos.copy()

        return cls(hip=pos("hip"), thigh=pos("thigh"), calf=pos("calf"), foot=pos("foot"))

    @property
    def lengths(self) -> tuple[float, float]:
        return float(-self.calf[2]), float(-self.foot[2])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def leg_fk(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """(3,) foot centre in the trunk frame for joint angles q = (hip, thigh, calf)."""
    calf_to_foot = geom.calf + _ry(q[2]) @ geom.foot
    return geom.hip + _rx(q[0]) @ (geom.thigh + _ry(q[1]) @ calf_to_foot)


def leg_ik(geom: LegGeometry, foot: np.ndarray) -> np.ndarray:
    """(3,) joint angles (hip, thigh, calf) putting the foot centre at `foot` (3,, trunk frame),
    knee bent backwards (calf angle < 0), as the robot stands.

    The hip rotates the leg's plane about x: in the hip's y-z plane the foot sits at the thigh's
    lateral offset and a depth below it. In that plane the thigh and calf are a two-link chain.

    Raises:
      ValueError: the foot is out of the leg's reach.
    """
    l1, l2 = geom.lengths
    dy = float(geom.thigh[1])
    r = np.asarray(foot, float) - geom.hip
    ry, rz = r[1], r[2]
    depth2 = ry * ry + rz * rz - dy * dy
    if depth2 <= 0:
        raise ValueError(f"foot {foot} is inside the hip's lateral offset {dy} m")
    vz = -np.sqrt(depth2)  # the foot below the thigh joint in the leg's plane
    q_hip = np.arctan2(rz, ry) - np.arctan2(vz, dy)
    vx = r[0]
    d2 = vx * vx + vz * vz
    cos_knee = (d2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if not -1.0 <= cos_knee <= 1.0:
        raise ValueError(f"foot {foot} is {np.sqrt(d2):.3f} m from the thigh joint: out of reach")
    q_calf = -np.arccos(cos_knee)
    q_thigh = np.arctan2(-vx, -vz) - np.arctan2(l2 * np.sin(q_calf), l1 + l2 * np.cos(q_calf))
    return np.array([(q_hip + np.pi) % (2 * np.pi) - np.pi, q_thigh, q_calf])


def stance_feet(geoms: tuple[LegGeometry, ...]) -> np.ndarray:
    """(4, 3) the default stance's foot centres in the trunk frame (`robot.DEFAULT_LEG_POS`)."""
    q = np.asarray(robot.DEFAULT_LEG_POS).reshape(4, 3)
    return np.stack([leg_fk(g, qi) for g, qi in zip(geoms, q, strict=True)])


def body_pose_legs(
    geoms: tuple[LegGeometry, ...], feet: np.ndarray, height: float, pitch: float
) -> np.ndarray:
    """(12,) leg joint targets (`robot.LEG_JOINTS` order) that keep the feet at `feet` (4, 3;
    the stance frame: the neutral trunk frame) with the trunk `height` [m] above its neutral
    origin and pitched `pitch` [rad] (about y, nose down positive)."""
    rot = _ry(pitch)  # the pitched trunk frame -> stance frame
    shift = np.array([0.0, 0.0, height])
    return np.concatenate(
        [leg_ik(g, rot.T @ (f - shift)) for g, f in zip(geoms, feet, strict=True)]
    )


def _toward(x: float, goal: float, step: float) -> float:
    return x + float(np.clip(goal - x, -step, step))


class BodyPoseController(DecoupledController):
    """Decoupled teleoperation: the operator sets the trunk's height and pitch, the arm tracks the
    EE command by DLS IK, the base stands (its twist command is ignored).

    `set_body_pose(height, pitch)` sets the pose (it stays until changed, and `reset` returns it
    to neutral); the legs' commanded pose moves there at `limits`' rates. `body_pose_reached`
    tells when the commanded pose has arrived (the trunk itself follows within the PD legs' lag).
    """

    def __init__(self, limits: BodyPoseLimits | None = None, **decoupled):
        super().__init__(**decoupled)
        self.limits = limits or BodyPoseLimits()
        self._goal = (0.0, 0.0)
        self._pose = (0.0, 0.0)
        self._t: float | None = None
        self._geoms: tuple[LegGeometry, ...] | None = None
        self._feet: np.ndarray | None = None

    def reset(self, mj_model: mujoco.MjModel, mj_data: mujoco.MjData) -> None:
        super().reset(mj_model, mj_data)
        self._geoms = tuple(LegGeometry.from_model(mj_model, leg) for leg in robot.LEGS)
        self._feet = stance_feet(self._geoms)
        self._goal = self._pose = (0.0, 0.0)
        self._t = None

    def set_body_pose(self, height: float, pitch: float) -> None:
        """Set the trunk's target height offset [m] and pitch [rad, nose down positive].

        Raises:
          ValueError: a value outside `limits` (the message names it and the range).
        """
        self.limits.check(height, pitch)
        self._goal = (float(height), float(pitch))

    @property
    def body_pose(self) -> tuple[float, float]:
        """(height, pitch) the legs are commanded to now (on its way to the set pose)."""
        return self._pose

    @property
    def body_pose_goal(self) -> tuple[float, float]:
        return self._goal

    @property
    def body_pose_reached(self) -> bool:
        return self._pose == self._goal

    def __call__(self, mj_data: mujoco.MjData, command: Command) -> np.ndarray:
        ctrl = super().__call__(mj_data, command)  # arm and gripper; legs at the default stance
        assert self._r is not None and self._geoms is not None and self._feet is not None
        # Rate limits in simulated time, so the trunk moves as fast at any control rate.
        dt = 0.0 if self._t is None else max(float(mj_data.time) - self._t, 0.0)
        self._t = float(mj_data.time)
        lim = self.limits
        self._pose = (
            _toward(self._pose[0], self._goal[0], lim.height_rate * dt),
            _toward(self._pose[1], self._goal[1], lim.pitch_rate * dt),
        )
        if self._pose != (0.0, 0.0):  # neutral: the default stance exactly (arm-only)
            ctrl[self._r.idx.leg_ctrl] = body_pose_legs(self._geoms, self._feet, *self._pose)
        return ctrl
