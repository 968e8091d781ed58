"""The WBC training task's configuration: modes, reward scales and shapes, command sampling,
domain randomisation and the task itself, as frozen dataclasses.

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

from envs import robot
from wbc.command import CommandLimits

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

    # Twist tracking weighted above the EE terms' share: at 1.5 / 0.8 the policy met the EE goal
    # but left a steady vx error, the EE terms paying twice what the twist terms did.
    tracking_lin_vel: float = 2.5
    tracking_ang_vel: float = 1.2
    tracking_ee_pos: float = 3.0
    # A narrow kernel on top of the wide one. The wide one (sigma 0.2 m) pays 0.95 at 1 cm and 0.90
    # at 2 cm, so cm-level sway costs almost nothing, and grasps need sub-cm. Alone it lets the
    # policy step on three legs under a zero twist; `feet_off_ground` and `thigh_clearance` below
    # keep the robot standing still while it tracks (docs/notes/wbc-versions.md).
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
    # Feet in the air under a zero twist: without it a policy holds a rear foot up and creeps at a
    # high EE target, which `stand_still` (joint deviation) does not stop.
    feet_off_ground: float = -1.0
    collisions: float = -2.0
    # Thighs touching the trunk box (kinematic check, `thigh_penetration`), per leg: the training
    # model has no self-contacts, and the scenes' full model stops hip abduction at ~0.45 rad
    # there, a gap that leaves a policy trained without this term cm above floor targets.
    thigh_clearance: float = -2.0
    # World-frame EE speed^2 while the EE goal is held under a zero twist (`ee_still`). The goal's
    # frame moves with the trunk, so the tracking terms let the base sway the hand cm in the
    # world, which pushes objects before the jaws close. 0 = off, as the shipped checkpoint trained.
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
    # uniform draws from the full ranges, few have a norm below 0.3, and `stand_still` and
    # `feet_off_ground` treat a norm below 0.1 as standing, so a policy trained without creeps
    # answers slow joystick pushes by standing short of its goal. 0 keeps the sampling of the
    # checkpoints trained before this option.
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
    # sampling of the checkpoints trained before this option.
    top_down_prob: float = 0.0
    top_down_pitch: tuple[float, float] = (1.25, 1.5708)  # [rad] + = nose down
    top_down_max_z: float = 0.1  # [m]
    # Each EE trajectory closes the gripper with this probability (else opens it), so the actor
    # sees its finger state closed as well as open: with 0 the fingers are always open in
    # training, and a closing grasp is an observation the policy never met.
    gripper_close_prob: float = 0.0
    # World-fixed goals: with this probability an EE trajectory drawn while the twist is zero is
    # fixed in the world where it was drawn (`EETrajectory.world`) instead of riding with the
    # trunk, until the twist turns non-zero. The experts and a teleoperator hold grasp points in
    # the world; a policy trained on frame-fixed goals only drifts at zero twist and misses
    # world-held targets (docs/notes/hand-steadiness.md). 0 keeps the sampling of the checkpoints trained
    # before this option.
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
    # force there walks its base away under the IK arm's wound-up push. 0 (the default) keeps the
    # training of the checkpoints before this option.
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


ACTION_SIZES = {"whole_body": 18, "decoupled": 12, "arm_only": 0}
"""Policy action size per mode: legs (12) and arm (6) joints, legs alone, or no policy."""


def action_size(mode: Mode) -> int:
    """The policy's action size in `mode` (`ACTION_SIZES`)."""
    return ACTION_SIZES[mode]
