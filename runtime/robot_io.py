"""Robot I/O: the state a driver reports, the command it takes, and the one driver interface.

Every driver (C MuJoCo sim, the Unitree UDP stubs, a real robot later) speaks `RobotState` and
`JointCommand` in *policy joint order* (`POLICY_JOINTS`: the 12 legs FR/FL/RR/RL hip-thigh-calf,
then the 6 arm joints). Reordering to a vendor's motor order happens once, by name, through
`index_map`, so a differently ordered SDK can never silently drive the wrong motor.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from envs import robot
from runtime.manifest import RobotSpec, SafetySpec

POLICY_JOINTS = robot.LEG_JOINTS + robot.ARM_JOINTS
# unitree_legged_sdk quadruped.h: FR_0 = 0 (hip), FR_1 (thigh), FR_2 (calf), FL_0 = 3, ... RL_2 = 11.
B1_MOTORS = tuple(f"{leg}_{i}" for leg in robot.LEGS for i in range(3))
B1_JOINTS = tuple(f"{leg}_{part}_joint" for leg in robot.LEGS for part in ("hip", "thigh", "calf"))
# z1_sdk: jointCmd[0..5] are joint1..joint6 from the base; jointCmd[6] is the gripper.
Z1_MOTORS = tuple(f"joint{i}" for i in range(1, 7))
Z1_JOINTS = robot.ARM_JOINTS
SDK_MOTORS = B1_MOTORS + Z1_MOTORS
SDK_JOINTS = B1_JOINTS + Z1_JOINTS

# Joint speed limits [rad/s] (shared/ROBOT_SPEC.md: UR-B1 URDF hip 19.69, thigh 23.32, calf 15.55;
# UR-Z1 3.1415). envs/robot.py holds no speed limits yet; these belong there.
LEG_VELOCITY = (19.69, 23.32, 15.55) * 4
ARM_VELOCITY = (3.1415,) * 6


def index_map(src: tuple[str, ...], dst: tuple[str, ...]) -> np.ndarray:
    """Indices `idx` with `vector_in_dst_order = vector_in_src_order[idx]`, matched by name.

    Raises:
      ValueError: when `dst` is not a permutation of `src` (a missing or extra joint).
    """
    if sorted(src) != sorted(dst) or len(set(src)) != len(src):
        missing, extra = sorted(set(dst) - set(src)), sorted(set(src) - set(dst))
        raise ValueError(f"joint lists differ: missing {missing}, extra {extra} (or duplicates)")
    return np.array([src.index(name) for name in dst], dtype=np.int64)


@dataclasses.dataclass(frozen=True)
class JointLimits:
    """Per policy joint: position range [rad], speed [rad/s] and torque [N m] limits."""

    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    tau_max: np.ndarray


@functools.cache
def joint_limits() -> JointLimits:
    """Limits of `envs.robot`: ranges from the MJCF, efforts from the constants."""
    model = robot.load_model("full")
    rng = np.array([model.jnt_range[model.joint(n).id] for n in POLICY_JOINTS])
    arrays = (rng[:, 0], rng[:, 1], np.array(LEG_VELOCITY + ARM_VELOCITY),
              np.array(robot.LEG_EFFORT + robot.ARM_EFFORT))  # fmt: skip
    for a in arrays:
        a.flags.writeable = False  # cached: one caller must not edit another's limits
    return JointLimits(*arrays)


def default_pose() -> np.ndarray:
    return np.array(robot.DEFAULT_LEG_POS + robot.DEFAULT_ARM_POS)


def robot_spec(
    kp: tuple[float, ...],
    kd: tuple[float, ...],
    control_dt: float,
    action_scale: tuple[float, ...] | None = None,
) -> RobotSpec:
    """The manifest's robot section for `envs.robot` with the given gains (policy order)."""
    lim = joint_limits()
    return RobotSpec(
        policy_joints=POLICY_JOINTS,
        sdk_joints=SDK_JOINTS,
        sdk_motors=SDK_MOTORS,
        policy_to_sdk=tuple(int(i) for i in index_map(POLICY_JOINTS, SDK_JOINTS)),
        default_pose=tuple(float(x) for x in default_pose()),
        action_scale=tuple(
            float(x) for x in (action_scale or robot.LEG_ACTION_SCALE + robot.ARM_ACTION_SCALE)
        ),
        q_min=tuple(float(x) for x in lim.q_min),
        q_max=tuple(float(x) for x in lim.q_max),
        dq_max=tuple(float(x) for x in lim.dq_max),
        tau_max=tuple(float(x) for x in lim.tau_max),
        kp=tuple(float(x) for x in kp),
        kd=tuple(float(x) for x in kd),
        control_dt=float(control_dt),
    )


def safety_spec(
    max_target_step: float | Sequence[float], max_tilt: float, min_base_height: float | None
) -> SafetySpec:
    """The manifest's safety section: the joint limits of `envs.robot` (the robot's own: MJCF
    ranges, rated speeds, efforts) and the exporter's thresholds (`max_target_step`: one for
    every joint, or one per joint of `POLICY_JOINTS`)."""
    lim = joint_limits()
    floats = lambda a: tuple(float(x) for x in a)  # noqa: E731
    return SafetySpec(
        q_min=floats(lim.q_min), q_max=floats(lim.q_max), dq_max=floats(lim.dq_max),
        tau_max=floats(lim.tau_max),
        max_target_step=float(max_target_step) if np.ndim(max_target_step) == 0
        else floats(max_target_step),
        max_tilt=float(max_tilt),
        min_base_height=None if min_base_height is None else float(min_base_height),
    )  # fmt: skip


@dataclasses.dataclass(frozen=True)
class RobotState:
    """One measurement, policy joint order; `stamp` is the shared clock's time of receipt."""

    joint_pos: np.ndarray  # (18,) rad
    joint_vel: np.ndarray  # (18,) rad/s
    joint_tau: np.ndarray  # (18,) N m, the motors' estimate
    gripper_pos: float  # finger opening [m], 0 = closed
    base_quat: np.ndarray  # (4,) w, x, y, z: trunk orientation in the world
    base_gyro: np.ndarray  # (3,) rad/s, trunk frame
    base_acc: np.ndarray  # (3,) m/s^2, trunk frame (includes gravity)
    foot_contact: np.ndarray  # (4,) bool, FR FL RR RL
    stamp: float  # s, clock time when the driver got this state
    tick: int  # the robot's own counter; repeats when no new state arrived
    # State-estimator outputs, world frame; None where the driver has no estimator. The WBC
    # needs both (its command frame sits a fixed height above the ground, so the EE observation
    # needs the trunk height; its root velocity is the world linear velocity), and no Unitree
    # SDK packet carries them: the sim driver reports ground truth, the stub driver takes them
    # from an estimator it is given (in tests the fake robot process stands in for one).
    base_pos: np.ndarray | None = None  # (3,) m, trunk position; z is the height above the ground
    base_lin_vel: np.ndarray | None = None  # (3,) m/s, trunk linear velocity


@dataclasses.dataclass(frozen=True)
class JointCommand:
    """Per-joint PD command, policy order: tau = kp (q - q_m) + kd (dq - dq_m) + tau_ff."""

    q: np.ndarray  # (18,) rad
    dq: np.ndarray  # (18,) rad/s
    kp: np.ndarray  # (18,) N m / rad
    kd: np.ndarray  # (18,) N m s / rad
    tau: np.ndarray  # (18,) N m feed-forward
    gripper: float  # finger opening target [m]

    def __post_init__(self):
        n = len(POLICY_JOINTS)
        for name in ("q", "dq", "kp", "kd", "tau"):
            if np.shape(getattr(self, name)) != (n,):
                raise ValueError(f"JointCommand.{name} must have shape ({n},)")


class Driver(Protocol):
    """A robot: read the latest state, latch a command, advance one control period."""

    def observe(self) -> RobotState: ...

    def send(self, cmd: JointCommand) -> None: ...

    def step(self) -> None:
        """Sim: integrate physics for one control period. Stubs: exchange the SDK packets."""
        ...

    def close(self) -> None: ...
