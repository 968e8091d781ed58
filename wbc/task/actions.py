"""The WBC's action map: policy action -> joint position targets, with the arm's DLS IK prior.

Pure and shared by the training env and the deploy-time step, so the exported controller applies
the targets exactly as training did.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from mujoco import mjx

from envs import math as rot
from envs import robot
from wbc.command import Command
from wbc.ik import dls_step
from wbc.task.config import TaskConfig
from wbc.task.kinematics import Kinematics, RobotSpec

ACTION_CLIP = 10.0
"""Policy actions are clipped to [-ACTION_CLIP, ACTION_CLIP] before use, in training and deploy."""


def clip_action(action: jax.Array) -> jax.Array:
    """(A,) the policy's action as the task applies (and remembers) it."""
    return jnp.clip(action, -ACTION_CLIP, ACTION_CLIP)


def ik_delta(
    idx: robot.RobotIndex,
    model: mjx.Model,
    data: mjx.Data,
    kin: Kinematics,
    command: Command,
    *,
    damping: float,
) -> jax.Array:
    """(6,) DLS step of the arm joints towards the commanded EE pose (world-frame error, the
    Jacobian of `data`, which needs its subtree CoMs and motion dofs; DLS `damping` lambda)."""
    target_pos = kin.frame_origin + kin.frame_rot @ command.ee_pos
    target_rot = kin.frame_rot @ rot.quat_to_mat(command.ee_quat)
    err = jnp.concatenate(
        [target_pos - kin.ee_pos_world, rot.rotation_error(kin.ee_rot_world, target_rot)]
    )
    jacp, jacr = mjx.jac(model, data, kin.ee_pos_world, idx.link06_body)
    dofs = idx.arm_dof
    jac = jnp.concatenate([jacp[dofs].T, jacr[dofs].T], axis=0)  # (6, 6)
    return dls_step(jac, err, damping, max_step=0.3)


def joint_targets(
    spec: RobotSpec,
    cfg: TaskConfig,
    model: mjx.Model,
    data: mjx.Data,
    kin: Kinematics,
    command: Command,
    arm_ik: jax.Array,
    action: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """Position targets for the mode, and the next arm IK state.

    IK increments accumulate on the previous IK targets, not on the measured joints: that is
    integral action, which removes the steady-state sag of the position servos under gravity.
    The whole_body residual is added after the integrator, so it never winds it up.

    Args:
      spec: the robot model's ids and limits.
      cfg: the task (mode, arm prior, IK gains, residual scale).
      model, data: the physics model and data `kin` was read from (the IK Jacobian).
      kin: kinematics now.
      command: the command now.
      arm_ik: (6,) the arm IK integrator (targets before any policy residual).
      action: (A,) the policy's action (clipped by the caller).

    Returns:
      ((18,) leg + arm targets [rad] within the joint limits, (6,) next arm IK state).
    """
    lo, hi = jnp.asarray(spec.joint_lo), jnp.asarray(spec.joint_hi)
    default_leg, default_arm = (
        jnp.asarray(robot.DEFAULT_LEG_POS),
        jnp.asarray(robot.DEFAULT_ARM_POS),
    )
    scale = jnp.asarray(robot.LEG_ACTION_SCALE + robot.ARM_ACTION_SCALE)
    if cfg.mode != "whole_body" or cfg.arm_prior == "ik":
        delta = ik_delta(spec.idx, model, data, kin, command, damping=cfg.ik_damping)
        arm_ik = jnp.clip(arm_ik + cfg.ik_gain * delta, lo[12:], hi[12:])
    if cfg.mode == "whole_body":
        legs = default_leg + scale[:12] * action[:12]
        if cfg.arm_prior == "ik":
            arm = arm_ik + cfg.arm_residual_scale * action[12:]
        else:
            arm = default_arm + scale[12:] * action[12:]
    else:
        legs = default_leg
        if cfg.mode == "decoupled":
            legs = legs + scale[:12] * action
        arm = arm_ik
    targets = jnp.concatenate([legs, arm])
    return jnp.clip(targets, lo, hi), arm_ik


def gripper_target(command: Command) -> jax.Array:
    """() finger position target [m] of the gripper command (0 open .. 1 closed)."""
    return robot.GRIPPER_OPEN * (1.0 - jnp.clip(command.gripper, 0.0, 1.0))
