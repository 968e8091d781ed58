"""The robot: B1-class quadruped + Z1-class arm. Every name, default pose, limit and gain lives here.

Code looks ids up by these names (`model.site(EE_SITE).id`); nothing else in the repo hardcodes an
index. Figures come from ../shared/ROBOT_SPEC.md (sources cited in `assets/b1z1.xml`).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

ASSETS = Path(__file__).parent / "assets"
ROBOT_XML = ASSETS / "b1z1.xml"

ROOT_JOINT = "root"
TRUNK_BODY = "trunk"
LEGS = ("FR", "FL", "RR", "RL")
LEG_JOINTS = tuple(f"{leg}_{part}_joint" for leg in LEGS for part in ("hip", "thigh", "calf"))
ARM_JOINTS = (
    "z1_waist",
    "z1_shoulder",
    "z1_elbow",
    "z1_wrist_angle",
    "z1_forearm_roll",
    "z1_wrist_rotate",
)
FINGER_JOINTS = ("finger_left", "finger_right")
LEG_ACTUATORS = tuple(f"{leg}_{part}" for leg in LEGS for part in ("hip", "thigh", "calf"))
ARM_ACTUATORS = ARM_JOINTS
GRIPPER_ACTUATOR = "gripper"
FEET = tuple(f"{leg}_foot" for leg in LEGS)  # geom and site names
KNEES = tuple(f"{leg}_knee" for leg in LEGS)  # sites at the calf joints
ARM_PROBES = ("elbow_probe", "forearm_probe", "gripper_probe")  # spheres for self-collision checks
EE_SITE = "ee"
ARM_BASE_SITE = "arm_base"
IMU_SITE = "imu"
HEAD_CAMERA = "head_cam"
WRIST_CAMERA = "wrist_cam"
FLOOR_GEOM = "floor"
HOME_KEY = "home"

FOOT_RADIUS = 0.04  # [VBC] foot sphere
GRIPPER_OPEN = 0.04  # finger travel [m]; 0 = closed
# Half extents of the trunk collision box [VBC] 0.647 x 0.3 x 0.15.
TRUNK_HALF_EXTENTS = (0.3235, 0.15, 0.075)
# The thigh collision box [VBC] 0.35 x 0.05 x 0.08, in the thigh frame (the XML's euler turns its
# long side along -z): centre (0, 0, -0.175), half extents (0.04, 0.025, 0.175).
THIGH_HALF_EXTENTS = (0.04, 0.025, 0.175)
THIGH_CLEARANCE = 0.003  # [m] margin of the kinematic trunk-thigh check (`thigh_inner_face_points`)


def thigh_inner_face_points() -> np.ndarray:
    """(4, 12, 3) points in each thigh's frame (LEGS order) on the upper part of the box face that
    looks towards the body centre line: where the thigh box meets the trunk box when the hip
    abducts (C MuJoCo contacts at the trunk's top front corners from ~0.45 rad). With the shipped
    WBC holding 7 EE targets in a full-collision scene (7 x 150 control steps x 4 legs = 4200
    leg-steps), points within `THIGH_CLEARANCE` of the trunk box flagged all 999 contact steps and
    360 of the 3201 steps without contact; with no clearance, 858 contact steps and none without."""
    hx, hy, _ = THIGH_HALF_EXTENTS
    grid = [(x, z) for x in (-hx, 0.0, hx) for z in (0.0, -0.03, -0.06, -0.09)]
    inner = {leg: hy if leg[1] == "R" else -hy for leg in LEGS}  # right legs: +y is inwards
    return np.array([[[x, inner[leg], z] for x, z in grid] for leg in LEGS])


# Default pose [VBC-cfg] (wrist_rotate 0 for the parallel gripper, see the XML keyframe).
DEFAULT_LEG_POS = (-0.2, 0.8, -1.5, 0.2, 0.8, -1.5, -0.2, 0.8, -1.5, 0.2, 0.8, -1.5)
DEFAULT_ARM_POS = (0.0, 1.48, -0.63, -0.84, 0.0, 0.0)
# Trunk height where the PD stand settles with the default gains (measured, C MuJoCo, 5 s).
STANDING_HEIGHT = 0.46
# [VBC-cfg] action scale: target = default + scale * action.
LEG_ACTION_SCALE = (0.4, 0.45, 0.45) * 4
# VBC zeroes the distal arm joints' action scale (it drives them by IK); a whole-body policy that
# tracks 6-DoF EE orientation needs them, so they get a moderate scale.
ARM_ACTION_SCALE = (2.1, 0.6, 0.6, 0.6, 0.6, 0.6)
# [VBC] effort limits, used by the torque cost.
LEG_EFFORT = (91.0035, 93.33, 140.0) * 4
ARM_EFFORT = (30.0, 60.0, 30.0, 30.0, 30.0, 30.0)


@dataclasses.dataclass(frozen=True)
class SolverSettings:
    """MuJoCo solver settings; `fast()` is what training uses (see docs/notes/solver-settings.md)."""

    iterations: int = 50
    ls_iterations: int = 20

    @classmethod
    def fast(cls) -> SolverSettings:
        return cls(iterations=4, ls_iterations=8)


def robot_spec(
    collisions: Literal["full", "feet"] = "full",
    *,
    floor: bool = True,
    solver: SolverSettings | None = None,
) -> mujoco.MjSpec:
    """The robot as an editable `MjSpec`, optionally with a floor.

    Args:
      collisions: "full" keeps every primitive collision geom (scenes, grasping); "feet" keeps only
        the four foot spheres, which contact the floor only (the training env: fewer constraint rows
        in MJX, as Playground's Go1 does).
      floor: add a ground plane named FLOOR_GEOM.
      solver: solver iteration counts; defaults to MuJoCo-like accurate settings.
    """
    if collisions not in ("full", "feet"):
        raise ValueError(f"collisions must be 'full' or 'feet', got {collisions!r}")
    spec = mujoco.MjSpec.from_file(str(ROBOT_XML))
    solver = solver or SolverSettings()
    spec.option.iterations = solver.iterations
    spec.option.ls_iterations = solver.ls_iterations
    if collisions == "feet":
        for geom in spec.geoms:
            if geom.name not in FEET:
                geom.contype = 0
                geom.conaffinity = 0
            else:
                # Feet touch the floor only: contype 1 hits the floor's conaffinity 1, and their
                # conaffinity 0 keeps foot-foot pairs out.
                geom.contype = 1
                geom.conaffinity = 0
    if floor:
        spec.worldbody.add_geom(
            name=FLOOR_GEOM,
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[0, 0, 0.05],
            contype=1 if collisions == "full" else 0,
            conaffinity=1,
            rgba=[0.45, 0.5, 0.55, 1],
        )
    return spec


def load_model(
    collisions: Literal["full", "feet"] = "full",
    *,
    floor: bool = True,
    solver: SolverSettings | None = None,
) -> mujoco.MjModel:
    """Compiled robot model (see `robot_spec`)."""
    return robot_spec(collisions, floor=floor, solver=solver).compile()


def set_leg_gains(model: mujoco.MjModel, kp: float, kd: float) -> None:
    """Set the PD gains of the leg position actuators in place (host-side model edit at build time)."""
    if kp <= 0 or kd < 0:
        raise ValueError(f"leg gains must be kp > 0, kd >= 0; got kp={kp}, kd={kd}")
    for name in LEG_ACTUATORS:
        i = model.actuator(name).id
        model.actuator_gainprm[i, 0] = kp
        model.actuator_biasprm[i, 1] = -kp
        model.actuator_biasprm[i, 2] = -kd


@dataclasses.dataclass(frozen=True)
class RobotIndex:
    """Addresses into qpos/qvel/ctrl and object ids of one compiled model, looked up by name."""

    leg_qpos: np.ndarray
    leg_qvel: np.ndarray
    arm_qpos: np.ndarray
    arm_qvel: np.ndarray
    finger_qpos: np.ndarray
    leg_ctrl: np.ndarray
    arm_ctrl: np.ndarray
    gripper_ctrl: int
    root_qpos: int
    root_qvel: int
    trunk_body: int
    feet_site: np.ndarray
    feet_geom: np.ndarray
    knee_site: np.ndarray
    thigh_body: np.ndarray
    arm_probe_site: np.ndarray
    arm_probe_radius: np.ndarray
    ee_site: int
    arm_base_site: int
    imu_site: int
    link06_body: int
    arm_dof: np.ndarray  # dof addresses of the arm joints (for Jacobians)
    floor_geom: int

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> RobotIndex:
        def jq(names):
            return np.array([model.jnt_qposadr[model.joint(n).id] for n in names])

        def jv(names):
            return np.array([model.jnt_dofadr[model.joint(n).id] for n in names])

        floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
        probes = np.array([model.site(n).id for n in ARM_PROBES])
        return cls(
            leg_qpos=jq(LEG_JOINTS),
            leg_qvel=jv(LEG_JOINTS),
            arm_qpos=jq(ARM_JOINTS),
            arm_qvel=jv(ARM_JOINTS),
            finger_qpos=jq(FINGER_JOINTS),
            leg_ctrl=np.array([model.actuator(n).id for n in LEG_ACTUATORS]),
            arm_ctrl=np.array([model.actuator(n).id for n in ARM_ACTUATORS]),
            gripper_ctrl=model.actuator(GRIPPER_ACTUATOR).id,
            root_qpos=int(model.jnt_qposadr[model.joint(ROOT_JOINT).id]),
            root_qvel=int(model.jnt_dofadr[model.joint(ROOT_JOINT).id]),
            trunk_body=model.body(TRUNK_BODY).id,
            feet_site=np.array([model.site(n).id for n in FEET]),
            feet_geom=np.array([model.geom(n).id for n in FEET]),
            knee_site=np.array([model.site(n).id for n in KNEES]),
            thigh_body=np.array([model.body(f"{leg}_thigh").id for leg in LEGS]),
            arm_probe_site=probes,
            arm_probe_radius=model.site_size[probes, 0].copy(),
            ee_site=model.site(EE_SITE).id,
            arm_base_site=model.site(ARM_BASE_SITE).id,
            imu_site=model.site(IMU_SITE).id,
            link06_body=model.body("link06").id,
            arm_dof=jv(ARM_JOINTS),
            floor_geom=int(floor),
        )


def default_qpos(model: mujoco.MjModel) -> np.ndarray:
    """qpos of the HOME keyframe (standing, arm tucked, gripper open)."""
    return model.key(HOME_KEY).qpos.copy()


def default_ctrl(model: mujoco.MjModel) -> np.ndarray:
    """ctrl of the HOME keyframe."""
    return model.key(HOME_KEY).ctrl.copy()


# The robot's slice of qpos / qvel as recorded in demonstrations (`wbc.teleop.rollout`): root
# (pos 3, quat wxyz 4), legs, arm, fingers; qvel: root (world linear 3, trunk-frame angular 3),
# then the same joints.
RECORDED_QPOS = 7 + len(LEG_JOINTS) + len(ARM_JOINTS) + len(FINGER_JOINTS)  # 27
RECORDED_QVEL = 6 + len(LEG_JOINTS) + len(ARM_JOINTS) + len(FINGER_JOINTS)  # 26
PROPRIO_SIZE = 3 + len(LEG_JOINTS) + len(ARM_JOINTS) + 1  # gravity, joints, gripper opening
PROPRIO_VEL_SIZE = 3 + len(LEG_JOINTS) + len(ARM_JOINTS) + 1  # gyro, joint speeds, gripper speed


def proprio_from_qpos(qpos, qvel=None):
    """The proprioception a real robot measures, from the recorded robot qpos (and qvel).

    What an IMU and the joint encoders give, nothing from a world-frame estimator: gravity in the
    trunk frame (from the root quaternion; invariant to the root's world position and yaw), the
    12 leg and 6 arm joint angles, and the gripper opening (the left finger: the two fingers are
    coupled by an equality, and the robot reports one opening, `runtime.robot_io.RobotState`).
    With `qvel`, the trunk-frame angular velocity (a gyro), the joint speeds and the gripper
    speed follow; the root's world linear velocity is left out (it needs an estimator).

    Works on numpy and jax arrays alike (indexing and arithmetic only, then one concatenate from
    the input's own array namespace), so training, export and runtime share it.

    Args:
      qpos: (..., RECORDED_QPOS) root pos, root quat (w, x, y, z), legs, arm, fingers.
      qvel: optional (..., RECORDED_QVEL) root linear, root angular (trunk frame), joints.

    Returns:
      (..., PROPRIO_SIZE) or, with qvel, (..., PROPRIO_SIZE + PROPRIO_VEL_SIZE).
    """
    xp = _namespace(qpos)
    qpos = xp.asarray(qpos)
    if qpos.shape[-1] != RECORDED_QPOS:
        raise ValueError(
            f"proprio_from_qpos: qpos must be (..., {RECORDED_QPOS}) (root 7, legs "
            f"{len(LEG_JOINTS)}, arm {len(ARM_JOINTS)}, fingers {len(FINGER_JOINTS)}), "
            f"got shape {qpos.shape}"
        )
    if qvel is not None:
        qvel = xp.asarray(qvel)
        if qvel.shape[-1] != RECORDED_QVEL or qvel.shape[:-1] != qpos.shape[:-1]:
            raise ValueError(
                f"proprio_from_qpos: qvel must be (..., {RECORDED_QVEL}) with qpos's leading "
                f"dims {qpos.shape[:-1]}, got shape {qvel.shape}"
            )
    w, x, y, z = (qpos[..., 3 + i] for i in range(4))
    n2 = w * w + x * x + y * y + z * z  # unnormalised quaternions rotate by q / |q|
    # Gravity (0, 0, -1) in the trunk frame: minus the third row of R(q).
    gravity = [
        -2.0 * (x * z - w * y) / n2,
        -2.0 * (y * z + w * x) / n2,
        -(1.0 - 2.0 * (x * x + y * y) / n2),
    ]
    joints = qpos[..., 7 : 7 + len(LEG_JOINTS) + len(ARM_JOINTS) + 1]  # legs, arm, left finger
    parts = [xp.stack(gravity, axis=-1), joints]
    if qvel is not None:
        parts.append(qvel[..., 3 : 6 + len(LEG_JOINTS) + len(ARM_JOINTS) + 1])
    return xp.concatenate(parts, axis=-1)


def _namespace(x):
    """The array API namespace of `x` (jax.numpy for jax arrays and tracers), numpy otherwise."""
    get = getattr(x, "__array_namespace__", None)
    return get() if get is not None else np


HAND_SIZE = 3  # `hand_position`'s width


@functools.lru_cache(maxsize=1)
def arm_chain() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trunk -> EE site chain of the robot model as constants: (offsets (n + 1, 3) [m] of
    each arm body from its parent, then of the EE site from the last body; joint axes (n, 3);
    the chain's joints' indices into the recorded qpos (n,)).

    Raises:
      ValueError: a body or site of the chain with a rotated frame or an offset hinge (the
        forward kinematics of `hand_position` assumes neither; the model has neither).
    """
    model = load_model("full")
    site = model.site(EE_SITE)
    chain, b = [], int(site.bodyid[0])
    while b != model.body(TRUNK_BODY).id:
        chain.append(b)
        b = int(model.body_parentid[b])
    chain.reverse()
    offsets, axes, cols = [], [], []
    qpos_of = {n: 7 + i for i, n in enumerate((*LEG_JOINTS, *ARM_JOINTS, *FINGER_JOINTS))}
    for b in chain:
        if not np.allclose(model.body_quat[b], (1, 0, 0, 0)):
            raise ValueError(f"arm_chain: body {model.body(b).name!r} has a rotated frame")
        offsets.append(model.body_pos[b])
        for j in np.flatnonzero(model.jnt_bodyid == b):
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or np.any(model.jnt_pos[j]):
                raise ValueError(f"arm_chain: joint {model.joint(j).name!r} is no centred hinge")
            axes.append((len(offsets) - 1, model.jnt_axis[j]))
            cols.append(qpos_of[model.joint(j).name])
    if not np.allclose(site.quat, (1, 0, 0, 0)):
        raise ValueError("arm_chain: the EE site has a rotated frame")
    offsets.append(site.pos)
    if [i for i, _ in axes] != list(range(1, len(axes) + 1)):
        raise ValueError("arm_chain: expected one hinge per arm body after the arm base")
    return np.array(offsets), np.array([a for _, a in axes]), np.array(cols)


def hand_position(qpos):
    """(..., HAND_SIZE) EE-site position [m] relative to the trunk, in the trunk's yaw frame
    (gravity-aligned, heading with the trunk), from the recorded qpos (..., RECORDED_QPOS).

    What a robot knows from its joint encoders and IMU (forward kinematics of the arm, then the
    trunk's roll and pitch), so a policy may read it at deploy; in numpy or jax as the input
    (`proprio_from_qpos`'s rule), so the exported skill computes it itself.
    """
    xp = _namespace(qpos)
    qpos = xp.asarray(qpos)
    offsets, axes, cols = arm_chain()
    p = xp.zeros(qpos.shape[:-1] + (3,), qpos.dtype) + offsets[0]  # the arm base, no joint
    rot = None
    for i in range(len(axes)):
        step = xp.asarray(offsets[i + 1], qpos.dtype)
        p = p + (step if rot is None else (rot @ step[:, None])[..., 0])
        r = _axis_rotation(xp, axes[i], qpos[..., cols[i]])
        rot = r if rot is None else rot @ r
    for off in offsets[len(axes) + 1 :]:  # the gripper body and the EE site: no more joints
        p = p + (rot @ xp.asarray(off, qpos.dtype)[:, None])[..., 0]
    w, x, y, z = (qpos[..., 3 + i] for i in range(4))
    trunk = _quat_matrix(xp, w, x, y, z, w * w + x * x + y * y + z * z)  # world <- trunk
    return to_yaw_frame(qpos, (trunk @ p[..., None])[..., 0])


def to_yaw_frame(qpos, vec):
    """(..., 3) world-frame vectors `vec` in the trunk's yaw frame (gravity-aligned, heading
    with the trunk; the root quaternion of the recorded qpos (..., >= 7)); numpy or jax."""
    xp = _namespace(qpos)
    w, x, y, z = (qpos[..., 3 + i] for i in range(4))
    yaw = xp.arctan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)
    c, s = xp.cos(yaw), xp.sin(yaw)
    return xp.stack([c * vec[..., 0] + s * vec[..., 1],
                     -s * vec[..., 0] + c * vec[..., 1], vec[..., 2]], axis=-1)  # fmt: skip


# `envs.math` has both rotations, but the runtime may import no module of ours but this one
# (tests/runtime/test_imports.py), so the arm's kinematics carry their own two.
def _axis_rotation(xp, axis: np.ndarray, angle):
    """(..., 3, 3) rotation by `angle` about a unit axis (Rodrigues)."""
    c, s = xp.cos(angle), xp.sin(angle)
    ax, ay, az = (float(a) for a in axis)
    t = 1.0 - c
    rows = [
        [c + ax * ax * t, ax * ay * t - az * s, ax * az * t + ay * s],
        [ay * ax * t + az * s, c + ay * ay * t, ay * az * t - ax * s],
        [az * ax * t - ay * s, az * ay * t + ax * s, c + az * az * t],
    ]
    return xp.stack([xp.stack(r, axis=-1) for r in rows], axis=-2)


def _quat_matrix(xp, w, x, y, z, n2):
    """(..., 3, 3) rotation of the (unnormalised) quaternion (w, x, y, z) with |q|^2 = n2."""
    rows = [
        [1 - 2 * (y * y + z * z) / n2, 2 * (x * y - w * z) / n2, 2 * (x * z + w * y) / n2],
        [2 * (x * y + w * z) / n2, 1 - 2 * (x * x + z * z) / n2, 2 * (y * z - w * x) / n2],
        [2 * (x * z - w * y) / n2, 2 * (y * z + w * x) / n2, 1 - 2 * (x * x + y * y) / n2],
    ]
    return xp.stack([xp.stack(r, axis=-1) for r in rows], axis=-2)
