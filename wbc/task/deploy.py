"""The WBC's deploy-time step: (robot state, command, controller state) -> (targets, new state).

A pure composition of the maps the training env runs (`kinematics`, `actor_frame`,
`push_history`, `joint_targets`, `gripper_target`) around the policy, over a small robot state
(qpos and qvel of the robot alone), so a controller needs no env and the exporter can trace the
whole step (`jax.jit`, `jax.vmap`, `jax.export`; no host callbacks, no Python state).

The policy sees at deploy what it saw in training, with one exception: the env's observation
reads the positions MJX computed at the start of the last physics substep, the deploy step those
of the state it is given (`robot_data`).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx

from wbc.command import Command
from wbc.task import actions, observation
from wbc.task.config import TaskConfig, action_size
from wbc.task.kinematics import RobotSpec, kinematics, robot_data


@struct.dataclass
class RobotState:
    """What the robot's sensors give the WBC.

    Attributes:
      qpos: (nq,) of the robot-alone model (`wbc.task.kinematics.training_model`): root position
        and quaternion (w, x, y, z), then the leg, arm and finger joints.
      qvel: (nv,) root linear velocity (world) and angular velocity (body), then the joints.
    """

    qpos: jax.Array
    qvel: jax.Array


@struct.dataclass
class ControllerState:
    """The WBC's memory between control steps.

    Attributes:
      history: (obs_history, F) the actor frames so far, newest last.
      last_action: (A,) the policy's previous action (what it sees as its last action).
      arm_ik: (6,) the arm IK integrator (arm targets before the policy's residual).
      started: () bool; False until the first step, which fills the history with its frame.
    """

    history: jax.Array
    last_action: jax.Array
    arm_ik: jax.Array
    started: jax.Array


def initial_controller_state(cfg: TaskConfig, arm_q: jax.Array) -> ControllerState:
    """The state of a controller taking over a robot whose arm joints are at `arm_q` (6,)."""
    n = action_size(cfg.mode)
    return ControllerState(
        history=jnp.zeros((cfg.obs_history, observation.frame_size(n))),
        last_action=jnp.zeros(n),
        arm_ik=jnp.asarray(arm_q, jnp.float32),
        started=jnp.zeros((), bool),
    )


def deploy_step_from_data(
    policy: Callable[[jax.Array], jax.Array],
    spec: RobotSpec,
    cfg: TaskConfig,
    model: mjx.Model,
    data: mjx.Data,
    command: Command,
    ctrl: ControllerState,
) -> tuple[jax.Array, ControllerState]:
    """`deploy_step` on physics data whose positions are computed (the env's, or `robot_data`)."""
    if cfg.mode != "whole_body":
        raise ValueError(f"the deploy step runs a whole_body policy, not mode {cfg.mode!r}")
    kin = kinematics(spec, cfg.command, data)
    frame = observation.actor_frame(kin, command, ctrl.last_action)
    history = jnp.where(
        ctrl.started,
        observation.push_history(ctrl.history, frame),
        observation.start_history(frame, cfg.obs_history),
    )
    action = actions.clip_action(policy(history.reshape(-1)))
    joints, arm_ik = actions.joint_targets(
        spec, cfg, model, data, kin, command, ctrl.arm_ik, action
    )
    targets = jnp.concatenate([joints, actions.gripper_target(command)[None]])
    new = ControllerState(
        history=history, last_action=action, arm_ik=arm_ik, started=jnp.ones((), bool)
    )
    return targets, new


def deploy_step(
    policy: Callable[[jax.Array], jax.Array],
    spec: RobotSpec,
    cfg: TaskConfig,
    model: mjx.Model,
    robot: RobotState,
    command: Command,
    ctrl: ControllerState,
) -> tuple[jax.Array, ControllerState]:
    """One control step of the whole-body policy.

    Args:
      policy: `obs_actor (actor_size,) -> action (A,)`, e.g. `wbc.policy.make_policy(...)`; its
        params may be traced arguments of the caller.
      spec: ids and joint limits of `model`.
      cfg: the task the policy was trained on (its arm residual scale may be deploy-scaled,
        `TaskConfig.with_arm_residual_gain`).
      model: the robot-alone model (`training_model(cfg)`, on the device).
      robot: its qpos and qvel now.
      command: what it is asked to do now (the command frame of `cfg.command`).
      ctrl: the controller's state (`initial_controller_state` at takeover).

    Returns:
      (targets (19,): leg (12, `envs.robot.LEG_JOINTS` order), arm (6) and gripper finger (1)
      position targets, the next controller state).
    """
    data = robot_data(model, robot.qpos, robot.qvel)
    return deploy_step_from_data(policy, spec, cfg, model, data, command, ctrl)
