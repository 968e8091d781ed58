"""The whole-body command-tracking task: the environment the WBC is trained in.

The policy receives a base twist and an EE pose target and outputs joint position targets. The EE
target is expressed in the *command frame*: origin at the nominal arm-base position (trunk xy + the
arm mount offset rotated by the trunk yaw, at a fixed height above the ground), axes gravity-aligned
and following the trunk yaw. The frame does not pitch or sink with the trunk, so a target near the
ground can only be reached by pitching/lowering the body -- the whole-body behaviour (as VBC
defines its goal around a point 0.3 m ahead at a fixed height above the terrain).

Modes:
  whole_body: the policy drives legs + arm (18 actions). With `arm_prior="ik"` (default) the six
              arm actions are a residual on top of the same DLS IK the other modes use, so the
              EE tracks reachable targets from the first iteration and RL spends its samples on
              locomotion and on the body posture (pitch, height) that extends the reach;
              `arm_prior="none"` is VBC's pure-RL arm (default pose + scale * action), which
              needs billions of steps (VBC: 6.6 B) to track to a few cm.
  decoupled:  the policy drives the legs (12 actions); the arm tracks the EE target by DLS IK
              (the paper's baseline).
  arm_only:   no policy: legs hold the default stance, the arm tracks the target by DLS IK; the
              base stands still (the fixed-base workspace baseline). action_size is 0.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from envs import math as rot
from envs import rewards as R
from envs import robot
from envs.base import Observation, ObservationSpec, State
from wbc.command import Command, CommandLimits
from wbc.ik import dls_step

Mode = Literal["whole_body", "decoupled", "arm_only"]
MODES = ("whole_body", "decoupled", "arm_only")
ArmPrior = Literal["ik", "none"]
ARM_PRIORS = ("ik", "none")
# An episode ends when the trunk falls: below this height [m], or its z axis tilted more than 60
# degrees from the vertical (z axis . world z below FALL_UPRIGHT). C MuJoCo loops that report
# falls (experiments/hold_targets.py) use the same two numbers.
FALL_HEIGHT = 0.2
FALL_UPRIGHT = 0.5


@dataclasses.dataclass(frozen=True)
class RewardScales:
    """Scale per reward term (the sign is here); each term is logged as `reward/<name>`.

    Scales are per second: the env multiplies by ctrl_dt (legged_gym convention).
    """

    # Twist tracking weighted up from 1.5 / 0.8: the first H100 run (78 M steps) met the EE goal but
    # settled at ~0.2 m/s vx error, with the EE terms paying 2x what the twist terms did.
    tracking_lin_vel: float = 2.5
    tracking_ang_vel: float = 1.2
    tracking_ee_pos: float = 3.0
    # A narrow kernel on top of the wide one. The wide one (sigma 0.2 m) pays 0.95 at 1 cm and 0.90
    # at 2 cm, so cm-level sway costs almost nothing, and grasps need sub-cm. Alone (H100 run wbc-v3)
    # it met every grid target but stepped on three legs under a zero twist; with `feet_off_ground`
    # and `thigh_clearance` below (H100 run wbc-v4, the shipped checkpoint, docs/BENCHMARKS.md) the
    # robot stands still and scripted floor grasps rose from 0-1/10 (wbc-v2, all three off) to 5/10.
    tracking_ee_pos_fine: float = 2.0
    tracking_ee_ori: float = 0.6
    lin_vel_z: float = -1.0
    ang_vel_xy: float = -0.05
    orientation: float = -2.0
    base_height: float = -30.0
    action_rate: float = -0.01  # halved with torques: both grew ~2x once the policy stepped
    torques: float = -0.02
    joint_limits: float = -5.0
    feet_air_time: float = 1.0
    stand_still: float = -0.3
    # Feet in the air under a zero twist. wbc-v3 (without it) held a rear foot up and crept 0.41 m
    # in 3 s at a high EE target; `stand_still` (joint deviation) did not stop it.
    feet_off_ground: float = -1.0
    collisions: float = -2.0
    # Thighs touching the trunk box (kinematic check, `thigh_penetration`), per leg: the training
    # model has no self-contacts, and the scenes' full model stops hip abduction at ~0.45 rad
    # there, a gap that left wbc-v2 (trained without this term) 2-4 cm above floor targets.
    thigh_clearance: float = -2.0
    # World-frame EE speed^2 while the EE goal is held under a zero twist (`ee_still`). The goal's
    # frame moves with the trunk, so the tracking terms let the base sway the hand 3-6 cm in the
    # world (wbc-v4 in free air), which pushes objects before the jaws close. 0 = off (wbc-v5 and
    # older were trained without it).
    ee_still: float = 0.0
    alive: float = 0.5
    termination: float = -50.0


@dataclasses.dataclass(frozen=True)
class RewardShape:
    """Widths of the tracking kernels and targets of the shaping terms."""

    lin_vel_sigma: float = 0.25
    ang_vel_sigma: float = 0.25
    ee_pos_sigma: float = 0.2  # [m] wide enough that a 0.4 m error still has a gradient
    ee_pos_fine_sigma: float = 0.03  # [m] the narrow kernel: 0.72 at 1 cm, 0.51 at 2 cm
    ee_ori_sigma: float = 0.5  # [rad]
    pitch_weight: float = 0.1
    height_band: tuple[float, float] = (0.25, 0.56)  # [m] free crouch/stretch band of the trunk
    air_time_target: float = 0.3  # [s]
    soft_joint_limit: float = 0.95


@dataclasses.dataclass(frozen=True)
class CommandConfig:
    """Command sampling: VBC's b1z1_config ranges unless noted."""

    limits: CommandLimits = CommandLimits()
    twist_resample_seconds: float = 3.0
    zero_twist_prob: float = 0.25
    # Creep twists: with this probability a non-zero twist is redrawn with its norm (over vx, vy,
    # yaw rate) in `creep_speed`, the slow nudges an operator gives to place the base. Of the
    # uniform draws from the full ranges, 4 % have a norm below 0.3, and `stand_still` and
    # `feet_off_ground` treat a norm below 0.1 as standing: `wbc-v4` answered 0.05-0.15 m/s
    # joystick pushes by standing 6-12 cm from its goal for seconds (a ground grasp, I.D. seed 0).
    # 0 keeps the sampling of the checkpoints trained before this option.
    creep_twist_prob: float = 0.0
    creep_speed: tuple[float, float] = (0.12, 0.3)
    ee_radius: tuple[float, float] = (0.4, 0.95)
    ee_pitch: tuple[float, float] = (-1.2566, 1.0472)  # + = above the frame origin
    ee_yaw: tuple[float, float] = (-1.2, 1.2)
    ee_ori_delta: float = 0.5  # [rad] uniform roll/pitch/yaw deltas around the pointing pose
    # Top-down goals (tabletop / trash / bin grasps): with this probability a goal below
    # `top_down_max_z` (command frame) asks for the gripper pointing down, pitch drawn from
    # `top_down_pitch`, jaw yaw anywhere within +-pi/2 of the pointing yaw. The pointing pose of a
    # table-height goal is ~80 deg from top-down, outside the pointing deltas above; 0 keeps the
    # sampling of the checkpoints trained before this option (`wbc-v4` and older).
    top_down_prob: float = 0.0
    top_down_pitch: tuple[float, float] = (1.25, 1.5708)  # [rad] + = nose down
    top_down_max_z: float = 0.1  # [m]
    # Each EE trajectory closes the gripper with this probability (else opens it), so the actor
    # sees its finger state closed as well as open: with 0 (`wbc-v4` and older) the fingers were
    # always open in training, and a closing grasp is an observation the policy never met.
    gripper_close_prob: float = 0.0
    # World-fixed goals: with this probability an EE trajectory drawn while the twist is zero is
    # fixed in the world where it was drawn (`EETrajectory.world`) instead of riding with the
    # trunk, until the twist turns non-zero. The experts and a teleoperator hold grasp points in
    # the world; `wbc-v4`, trained on frame-fixed goals only, drifts ~10 cm in 6 s at zero twist
    # and misses world-held top-down targets by 8 cm median (docs/BENCHMARKS.md). 0 keeps the
    # sampling of the checkpoints trained before this option.
    world_goal_prob: float = 0.0
    ee_traj_seconds: tuple[float, float] = (1.0, 3.0)
    ee_hold_seconds: tuple[float, float] = (0.5, 2.0)
    ee_world_z: tuple[float, float] = (0.05, 1.25)  # targets from the floor to ~1.2 m shelves
    frame_height: float = 0.55  # command-frame origin above ground = nominal arm base height [m]
    frame_forward: float = 0.3  # [VBC] arm mount x on the trunk [m]

    def __post_init__(self):
        for name in (
            "ee_radius",
            "ee_traj_seconds",
            "ee_hold_seconds",
            "ee_world_z",
            "creep_speed",
        ):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"CommandConfig.{name}={lo, hi} must satisfy 0 <= lo <= hi")
        for name in (
            "zero_twist_prob",
            "top_down_prob",
            "gripper_close_prob",
            "creep_twist_prob",
            "world_goal_prob",
        ):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"CommandConfig.{name}={getattr(self, name)} not in [0, 1]")


@dataclasses.dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomisation ranges (VBC's where it has them) and pushes."""

    enabled: bool = True
    friction: tuple[float, float] = (0.4, 2.0)
    added_base_mass: tuple[float, float] = (-1.0, 8.0)  # [kg]
    base_com_shift: float = 0.05  # [m] per axis
    motor_strength: tuple[float, float] = (0.85, 1.15)
    kp_factor: tuple[float, float] = (0.9, 1.1)
    kd_factor: tuple[float, float] = (0.8, 1.2)
    push_seconds: float = 8.0  # [VBC] push every 8 s
    push_velocity: float = 0.5  # [VBC] <= 0.5 m/s
    # A steady external force on the hand (link06), redrawn with each EE trajectory: with
    # probability `ee_force_prob` a random direction and a magnitude up to `ee_force_max` [N], else
    # none. The hand meets tables, floors and objects while grasping, and a policy that never felt a
    # force there walks its base away under the IK arm's wound-up push. 0 (the default) trains as
    # `wbc-v5` and older did.
    ee_force_max: float = 0.0
    ee_force_prob: float = 0.5

    def __post_init__(self):
        if self.ee_force_max < 0:
            raise ValueError(f"RandomizationConfig.ee_force_max={self.ee_force_max} must be >= 0")
        if not 0.0 <= self.ee_force_prob <= 1.0:
            raise ValueError(
                f"RandomizationConfig.ee_force_prob={self.ee_force_prob} not in [0, 1]"
            )


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """The WBC training task. Defaults are the full task; `.smoke()` is tiny for tests."""

    mode: Mode = "whole_body"
    ctrl_dt: float = 0.02  # 50 Hz policy [VBC]
    sim_dt: float = 0.005  # [VBC] sim dt, 4 substeps
    episode_seconds: float = 20.0
    solver: robot.SolverSettings = robot.SolverSettings.fast()
    leg_kp: float = 300.0
    leg_kd: float = 6.0
    obs_history: int = 3  # actor sees this many stacked frames
    obs_noise: float = 1.0  # scale of the per-channel noise levels
    init_height: float = 0.48
    ik_damping: float = 0.05  # [VBC] lambda
    ik_gain: float = 0.3  # fraction of the DLS step applied per control step (integral action)
    arm_prior: ArmPrior = "ik"  # whole_body arm: IK + residual ("ik") or pure RL ("none")
    arm_residual_scale: float = 0.3  # [rad] per unit action of the whole_body arm residual
    reward: RewardScales = RewardScales()
    shape: RewardShape = RewardShape()
    command: CommandConfig = CommandConfig()
    randomization: RandomizationConfig = RandomizationConfig()

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"TaskConfig.mode={self.mode!r}; expected one of {MODES}")
        if self.sim_dt <= 0 or self.ctrl_dt <= 0:
            raise ValueError("TaskConfig.sim_dt and ctrl_dt must be > 0")
        ratio = self.ctrl_dt / self.sim_dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"ctrl_dt={self.ctrl_dt} must be a positive multiple of sim_dt={self.sim_dt}"
            )
        if self.arm_prior not in ARM_PRIORS:
            raise ValueError(
                f"TaskConfig.arm_prior={self.arm_prior!r}; expected one of {ARM_PRIORS}"
            )
        if self.arm_residual_scale < 0:
            raise ValueError(
                f"TaskConfig.arm_residual_scale={self.arm_residual_scale} must be >= 0"
            )
        if self.obs_history < 1:
            raise ValueError(f"TaskConfig.obs_history={self.obs_history} must be >= 1")
        if self.episode_seconds < self.ctrl_dt:
            raise ValueError("TaskConfig.episode_seconds must cover at least one control step")

    def with_arm_residual_gain(self, gain: float) -> TaskConfig:
        """This config with the whole_body arm residual scaled by `gain` at deploy (1: as
        trained; 0: the arm IK prior alone under the policy's legs). The policy's observations do
        not depend on the scale, so a trained policy runs unchanged on the result.

        Raises:
          ValueError: `gain` is negative or not finite, or it is not 1 and the arm has no IK
            prior (`arm_prior="none"`: the action is the whole arm target, not a residual).
        """
        if not math.isfinite(gain) or gain < 0:
            raise ValueError(f"arm_residual_gain must be >= 0, got {gain}")
        if gain == 1.0:
            return self
        if self.arm_prior != "ik":
            raise ValueError(
                f"arm_residual_gain={gain} needs an IK arm prior; this policy's arm is "
                f"arm_prior={self.arm_prior!r} (its action is the whole arm target, not a residual)"
            )
        return dataclasses.replace(self, arm_residual_scale=self.arm_residual_scale * gain)

    @property
    def n_substeps(self) -> int:
        return int(round(self.ctrl_dt / self.sim_dt))

    @property
    def episode_length(self) -> int:
        return int(round(self.episode_seconds / self.ctrl_dt))

    def smoke(self) -> TaskConfig:
        return dataclasses.replace(self, episode_seconds=2.0)


def reward_term_names() -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(RewardScales))


def command_frame(
    base_pos: jax.Array, yaw: jax.Array, cfg: CommandConfig
) -> tuple[jax.Array, jax.Array]:
    """The command frame for a trunk at `base_pos` (3,) with heading `yaw` ().

    Returns:
      (origin (3,), rotation (3, 3) frame -> world): the nominal arm base, `cfg.frame_forward`
      ahead of the trunk along its heading, `cfg.frame_height` above the floor; yaw-only axes.
    """
    frame_rot = rot.yaw_mat(yaw)
    origin = jnp.concatenate(
        [base_pos[:2] + frame_rot[:2, 0] * cfg.frame_forward, jnp.array([cfg.frame_height])]
    )
    return origin, frame_rot


@struct.dataclass
class EETrajectory:
    """A smooth EE goal: interpolate from start to goal over `duration`, then hold.

    Start and goal are in the command frame the trajectory was drawn in (`anchor_origin`,
    `anchor_yaw`). A frame-fixed trajectory (`world` false) is commanded in whatever frame the
    trunk is in now, so it moves with the base; a world-fixed one (`CommandConfig.world_goal_prob`)
    stays where it was drawn in the world and is re-expressed in the current frame each step, as a
    teleoperator holds a hand on an object while the robot under it sways."""

    start_pos: jax.Array  # (3,) command frame
    start_quat: jax.Array  # (4,)
    goal_pos: jax.Array
    goal_quat: jax.Array
    duration: jax.Array  # () [s]
    hold: jax.Array  # () [s]
    t: jax.Array  # () time since start [s]
    anchor_origin: jax.Array  # (3,) world origin of the frame it was drawn in
    anchor_yaw: jax.Array  # () heading of that frame [rad]
    world: jax.Array  # () bool: fixed in the world

    def current(self) -> tuple[jax.Array, jax.Array]:
        """(pos, quat) along the path, in the frame it was drawn in."""
        a = jnp.clip(self.t / self.duration, 0.0, 1.0)
        a = a * a * (3 - 2 * a)  # smoothstep: zero velocity at both ends
        pos = self.start_pos + a * (self.goal_pos - self.start_pos)
        return pos, rot.slerp(self.start_quat, self.goal_quat, a)

    def in_frame(self, origin: jax.Array, yaw: jax.Array) -> tuple[jax.Array, jax.Array]:
        """The command now, in the current command frame (`origin` (3,), heading `yaw`)."""
        pos, quat = self.current()
        wpos, wquat = _reframe(pos, quat, self.anchor_origin, self.anchor_yaw, origin, yaw)
        return jnp.where(self.world, wpos, pos), jnp.where(self.world, wquat, quat)

    def rebased(self, origin: jax.Array, yaw: jax.Array) -> EETrajectory:
        """The same path re-expressed in the frame (`origin`, `yaw`), frame-fixed from now on.
        Rigid maps commute with lerp and slerp, so the command does not jump."""

        def move(pos, quat):
            return _reframe(pos, quat, self.anchor_origin, self.anchor_yaw, origin, yaw)

        start_pos, start_quat = move(self.start_pos, self.start_quat)
        goal_pos, goal_quat = move(self.goal_pos, self.goal_quat)
        return self.replace(
            start_pos=start_pos,
            start_quat=start_quat,
            goal_pos=goal_pos,
            goal_quat=goal_quat,
            anchor_origin=origin,
            anchor_yaw=yaw,
            world=jnp.zeros_like(self.world),
        )


def _reframe(pos, quat, from_origin, from_yaw, to_origin, to_yaw) -> tuple[jax.Array, jax.Array]:
    """A pose in the yaw-only frame (from_origin, from_yaw) -> the same world pose in (to_*)."""
    to_rot = rot.yaw_mat(to_yaw)
    world = from_origin + rot.yaw_mat(from_yaw) @ pos
    turn = rot.rpy_to_quat(jnp.stack([jnp.zeros(()), jnp.zeros(()), from_yaw - to_yaw]))
    return to_rot.T @ (world - to_origin), rot.quat_mul(turn, quat)


@struct.dataclass
class WBCInfo:
    """Typed task carry."""

    command: Command
    ee_traj: EETrajectory
    twist_timer: jax.Array  # () [s] until the next twist resample
    last_action: jax.Array  # (action_size,)
    arm_ik: jax.Array  # (6,) integral state of the arm IK (targets before any policy residual)
    feet_air_time: jax.Array  # (4,)
    last_contact: jax.Array  # (4,)
    history: jax.Array  # (obs_history, frame_size)
    step: jax.Array  # () int
    push_timer: jax.Array  # () [s]
    ee_force: jax.Array  # (3,) [N] world-frame force on the hand (RandomizationConfig)
    key: jax.Array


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


def _depth_in_trunk(points, base_pos, base_rot, inflate) -> jax.Array:
    """Depth [m] of world `points` (..., 3) inside the trunk collision box grown by `inflate`
    (a scalar or broadcastable to (..., 3)); > 0 inside. The trunk's pose is `base_pos`, `base_rot`."""
    local = (points - base_pos) @ base_rot
    half = jnp.asarray(robot.TRUNK_HALF_EXTENTS) + inflate
    return jnp.min(half - jnp.abs(local), axis=-1)


class WholeBodyEnv:
    """MJX whole-body env. Pure: `reset(key)`, `step(state, action)`; vmapped by envs.wrappers."""

    def __init__(self, cfg: TaskConfig = TaskConfig()):
        self.cfg = cfg
        mj_model = robot.load_model("feet", solver=cfg.solver)
        mj_model.opt.timestep = cfg.sim_dt
        robot.set_leg_gains(mj_model, cfg.leg_kp, cfg.leg_kd)
        self.mj_model = mj_model
        self._mjx_model = mjx.put_model(mj_model)
        self.idx = robot.RobotIndex.from_model(mj_model)
        idx = self.idx
        self._thigh_points = robot.thigh_inner_face_points().astype(np.float32)
        self._qpos0 = jnp.asarray(robot.default_qpos(mj_model))
        self._ctrl0 = jnp.asarray(robot.default_ctrl(mj_model))
        self._default_leg = jnp.asarray(robot.DEFAULT_LEG_POS)
        self._default_arm = jnp.asarray(robot.DEFAULT_ARM_POS)
        leg_range = mj_model.jnt_range[[mj_model.joint(n).id for n in robot.LEG_JOINTS]]
        arm_range = mj_model.jnt_range[[mj_model.joint(n).id for n in robot.ARM_JOINTS]]
        self._joint_lo = jnp.asarray(np.concatenate([leg_range[:, 0], arm_range[:, 0]]))
        self._joint_hi = jnp.asarray(np.concatenate([leg_range[:, 1], arm_range[:, 1]]))
        self._effort = jnp.asarray(robot.LEG_EFFORT + robot.ARM_EFFORT)
        self._action_scale = jnp.asarray(robot.LEG_ACTION_SCALE + robot.ARM_ACTION_SCALE)
        self._joint_ctrl = jnp.asarray(np.concatenate([idx.leg_ctrl, idx.arm_ctrl]))
        self._nominal = nominal_parameters(mj_model, idx)
        self._data0 = mjx.make_data(mj_model)
        # One jitted forward (eager MJX dispatches op by op: minutes on a small CPU).
        self._data_fwd = jax.jit(mjx.forward)(self._mjx_model, self._data0)
        self._check_contact_layout()
        # Sizes by abstract evaluation: nothing is computed or compiled.
        kin = jax.eval_shape(self._kinematics, self._mjx_model, self._data_fwd)
        parts = self._dummy_info_parts()
        self._frame_size = jax.eval_shape(self._frame, kin, parts).shape[0]
        self._critic_size = jax.eval_shape(
            self._privileged, self._mjx_model, self._data_fwd, kin, parts
        ).shape[0]

    # ----- protocol -------------------------------------------------------------------------
    @property
    def mjx_model(self) -> mjx.Model:
        return self._mjx_model

    @property
    def action_size(self) -> int:
        return {"whole_body": 18, "decoupled": 12, "arm_only": 0}[self.cfg.mode]

    @property
    def observation_spec(self) -> ObservationSpec:
        return ObservationSpec(
            actor=self._frame_size * self.cfg.obs_history,
            critic=self._frame_size + self._critic_size,
        )

    @property
    def episode_length(self) -> int:
        return self.cfg.episode_length

    def reset(self, key: jax.Array) -> State:
        return self.reset_with_model(self._mjx_model, key)

    def step(self, state: State, action: jax.Array) -> State:
        return self.step_with_model(self._mjx_model, state, action)

    # ----- reset ----------------------------------------------------------------------------
    def reset_with_model(self, model: mjx.Model, key: jax.Array) -> State:
        cfg = self.cfg
        key, k_yaw, k_q, k_cmd, k_ee, k_push = jax.random.split(key, 6)
        yaw = jax.random.uniform(k_yaw, (), minval=-jnp.pi, maxval=jnp.pi)
        qpos = self._qpos0
        qpos = qpos.at[2].set(cfg.init_height)
        qpos = qpos.at[3:7].set(rot.rpy_to_quat(jnp.array([0.0, 0.0, 1.0]) * yaw))
        joint_noise = jax.random.uniform(k_q, (18,), minval=-0.1, maxval=0.1)
        qpos = qpos.at[self.idx.leg_qpos].add(joint_noise[:12])
        qpos = qpos.at[self.idx.arm_qpos].add(joint_noise[12:] * 0.5)
        data = self._data0.replace(
            qpos=qpos, qvel=jnp.zeros_like(self._data0.qvel), ctrl=self._ctrl0
        )
        data = mjx.forward(model, data)
        kin = self._kinematics(model, data)
        twist = self._sample_twist(k_cmd)
        ee_traj = self._sample_ee_traj(
            k_ee, kin.ee_pos_frame, rot.mat_to_quat(kin.ee_rot_frame), kin, twist
        )
        ee_pos, ee_quat = ee_traj.in_frame(kin.frame_origin, kin.yaw)
        gripper = self._sample_gripper(k_ee)
        command = Command(base_twist=twist, ee_pos=ee_pos, ee_quat=ee_quat, gripper=gripper)
        info = WBCInfo(
            command=command,
            ee_traj=ee_traj,
            twist_timer=jnp.asarray(cfg.command.twist_resample_seconds),
            last_action=jnp.zeros(self.action_size),
            arm_ik=qpos[self.idx.arm_qpos],
            feet_air_time=jnp.zeros(4),
            last_contact=jnp.ones(4),
            history=jnp.zeros((cfg.obs_history, self._frame_size)),
            step=jnp.zeros((), jnp.int32),
            push_timer=jax.random.uniform(k_push, (), maxval=cfg.randomization.push_seconds),
            ee_force=self._sample_ee_force(k_ee),
            key=key,
        )
        frame = self._frame(kin, (command, info.last_action))
        info = info.replace(history=jnp.broadcast_to(frame, info.history.shape))
        obs = self._observation(model, data, kin, info, frame, noise_key=None)
        zero = jnp.zeros(())
        metrics = self._zero_metrics()
        return State(
            data=data, obs=obs, reward=zero, done=zero, truncated=zero, info=info, metrics=metrics
        )

    # ----- step -----------------------------------------------------------------------------
    def step_with_model(self, model: mjx.Model, state: State, action: jax.Array) -> State:
        cfg = self.cfg
        info: WBCInfo = state.info
        key, k_push, k_twist, k_ee, k_noise = jax.random.split(info.key, 5)
        action = jnp.clip(action, -10.0, 10.0)
        data = state.data
        kin0 = self._kinematics(model, data)
        targets, arm_ik = self.joint_targets(model, data, kin0, info.command, info.arm_ik, action)
        gripper_target = robot.GRIPPER_OPEN * (1.0 - jnp.clip(info.command.gripper, 0.0, 1.0))
        ctrl = (
            data.ctrl.at[self._joint_ctrl]
            .set(targets)
            .at[self.idx.gripper_ctrl]
            .set(gripper_target)
        )
        data = self._maybe_push(data, info, k_push)
        data = self._apply_ee_force(data, info)
        data = data.replace(ctrl=ctrl)
        data = self.physics(model, data)
        kin = self._kinematics(model, data)

        # Feet air time (legged_gym): contact filtered over two steps against flicker.
        contact = kin.foot_contact
        contact_filt = jnp.maximum(contact, info.last_contact)
        first_contact = (info.feet_air_time > 0) * contact_filt
        air_time = info.feet_air_time + cfg.ctrl_dt

        moving = (jnp.linalg.norm(info.command.base_twist) > 0.1).astype(jnp.float32)
        fell = (kin.gravity_body[2] > -FALL_UPRIGHT) | (kin.base_pos[2] < FALL_HEIGHT)
        self_collision = jnp.any(kin.penetration[: len(robot.ARM_PROBES)] > 0)
        bad = ~jnp.all(jnp.isfinite(data.qpos)) | ~jnp.all(jnp.isfinite(data.qvel))
        terminated = fell | self_collision | bad
        step = info.step + 1
        truncated = (step >= cfg.episode_length) & ~terminated
        done = (terminated | truncated).astype(jnp.float32)

        terms = self._reward_terms(
            kin,
            kin0,
            info,
            action,
            data,
            air_time,
            first_contact,
            moving,
            terminated.astype(jnp.float32),
        )
        reward = (
            sum(getattr(cfg.reward, name) * terms[name] for name in reward_term_names())
            * cfg.ctrl_dt
        )
        reward = jnp.where(bad, 0.0, reward)

        # Commands advance after the transition that was scored against them.
        command, ee_traj, twist_timer, ee_force = self._advance_commands(info, kin, k_twist, k_ee)
        last_action = action
        frame = self._frame(kin, (command, last_action))
        history = jnp.concatenate([info.history[1:], frame[None]], axis=0)
        new_info = info.replace(
            command=command,
            ee_traj=ee_traj,
            twist_timer=twist_timer,
            last_action=last_action,
            arm_ik=arm_ik,
            feet_air_time=air_time * (1 - contact_filt),
            last_contact=contact,
            history=history,
            step=step,
            push_timer=jnp.where(
                info.push_timer <= 0, cfg.randomization.push_seconds, info.push_timer - cfg.ctrl_dt
            ),
            ee_force=ee_force,
            key=key,
        )
        obs = self._observation(model, data, kin, new_info, frame, noise_key=k_noise)
        metrics = {f"reward/{k}": v for k, v in terms.items()}
        metrics.update(self._tracking_metrics(kin, info.command))
        metrics["term/fall"] = fell.astype(jnp.float32)
        metrics["term/self_collision"] = self_collision.astype(jnp.float32)
        # Sanitise so a diverged env resets cleanly instead of poisoning the batch.
        data = jax.tree_util.tree_map(
            lambda x: (
                jnp.where(bad, jnp.zeros_like(x), x) if jnp.issubdtype(x.dtype, jnp.floating) else x
            ),
            data,
        )
        return State(
            data=data,
            obs=obs,
            reward=reward,
            done=done,
            truncated=truncated.astype(jnp.float32),
            info=new_info,
            metrics=metrics,
        )

    # ----- pieces ---------------------------------------------------------------------------
    def physics(self, model: mjx.Model, data: mjx.Data) -> mjx.Data:
        """One control step of physics: `n_substeps` MJX steps at the targets already in ctrl."""
        return jax.lax.fori_loop(0, self.cfg.n_substeps, lambda _, d: mjx.step(model, d), data)

    def joint_targets(
        self, model, data, kin: Kinematics, command: Command, arm_ik: jax.Array, action
    ) -> tuple[jax.Array, jax.Array]:
        """(18,) leg + arm position targets for the mode, and the next arm IK state (6,).

        IK increments accumulate on the previous IK targets, not on the measured joints: that is
        integral action, which removes the steady-state sag of the position servos under gravity.
        The whole_body residual is added after the integrator, so it never winds it up.
        """
        cfg = self.cfg
        if cfg.mode != "whole_body" or cfg.arm_prior == "ik":
            step = cfg.ik_gain * self._ik_delta(model, data, kin, command)
            arm_ik = jnp.clip(arm_ik + step, self._joint_lo[12:], self._joint_hi[12:])
        if cfg.mode == "whole_body":
            legs = self._default_leg + self._action_scale[:12] * action[:12]
            if cfg.arm_prior == "ik":
                arm = arm_ik + cfg.arm_residual_scale * action[12:]
            else:
                arm = self._default_arm + self._action_scale[12:] * action[12:]
        else:
            legs = self._default_leg
            if cfg.mode == "decoupled":
                legs = legs + self._action_scale[:12] * action
            arm = arm_ik
        targets = jnp.concatenate([legs, arm])
        return jnp.clip(targets, self._joint_lo, self._joint_hi), arm_ik

    def _ik_delta(self, model, data, kin: Kinematics, command: Command) -> jax.Array:
        target_pos = kin.frame_origin + kin.frame_rot @ command.ee_pos
        target_rot = kin.frame_rot @ rot.quat_to_mat(command.ee_quat)
        err = jnp.concatenate(
            [target_pos - kin.ee_pos_world, rot.rotation_error(kin.ee_rot_world, target_rot)]
        )
        jacp, jacr = mjx.jac(model, data, kin.ee_pos_world, self.idx.link06_body)
        dofs = self.idx.arm_dof
        jac = jnp.concatenate([jacp[dofs].T, jacr[dofs].T], axis=0)  # (6, 6)
        return dls_step(jac, err, self.cfg.ik_damping, max_step=0.3)

    def _maybe_push(self, data, info: WBCInfo, key) -> mjx.Data:
        cfg = self.cfg.randomization
        if not cfg.enabled or cfg.push_velocity <= 0:
            return data
        push = jax.random.uniform(key, (2,), minval=-cfg.push_velocity, maxval=cfg.push_velocity)
        push = jnp.where(info.push_timer <= 0, push, 0.0)
        i = self.idx.root_qvel
        return data.replace(qvel=data.qvel.at[i : i + 2].add(push))

    @property
    def _ee_force_on(self) -> bool:
        cfg = self.cfg.randomization
        return cfg.enabled and cfg.ee_force_max > 0

    def _apply_ee_force(self, data, info: WBCInfo) -> mjx.Data:
        if not self._ee_force_on:  # the force is always zero: leave xfrc_applied alone
            return data
        return data.replace(
            xfrc_applied=data.xfrc_applied.at[self.idx.link06_body, :3].set(info.ee_force)
        )

    def _kinematics(self, model, data) -> Kinematics:
        idx, c = self.idx, self.cfg.command
        base_pos = data.qpos[idx.root_qpos : idx.root_qpos + 3]
        quat = data.qpos[idx.root_qpos + 3 : idx.root_qpos + 7]
        base_rot = rot.quat_to_mat(quat)
        yaw = rot.yaw_of(quat)
        frame_origin, frame_rot = command_frame(base_pos, yaw, c)
        v_world = data.qvel[idx.root_qvel : idx.root_qvel + 3]
        w_body = data.qvel[idx.root_qvel + 3 : idx.root_qvel + 6]  # free joint: angular in body
        feet_pos = data.site_xpos[idx.feet_site]
        foot_contact = (feet_pos[:, 2] - robot.FOOT_RADIUS < 0.01).astype(jnp.float32)
        ee_pos_world = data.site_xpos[idx.ee_site]
        ee_rot_world = data.site_xmat[idx.ee_site].reshape(3, 3)
        # Collisions with feet-only contacts are detected geometrically: arm probes inside the
        # (inflated) trunk box = self-collision; knees, trunk or gripper at the floor.
        probes = data.site_xpos[idx.arm_probe_site]
        inside = _depth_in_trunk(probes, base_pos, base_rot, idx.arm_probe_radius[:, None])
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
        thigh_pts = jnp.einsum("lij,lkj->lki", thigh_rot, self._thigh_points)
        thigh_pts = thigh_pts + data.xpos[idx.thigh_body][:, None]
        thigh_penetration = jnp.max(
            _depth_in_trunk(thigh_pts, base_pos, base_rot, robot.THIGH_CLEARANCE), axis=-1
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

    def _frame(self, kin: Kinematics, parts) -> jax.Array:
        """One actor observation frame (proprioception + commands), unnoised."""
        command, last_action = parts
        ee_rot = rot.quat_to_mat(command.ee_quat)
        return jnp.concatenate(
            [
                kin.gravity_body,
                kin.ang_vel_body * 0.25,
                kin.leg_q - self._default_leg,
                kin.arm_q - self._default_arm,
                kin.leg_qd * 0.05,
                kin.arm_qd * 0.05,
                jnp.atleast_1d(kin.finger_q / robot.GRIPPER_OPEN),
                kin.foot_contact,
                last_action,
                command.base_twist,
                command.ee_pos,
                ee_rot[:, :2].reshape(-1),  # 6-D rotation representation
            ]
        )

    def _observation(self, model, data, kin, info: WBCInfo, frame, noise_key) -> Observation:
        actor = info.history.reshape(-1)
        if noise_key is not None and self.cfg.obs_noise > 0:
            actor = actor + self._noise(noise_key, info.history.shape).reshape(-1)
        critic = jnp.concatenate([frame, self._privileged(model, data, kin, (info.command, None))])
        return Observation(actor=actor, critic=critic)

    def _noise(self, key, shape) -> jax.Array:
        """Uniform noise per channel of the frame layout (legged_gym-like levels)."""
        n = self.action_size
        levels = jnp.concatenate(
            [
                jnp.full(3, 0.05),
                jnp.full(3, 0.2 * 0.25),
                jnp.full(18, 0.01),
                jnp.full(18, 1.5 * 0.05),
                jnp.zeros(1 + 4 + n + 3 + 3 + 6),
            ]
        )
        return self.cfg.obs_noise * levels * jax.random.uniform(key, shape, minval=-1.0, maxval=1.0)

    def _privileged(self, model, data, kin: Kinematics, parts) -> jax.Array:
        """Sim-only state for the critic: true velocity, height, DR parameters, contact forces."""
        command = parts[0]
        nom, idx = self._nominal, self.idx
        leg0 = idx.leg_ctrl[0]
        foot_force = self._foot_forces(data)
        return jnp.concatenate(
            [
                kin.lin_vel_yaw,
                jnp.atleast_1d(kin.base_pos[2]),
                jnp.atleast_1d(model.geom_friction[idx.feet_geom[0], 0]),
                jnp.atleast_1d(model.body_mass[idx.trunk_body] - nom["trunk_mass"]) * 0.1,
                (model.body_ipos[idx.trunk_body] - nom["trunk_ipos"]) * 10.0,
                jnp.atleast_1d(model.actuator_gainprm[leg0, 0] / nom["leg_kp"]),
                jnp.atleast_1d(model.actuator_biasprm[leg0, 2] / nom["leg_kd"]),
                jnp.atleast_1d(model.actuator_forcerange[leg0, 1] / nom["leg_force"]),
                foot_force * 0.005,
                (kin.ee_pos_frame - command.ee_pos),
                kin.penetration,
            ]
        )

    def _foot_forces(self, data) -> jax.Array:
        """(4,) normal force per foot [N] from the contact rows of the constraint solver."""
        impl = data._impl
        rows = impl.efc_force[self._contact_rows].reshape(4, -1)
        # Pyramidal cone: the normal force is the sum over the pyramid edges.
        active = (impl.contact.dist < 0.0).astype(jnp.float32)
        return jnp.sum(rows, axis=-1) * active

    def _check_contact_layout(self) -> None:
        """The feet-only model must have exactly 4 foot-floor contacts at the end of efc."""
        impl = self._data_fwd._impl
        geoms = np.asarray(impl.contact.geom)
        if geoms.shape[0] != 4 or set(geoms[:, 1].tolist()) != set(self.idx.feet_geom.tolist()):
            raise ValueError(
                f"expected exactly 4 foot-floor contacts in the training model, got geoms {geoms}"
            )
        nefc = impl.efc_force.shape[0]
        per = 4 if self.mj_model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL else 1
        self._contact_rows = np.arange(nefc - 4 * per, nefc)

    def _reward_terms(
        self, kin, kin0, info, action, data, air_time, first_contact, moving, terminated
    ):
        sh, cmd = self.cfg.shape, info.command
        # Mean EE velocity over the control step, and whether a still hand was asked for.
        ee_vel = (kin.ee_pos_world - kin0.ee_pos_world) / self.cfg.ctrl_dt
        holding = (info.ee_traj.t >= info.ee_traj.duration).astype(jnp.float32) * (1.0 - moving)
        ee_ang = rot.rotation_angle(kin.ee_rot_frame, rot.quat_to_mat(cmd.ee_quat))
        torque = data.actuator_force[self._joint_ctrl]
        q = jnp.concatenate([kin.leg_q, kin.arm_q])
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
            "action_rate": R.action_rate(action, info.last_action),
            "torques": R.torques(torque, self._effort),
            "joint_limits": R.joint_limits(q, self._joint_lo, self._joint_hi, sh.soft_joint_limit),
            "feet_air_time": R.feet_air_time(air_time, first_contact, sh.air_time_target, moving),
            "stand_still": R.stand_still(kin.leg_q - self._default_leg, moving),
            "feet_off_ground": R.feet_off_ground(kin.foot_contact, moving),
            "collisions": R.collisions(kin.penetration),
            "thigh_clearance": R.collisions(kin.thigh_penetration),
            "ee_still": R.ee_still(ee_vel, holding),
            "alive": R.alive(terminated),
            "termination": terminated,
        }

    def _tracking_metrics(self, kin: Kinematics, cmd: Command) -> dict[str, jax.Array]:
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

    def _zero_metrics(self) -> dict[str, jax.Array]:
        names = [f"reward/{n}" for n in reward_term_names()]
        names += [
            "track/ee_pos_err",
            "track/ee_ori_err_deg",
            "track/vx_err",
            "track/vy_err",
            "track/yaw_rate_err",
            "track/base_height",
            "track/ee_world_z",
            "term/fall",
            "term/self_collision",
        ]
        return {n: jnp.zeros(()) for n in names}

    # ----- commands -------------------------------------------------------------------------
    def _sample_twist(self, key) -> jax.Array:
        lim = self.cfg.command.limits
        k1, k2 = jax.random.split(key)
        lo = jnp.array([lim.vx[0], lim.vy[0], lim.yaw_rate[0]])
        hi = jnp.array([lim.vx[1], lim.vy[1], lim.yaw_rate[1]])
        twist = jax.random.uniform(k1, (3,), minval=lo, maxval=hi)
        c = self.cfg.command
        if c.creep_twist_prob > 0:  # static: off, the env step compiles as before the option
            # Keys of their own (fold_in), so the other draws match the runs without it.
            k_creep, k_speed = jax.random.split(jax.random.fold_in(key, 1))
            creep = jax.random.uniform(k_creep) < c.creep_twist_prob
            lo_s, hi_s = c.creep_speed
            speed = jax.random.uniform(k_speed, (), minval=lo_s, maxval=hi_s)
            slow = twist * speed / jnp.maximum(jnp.linalg.norm(twist), 1e-6)
            twist = jnp.where(creep, jnp.clip(slow, lo, hi), twist)
        zero = jax.random.uniform(k2) < c.zero_twist_prob
        if self.cfg.mode == "arm_only":
            zero = jnp.array(True)
        return jnp.where(zero, jnp.zeros(3), twist)

    def sample_ee_goal(self, key) -> tuple[jax.Array, jax.Array]:
        """A random EE goal (pos (3,), quat (4,)) in the command frame, VBC's spherical sampling."""
        c = self.cfg.command
        k_l, k_p, k_y, k_o = jax.random.split(key, 4)
        radius = jax.random.uniform(k_l, (), minval=c.ee_radius[0], maxval=c.ee_radius[1])
        pitch = jax.random.uniform(k_p, (), minval=c.ee_pitch[0], maxval=c.ee_pitch[1])
        yaw = jax.random.uniform(k_y, (), minval=c.ee_yaw[0], maxval=c.ee_yaw[1])
        pos = radius * jnp.array(
            [jnp.cos(pitch) * jnp.cos(yaw), jnp.cos(pitch) * jnp.sin(yaw), jnp.sin(pitch)]
        )
        z_lo, z_hi = c.ee_world_z[0] - c.frame_height, c.ee_world_z[1] - c.frame_height
        pos = pos.at[2].set(jnp.clip(pos[2], z_lo, z_hi))
        # Keys of their own (fold_in), so the pointing draws match the runs before top_down_prob.
        k_td, k_choose = jax.random.split(jax.random.fold_in(key, 1))
        top_down = (jax.random.uniform(k_choose) < c.top_down_prob) & (pos[2] < c.top_down_max_z)
        quat = jnp.where(top_down, self.top_down_quat(pos, k_td), self.pointing_quat(pos, k_o))
        return pos, quat

    def pointing_quat(self, pos: jax.Array, key: jax.Array | None = None) -> jax.Array:
        """Gripper pointing outward along the goal direction (downward for low goals) + deltas."""
        yaw = jnp.arctan2(pos[1], pos[0])
        pitch = -jnp.arctan2(pos[2], jnp.linalg.norm(pos[:2]) + 1e-6)  # + pitch = nose down
        rpy = jnp.array([0.0, jnp.clip(pitch, -1.4, 1.0), yaw])
        if key is not None:
            d = self.cfg.command.ee_ori_delta
            rpy = rpy + jax.random.uniform(key, (3,), minval=-d, maxval=d)
        return rot.rpy_to_quat(rpy)

    def top_down_quat(self, pos: jax.Array, key: jax.Array | None = None) -> jax.Array:
        """Gripper pointing (nearly) straight down over `pos`, jaws at a random yaw; without a
        key, straight down (pitch pi/2) with the jaws across the goal direction (the grid eval)."""
        if key is None:
            yaw = jnp.arctan2(pos[1], pos[0])
            return rot.rpy_to_quat(jnp.stack([jnp.zeros(()), jnp.asarray(jnp.pi / 2), yaw]))
        c = self.cfg.command
        k_p, k_y, k_r = jax.random.split(key, 3)
        pitch = jax.random.uniform(k_p, (), minval=c.top_down_pitch[0], maxval=c.top_down_pitch[1])
        yaw = jnp.arctan2(pos[1], pos[0]) + jax.random.uniform(
            k_y, (), minval=-jnp.pi / 2, maxval=jnp.pi / 2
        )
        roll = jax.random.uniform(k_r, (), minval=-0.2, maxval=0.2)
        return rot.rpy_to_quat(jnp.array([roll, pitch, yaw]))

    def _sample_ee_traj(
        self, key, start_pos, start_quat, kin: Kinematics, twist: jax.Array
    ) -> EETrajectory:
        """A new trajectory from (start_pos, start_quat) in the current command frame (`kin`),
        world-fixed with `world_goal_prob` if `twist` is zero."""
        c = self.cfg.command
        k_goal, k_d, k_h = jax.random.split(key, 3)
        goal_pos, goal_quat = self.sample_ee_goal(k_goal)
        world = jnp.zeros((), bool)
        if c.world_goal_prob > 0:  # static: off, no draw and no release step are traced
            # A key of its own (fold_in), so the other draws match the runs without it.
            u = jax.random.uniform(jax.random.fold_in(key, 4))
            world = (u < c.world_goal_prob) & jnp.all(twist == 0)
        return EETrajectory(
            anchor_origin=kin.frame_origin,
            anchor_yaw=kin.yaw,
            world=world,
            start_pos=start_pos,
            start_quat=start_quat,
            goal_pos=goal_pos,
            goal_quat=goal_quat,
            duration=jax.random.uniform(
                k_d, (), minval=c.ee_traj_seconds[0], maxval=c.ee_traj_seconds[1]
            ),
            hold=jax.random.uniform(
                k_h, (), minval=c.ee_hold_seconds[0], maxval=c.ee_hold_seconds[1]
            ),
            t=jnp.zeros(()),
        )

    def _advance_commands(self, info: WBCInfo, kin: Kinematics, k_twist, k_ee):
        cfg = self.cfg
        twist_timer = info.twist_timer - cfg.ctrl_dt
        resample = twist_timer <= 0
        twist = jnp.where(resample, self._sample_twist(k_twist), info.command.base_twist)
        twist_timer = jnp.where(resample, cfg.command.twist_resample_seconds, twist_timer)
        traj = info.ee_traj.replace(t=info.ee_traj.t + cfg.ctrl_dt)
        if cfg.command.world_goal_prob > 0:  # static, as in `_sample_ee_traj`
            # The base is told to walk: the world-fixed path rides with the trunk from here on.
            release = traj.world & jnp.any(twist != 0)
            traj = jax.tree_util.tree_map(
                lambda a, b: jnp.where(release, a, b), traj.rebased(kin.frame_origin, kin.yaw), traj
            )
        cur_pos, cur_quat = traj.in_frame(kin.frame_origin, kin.yaw)
        new_traj = self._sample_ee_traj(k_ee, cur_pos, cur_quat, kin, twist)
        expired = traj.t >= traj.duration + traj.hold
        traj = jax.tree_util.tree_map(lambda a, b: jnp.where(expired, a, b), new_traj, traj)
        ee_pos, ee_quat = traj.in_frame(kin.frame_origin, kin.yaw)
        gripper = jnp.where(expired, self._sample_gripper(k_ee), info.command.gripper)
        command = info.command.replace(
            base_twist=twist, ee_pos=ee_pos, ee_quat=ee_quat, gripper=gripper
        )
        ee_force = jnp.where(expired, self._sample_ee_force(k_ee), info.ee_force)
        return command, traj, twist_timer, ee_force

    def _sample_ee_force(self, k_ee: jax.Array) -> jax.Array:
        """(3,) hand force [N]: with `ee_force_prob`, a uniform direction and a magnitude uniform
        in [0, `ee_force_max`]; else zero (always zero without randomisation). Its own key."""
        if not self._ee_force_on:
            return jnp.zeros(3)
        cfg = self.cfg.randomization
        k_dir, k_mag, k_on = jax.random.split(jax.random.fold_in(k_ee, 3), 3)
        direction = jax.random.normal(k_dir, (3,))
        direction = direction / jnp.maximum(jnp.linalg.norm(direction), 1e-6)
        magnitude = jax.random.uniform(k_mag, (), maxval=cfg.ee_force_max)
        on = jax.random.uniform(k_on) < cfg.ee_force_prob
        return jnp.where(on, magnitude, 0.0) * direction

    def _sample_gripper(self, k_ee: jax.Array) -> jax.Array:
        """1 (closed) with `gripper_close_prob`, else 0; its own key, so the EE draws stay as before."""
        u = jax.random.uniform(jax.random.fold_in(k_ee, 2))
        return (u < self.cfg.command.gripper_close_prob).astype(jnp.float32)

    # ----- deploy-time views -------------------------------------------------------------------
    def actor_frame(self, data: mjx.Data, command: Command, last_action: jax.Array) -> jax.Array:
        """One unnoised actor frame from physics state, for controllers that keep their own history."""
        return self._frame(self._kinematics(self._mjx_model, data), (command, last_action))

    def policy_joint_targets(
        self, data: mjx.Data, command: Command, arm_ik: jax.Array, action: jax.Array
    ) -> tuple[jax.Array, jax.Array]:
        """Deploy-time `joint_targets` from physics state (kinematics + subtree CoM computed).

        Returns (18,) leg + arm targets and the next arm IK state, exactly as in training.
        """
        if self.cfg.mode != "whole_body":
            raise ValueError(f"policy_joint_targets is for whole_body mode, not {self.cfg.mode!r}")
        kin = self._kinematics(self._mjx_model, data)
        return self.joint_targets(self._mjx_model, data, kin, command, arm_ik, action)

    # ----- helpers for construction -----------------------------------------------------------
    def _dummy_info_parts(self):
        cmd = Command(
            base_twist=jnp.zeros(3),
            ee_pos=jnp.zeros(3),
            ee_quat=jnp.array([1.0, 0, 0, 0]),
            gripper=jnp.zeros(()),
        )
        return cmd, jnp.zeros(self.action_size)


def nominal_parameters(mj_model: mujoco.MjModel, idx: robot.RobotIndex) -> dict[str, np.ndarray]:
    """Unrandomised values the critic's DR features are measured against."""
    leg0 = idx.leg_ctrl[0]
    return {
        "trunk_mass": np.float32(mj_model.body_mass[idx.trunk_body]),
        "trunk_ipos": mj_model.body_ipos[idx.trunk_body].astype(np.float32).copy(),
        "leg_kp": np.float32(mj_model.actuator_gainprm[leg0, 0]),
        "leg_kd": np.float32(mj_model.actuator_biasprm[leg0, 2]),
        "leg_force": np.float32(mj_model.actuator_forcerange[leg0, 1]),
    }


def make_env(cfg: TaskConfig = TaskConfig()) -> WholeBodyEnv:
    """Factory used by experiments and benchmarks."""
    return WholeBodyEnv(cfg)


def make_randomization_fn(env: WholeBodyEnv):
    """DR for `envs.wrappers.wrap_for_training`, or None when the task disables it."""
    from envs import randomize

    if not env.cfg.randomization.enabled:
        return None
    return randomize.make_randomization_fn(
        env.mjx_model, env.cfg.randomization, randomize.targets_from_index(env.idx)
    )
