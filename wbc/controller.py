"""Low-level controllers: `Command` -> actuator targets for C MuJoCo scenes (collection, deploy).

`DecoupledController` is the paper's baseline and the fast default: the arm tracks the EE command
by damped-least-squares IK (integral action on the targets, as in `wbc.task`), the legs hold the
default stance, so the base does not walk. `WholeBodyPolicyController` runs the trained WBC policy
(a checkpoint folder from `experiments/train_wbc.py`) through the pure deploy step of
`wbc.task.deploy`, the observation and action maps of training, on the robot's qpos and qvel
alone: no env is built, and nothing of the trainer (optax, `wbc.ppo.train`) is imported.

Both work on any scene that contains the robot under its standard names (`envs.robot`): ids are
looked up by name in the scene's model, and the command frame is the training task's (origin at
the nominal arm base above the floor at z = 0, axes following the trunk yaw).
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Protocol

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

import wbc
from envs import math as rot
from envs import robot
from wbc.command import Command
from wbc.ik import dls_step
from wbc.task.commands import command_frame as frame_of_trunk
from wbc.task.config import CommandConfig
from wbc.task.deploy import ControllerState, RobotState, deploy_step, initial_controller_state
from wbc.task.kinematics import RobotSpec, training_model

DEFAULT_WBC_CHECKPOINT = Path(wbc.__file__).resolve().parents[1] / "checkpoints" / "wbc"
"""The shipped WBC, found from the package (not from the current directory)."""


class LowLevelController(Protocol):
    def reset(self, mj_model: mujoco.MjModel, mj_data: mujoco.MjData) -> None: ...

    def __call__(self, mj_data: mujoco.MjData, command: Command) -> np.ndarray: ...


def command_frame(
    data: mujoco.MjData, trunk_body: int, cfg: CommandConfig
) -> tuple[np.ndarray, np.ndarray]:
    """`wbc.task.command_frame` for the trunk of a C MuJoCo scene (world frame, numpy)."""
    yaw = rot.yaw_of(jnp.asarray(data.xquat[trunk_body]))
    origin, frame_rot = frame_of_trunk(jnp.asarray(data.xpos[trunk_body]), yaw, cfg)
    return np.asarray(origin), np.asarray(frame_rot)


class _SceneRobot:
    """Ids of the robot inside an arbitrary scene model (`envs.robot.RobotIndex` + what it lacks)."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.idx = robot.RobotIndex.from_model(model)
        arm_joints = [model.joint(n).id for n in robot.ARM_JOINTS]
        self.arm_lo = model.jnt_range[arm_joints, 0]
        self.arm_hi = model.jnt_range[arm_joints, 1]
        joints = (*robot.LEG_JOINTS, *robot.ARM_JOINTS, *robot.FINGER_JOINTS)
        self.robot_qpos = np.concatenate(
            [_joint_qpos(model, robot.ROOT_JOINT, 7)] + [_joint_qpos(model, n, 1) for n in joints]
        )
        self.robot_qvel = np.concatenate(
            [_joint_dof(model, robot.ROOT_JOINT, 6)] + [_joint_dof(model, n, 1) for n in joints]
        )


def _joint_qpos(model, name, n):
    a = model.jnt_qposadr[model.joint(name).id]
    return np.arange(a, a + n)


def _joint_dof(model, name, n):
    a = model.jnt_dofadr[model.joint(name).id]
    return np.arange(a, a + n)


def gripper_target(command: Command) -> float:
    return robot.GRIPPER_OPEN * (1.0 - float(np.clip(command.gripper, 0.0, 1.0)))


class DecoupledController:
    """Arm by DLS IK on the EE site, legs holding the default stance (no learned policy)."""

    def __init__(
        self, command_cfg: CommandConfig | None = None, damping: float = 0.05, gain: float = 0.3
    ):
        self.command_cfg = command_cfg or CommandConfig()
        self.damping = damping
        self.gain = gain
        self._r: _SceneRobot | None = None
        self._arm_target = np.asarray(robot.DEFAULT_ARM_POS)

    def reset(self, mj_model: mujoco.MjModel, mj_data: mujoco.MjData) -> None:
        self._r = _SceneRobot(mj_model)
        self._arm_target = mj_data.qpos[self._r.idx.arm_qpos].copy()

    def __call__(self, mj_data: mujoco.MjData, command: Command) -> np.ndarray:
        r = self._r
        if r is None:
            raise RuntimeError("DecoupledController.reset(model, data) must be called first")
        m = r.model
        origin, frame_rot = command_frame(mj_data, r.idx.trunk_body, self.command_cfg)
        target_pos = origin + frame_rot @ np.asarray(command.ee_pos)
        target_rot = frame_rot @ np.asarray(rot.quat_to_mat(jnp.asarray(command.ee_quat)))
        cur_rot = mj_data.site_xmat[r.idx.ee_site].reshape(3, 3)
        err = np.concatenate(
            [
                target_pos - mj_data.site_xpos[r.idx.ee_site],
                np.asarray(rot.rotation_error(cur_rot, target_rot)),
            ]
        )
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, mj_data, jacp, jacr, r.idx.ee_site)
        jac = np.concatenate([jacp[:, r.idx.arm_dof], jacr[:, r.idx.arm_dof]])
        dq = np.asarray(dls_step(jac, err, self.damping, max_step=0.3))
        self._arm_target = np.clip(self._arm_target + self.gain * dq, r.arm_lo, r.arm_hi)
        ctrl = mj_data.ctrl.copy()
        ctrl[r.idx.leg_ctrl] = robot.DEFAULT_LEG_POS
        ctrl[r.idx.arm_ctrl] = self._arm_target
        ctrl[r.idx.gripper_ctrl] = gripper_target(command)
        return ctrl


# The scripted experts collect and are measured with this arm residual gain
# (`collect_demos.py`, `expert_success.py`): with the shipped policy the residual is what makes
# the hand sway at table height and at the floor, and with the IK arm prior alone the grasps
# succeed more often, the door no less (docs/notes/arm-residual.md). A later policy with a steadier
# residual may want 1 (as trained).
DEMO_ARM_RESIDUAL_GAIN = 0.0


def demo_arm_residual_gain(spec: str, gain: float | None) -> float | None:
    """The arm residual gain the demonstration tools run controller `spec` with: `gain` when one
    is given, else `DEMO_ARM_RESIDUAL_GAIN` for the WBC and None (not applicable) otherwise."""
    if gain is not None:
        return gain
    return DEMO_ARM_RESIDUAL_GAIN if spec == "wbc" else None


class WholeBodyPolicyController:
    """The trained whole-body policy as a controller (50 Hz; call once per control step).

    Each call maps the scene's robot joints to the robot-alone state and runs one jitted
    `wbc.task.deploy.deploy_step` (kinematics, observation history, policy, arm IK prior and
    residual), so the controller computes what the training env computed.

    Args:
      checkpoint_dir: a `train_wbc.py` run folder or `checkpoints/wbc`.
      arm_residual_gain: scales the policy's arm residual on top of the arm IK prior at deploy
        (checkpoints with `arm_prior="ik"`): 1 runs the policy as trained; 0 leaves the arm to
        the IK integrator alone while the policy still drives the legs, and so the trunk's
        pitch and height for the arm, from the same observations. The policy sees its own
        unscaled action as its last action, as in training. A residual that sways the hand
        costs grasps (docs/notes/arm-residual.md).
    """

    def __init__(self, checkpoint_dir: str | Path, arm_residual_gain: float = 1.0):
        from wbc.policy import load_wbc  # orbax: imported by the controllers that load one

        loaded = load_wbc(checkpoint_dir)
        task_cfg = loaded.task
        if task_cfg.mode != "whole_body":
            raise ValueError(
                f"{checkpoint_dir}: checkpoint was trained in mode {task_cfg.mode!r}, not whole_body"
            )
        try:
            task_cfg = task_cfg.with_arm_residual_gain(arm_residual_gain)
        except ValueError as e:
            raise ValueError(f"{checkpoint_dir}: {e}") from None
        self.arm_residual_gain = float(arm_residual_gain)
        self.cfg = task_cfg  # as trained, with the deploy-time residual scale
        self.command_cfg = task_cfg.command  # the frame its commands are expressed in
        self.moves_base = True  # a whole-body policy walks on twist commands
        self.policy = loaded.policy
        mj_model = training_model(task_cfg)
        self.spec = RobotSpec.from_model(mj_model)
        self._model = mjx.put_model(mj_model)
        self._step = jax.jit(functools.partial(deploy_step, loaded.policy, self.spec, task_cfg))
        self._r: _SceneRobot | None = None
        self._state: ControllerState | None = None

    @property
    def state(self) -> ControllerState | None:
        """The controller state after the last call (None before `reset`)."""
        return self._state

    @property
    def last_action(self) -> np.ndarray:
        """(18,) the policy's last action, unscaled (what it sees as its last action)."""
        return np.asarray(self._require_state().last_action)

    @property
    def arm_ik(self) -> np.ndarray:
        """(6,) the arm IK integrator: the arm targets before the policy's residual."""
        return np.asarray(self._require_state().arm_ik)

    def _require_state(self) -> ControllerState:
        if self._r is None or self._state is None:
            raise RuntimeError("WholeBodyPolicyController.reset(model, data) must be called first")
        return self._state

    def reset(self, mj_model: mujoco.MjModel, mj_data: mujoco.MjData) -> None:
        self._r = _SceneRobot(mj_model)
        self._state = initial_controller_state(self.cfg, mj_data.qpos[self._r.idx.arm_qpos])

    def __call__(self, mj_data: mujoco.MjData, command: Command) -> np.ndarray:
        state = self._require_state()
        r = self._r
        assert r is not None
        robot_state = RobotState(
            qpos=jnp.asarray(mj_data.qpos[r.robot_qpos], jnp.float32),
            qvel=jnp.asarray(mj_data.qvel[r.robot_qvel], jnp.float32),
        )
        cmd = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), command)
        targets, self._state = self._step(self._model, robot_state, cmd, state)
        targets = np.asarray(targets)
        ctrl = mj_data.ctrl.copy()
        ctrl[r.idx.leg_ctrl] = targets[:12]
        ctrl[r.idx.arm_ctrl] = targets[12:18]
        ctrl[r.idx.gripper_ctrl] = targets[18]
        return ctrl


def make_controller(
    spec: str,
    checkpoint: str | Path = DEFAULT_WBC_CHECKPOINT,
    arm_residual_gain: float | None = None,
) -> LowLevelController:
    """The low-level controller named by `spec`: "decoupled" (arm-only: IK arm, legs standing),
    "body_pose" (`wbc.body_pose.BodyPoseController`: the decoupled teleop baseline, an operator-set
    trunk height and pitch plus the IK arm), "wbc" (the policy in `checkpoint`,
    its arm residual scaled by `arm_residual_gain`, None: 1 as trained; see
    `WholeBodyPolicyController`), "artifact" (the exported WBC step in `checkpoint`, an artifact
    folder or a checkpoint folder with `artifact/`; `wbc.artifact_controller`) or "module:Class" (any class with the `LowLevelController`
    methods, built without arguments). A gain named for another controller is an error, not
    silently ignored.
    """
    if spec != "wbc" and arm_residual_gain is not None:
        raise ValueError(
            f"arm_residual_gain={arm_residual_gain} applies to the 'wbc' controller only, "
            f"not {spec!r}"
        )
    if spec == "decoupled":
        return DecoupledController()
    if spec == "body_pose":
        from wbc.body_pose import BodyPoseController  # it subclasses DecoupledController

        return BodyPoseController()
    if spec == "artifact":  # the exported deploy step (`wbc.artifact_controller`)
        from wbc.artifact_controller import ArtifactController

        return ArtifactController(checkpoint)
    if spec == "wbc":
        if not Path(checkpoint).exists():
            raise FileNotFoundError(f"WBC checkpoint folder not found: {checkpoint}")
        gain = 1.0 if arm_residual_gain is None else arm_residual_gain
        return WholeBodyPolicyController(checkpoint, arm_residual_gain=gain)
    if ":" not in spec:
        raise ValueError(
            f"controller must be 'decoupled', 'body_pose', 'wbc' or 'module:Class', got {spec!r}"
        )
    import importlib

    mod, cls = spec.split(":", 1)
    return getattr(importlib.import_module(mod), cls)()
