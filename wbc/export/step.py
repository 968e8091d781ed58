"""The exported WBC step: `wbc.task.deploy.deploy_step` behind the runtime's deploy-step ABI.

`runtime.policy` calls a deploy-step artifact as `f(params, inputs) -> outputs` over flat dicts
keyed `state/...` (fields of `runtime.robot_io.RobotState`), `command/...` and `carry/...`, batch
first. This module adapts the WBC's own step to that ABI and nothing else: the observation with
its history, the normaliser, the actor, the arm IK prior and the action-to-target map all run
through `deploy_step`, the very function the training env's maps and
`WholeBodyPolicyController` run, so no observation or action code is re-implemented at deploy.

Robot state. The WBC's kinematics read the qpos/qvel of the robot-alone model. The runtime gives
joint positions and velocities by name, the trunk quaternion and gyro, and two state-estimator
outputs the WBC needs and a Unitree SDK does not report: `base_pos` (the command frame sits at a
fixed height above the ground, so the EE-in-frame observation needs the trunk height; the foot
contact the policy trained on is geometric, from foot heights) and `base_lin_vel` (world frame,
the free joint's velocity). `robot_qpos_qvel` rebuilds qpos/qvel from those fields inside the
exported function, by the model's joint addresses: the root from `base_pos`/`base_quat`
(normalised when it has drifted off unit norm), the legs and arm from the
joints, both fingers from `gripper_pos` (the MJCF couples them one to one), the root velocity
from `base_lin_vel`/`base_gyro` (the free joint's angular velocity is in the trunk frame, as a
trunk-aligned gyro measures it). Finger velocity is set to zero: no output depends on it.

Controller state. The carry is `ControllerState` as flat arrays. The `init` function takes no
inputs (the runtime calls `init(params, {})` when it enters POLICY mode), so the arm IK
integrator cannot start at the measured arm there; instead the first step (`carry/started` 0)
takes the measured arm joints, which is `initial_controller_state(cfg, arm_q)` at takeover.

Gains. `kp`/`kd` (the leg and arm position actuators of the training model) and the gripper's
are outputs read from `params`, so the runtime's PD law uses the gains the policy trained with.
The robot-alone model itself (geometry, inertias) is closed over: it is the robot, not a
learned weight, and only the arrays the kinematics read enter the module.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import traverse_util
from mujoco import mjx

from envs import robot
from wbc.command import Command
from wbc.networks import PPONetworks
from wbc.normalizer import ObsNormalizer, RunningStats
from wbc.policy import make_policy
from wbc.task import deploy, observation
from wbc.task.config import TaskConfig, action_size
from wbc.task.kinematics import RobotSpec, training_model

N_JOINTS = len(robot.LEG_JOINTS) + len(robot.ARM_JOINTS)

# state/<RobotState field> inputs the step reads, with their per-sample sizes.
STATE_INPUTS = {
    "joint_pos": N_JOINTS,
    "joint_vel": N_JOINTS,
    "gripper_pos": 1,
    "base_quat": 4,
    "base_gyro": 3,
    "base_pos": 3,
    "base_lin_vel": 3,
}
# command/<key> inputs: the `wbc.command.Command` fields ("twist" is the key the runtime zeroes
# when the high-level command goes stale).
COMMAND_INPUTS = {"twist": 3, "ee_pos": 3, "ee_quat": 4, "gripper": 1}

ACTOR_PREFIX, NORM_PREFIX, GAIN_PREFIX = "actor/", "normalizer/actor/", "gains/"


def carry_shapes(cfg: TaskConfig) -> dict[str, tuple[int, ...]]:
    """carry/<name> -> per-sample shape: the `ControllerState` fields, `started` as 0./1."""
    n = action_size(cfg.mode)
    return {
        "carry/history": (cfg.obs_history, observation.frame_size(n)),
        "carry/last_action": (n,),
        "carry/arm_ik": (len(robot.ARM_JOINTS),),
        "carry/started": (1,),
    }


def input_shapes(cfg: TaskConfig) -> dict[str, tuple[int, ...]]:
    """Every input of the step and its per-sample shape (the batch dim comes first)."""
    return {
        **{f"state/{k}": (n,) for k, n in STATE_INPUTS.items()},
        **{f"command/{k}": (n,) for k, n in COMMAND_INPUTS.items()},
        **carry_shapes(cfg),
    }


@dataclasses.dataclass(frozen=True)
class Gains:
    """PD gains of the training model's position actuators, policy joint order (+ gripper)."""

    kp: np.ndarray  # (18,) N m / rad
    kd: np.ndarray  # (18,) N m s / rad
    gripper_kp: float  # N / m
    gripper_kd: float  # N s / m

    @classmethod
    def from_model(cls, mj_model: mujoco.MjModel) -> Gains:
        """kp = gainprm[0] and kd = -biasprm[2] of each position actuator, looked up by name."""
        ids = [mj_model.actuator(n).id for n in robot.LEG_ACTUATORS + robot.ARM_ACTUATORS]
        grip = robot.RobotIndex.from_model(mj_model).gripper_ctrl
        return cls(
            kp=mj_model.actuator_gainprm[ids, 0].copy(),
            kd=-mj_model.actuator_biasprm[ids, 2].copy(),
            gripper_kp=float(mj_model.actuator_gainprm[grip, 0]),
            gripper_kd=float(-mj_model.actuator_biasprm[grip, 2]),
        )


def flat_params(params: Mapping, normalizer: ObsNormalizer, gains: Gains) -> dict[str, np.ndarray]:
    """The step's `params` argument: actor weights, actor normaliser statistics and gains, as
    flat float32 arrays keyed by path (what the safetensors file stores)."""
    actor = traverse_util.flatten_dict(jax.device_get(params["actor"]), sep="/")
    stats = normalizer.actor
    flat = {ACTOR_PREFIX + k: v for k, v in actor.items()}
    # 1-d, the ABI of the shipped artifact: the artifact writer once stored a 0-d weight as
    # shape (1,) (np.ascontiguousarray); it keeps 0-d weights 0-d now.
    flat |= {NORM_PREFIX + k: np.atleast_1d(getattr(stats, k)) for k in ("count", "mean", "m2")}
    flat |= {
        GAIN_PREFIX + "kp": gains.kp,
        GAIN_PREFIX + "kd": gains.kd,
        GAIN_PREFIX + "gripper_kp": np.array([gains.gripper_kp]),
        GAIN_PREFIX + "gripper_kd": np.array([gains.gripper_kd]),
    }
    return {k: np.asarray(v, np.float32) for k, v in flat.items()}


def carry_of(ctrl: deploy.ControllerState) -> dict[str, jax.Array]:
    """A `ControllerState` as one sample's float32 carry arrays (the step's unpacking, inverted)."""
    return {
        "carry/history": jnp.asarray(ctrl.history, jnp.float32),
        "carry/last_action": jnp.asarray(ctrl.last_action, jnp.float32),
        "carry/arm_ik": jnp.asarray(ctrl.arm_ik, jnp.float32),
        "carry/started": jnp.asarray(ctrl.started, jnp.float32).reshape(1),
    }


def robot_qpos_qvel(
    idx: robot.RobotIndex, nq: int, nv: int, x: Mapping[str, jax.Array]
) -> deploy.RobotState:
    """The robot-alone model's qpos/qvel from one sample's `state/...` inputs (module docstring)."""
    s = {k: x[f"state/{k}"] for k in STATE_INPUTS}
    # Normalise a quaternion that drifted off unit norm; pass a unit one through unchanged:
    # dividing by a norm of 1 +- 1 ulp moves the arm's ill-conditioned IK solve by ~1e-5.
    norm = jnp.linalg.norm(s["base_quat"])
    quat = jnp.where(jnp.abs(norm - 1.0) > 1e-6, s["base_quat"] / norm, s["base_quat"])
    r, v = idx.root_qpos, idx.root_qvel
    qpos = (
        jnp.zeros(nq, jnp.float32)
        .at[r : r + 3].set(s["base_pos"])
        .at[r + 3 : r + 7].set(quat)
        .at[idx.leg_qpos].set(s["joint_pos"][:12])
        .at[idx.arm_qpos].set(s["joint_pos"][12:])
        .at[idx.finger_qpos].set(s["gripper_pos"][0])
    )  # fmt: skip
    qvel = (
        jnp.zeros(nv, jnp.float32)
        .at[v : v + 3].set(s["base_lin_vel"])
        .at[v + 3 : v + 6].set(s["base_gyro"])
        .at[idx.leg_qvel].set(s["joint_vel"][:12])
        .at[idx.arm_qvel].set(s["joint_vel"][12:])
    )  # fmt: skip
    return deploy.RobotState(qpos=qpos, qvel=qvel)


@dataclasses.dataclass(frozen=True, eq=False)
class ExportedStep:
    """The WBC step and `init` as ABI functions of (params, inputs), batched over the first axis.

    Attributes:
      cfg: the task as trained (arm residual scale possibly deploy-scaled).
      nets: the networks the actor params are for.
      normalizer: the checkpoint's normaliser (its actor statistics come from `params`).
    """

    cfg: TaskConfig
    nets: PPONetworks
    normalizer: ObsNormalizer

    @property
    def mj_model(self) -> mujoco.MjModel:
        return training_model(self.cfg)

    def _one(self, spec: RobotSpec, model: mjx.Model, params, x):
        actor = traverse_util.unflatten_dict(
            {k[len(ACTOR_PREFIX) :]: v for k, v in params.items() if k.startswith(ACTOR_PREFIX)},
            sep="/",
        )
        stats = RunningStats(
            count=params[NORM_PREFIX + "count"][0],
            mean=params[NORM_PREFIX + "mean"],
            m2=params[NORM_PREFIX + "m2"],
        )
        policy = make_policy({"actor": actor}, self.normalizer.replace(actor=stats), self.nets)
        nq, nv = model.nq, model.nv
        robot_state = robot_qpos_qvel(spec.idx, nq, nv, x)
        cmd = Command(
            base_twist=x["command/twist"], ee_pos=x["command/ee_pos"],
            ee_quat=x["command/ee_quat"], gripper=x["command/gripper"][0],
        )  # fmt: skip
        started = x["carry/started"][0] > 0.5
        ctrl = deploy.ControllerState(
            history=x["carry/history"],
            last_action=x["carry/last_action"],
            arm_ik=jnp.where(started, x["carry/arm_ik"], x["state/joint_pos"][12:]),
            started=started,
        )
        targets, new = deploy.deploy_step(policy, spec, self.cfg, model, robot_state, cmd, ctrl)
        return {
            "joint_target": targets[:N_JOINTS],
            "gripper_target": targets[N_JOINTS:],
            "kp": params[GAIN_PREFIX + "kp"],
            "kd": params[GAIN_PREFIX + "kd"],
            "gripper_kp": params[GAIN_PREFIX + "gripper_kp"],
            "gripper_kd": params[GAIN_PREFIX + "gripper_kd"],
            **carry_of(new),
        }

    def step_fn(self):
        """`step(params, inputs) -> outputs`, every input and output (B, ...)."""
        mj_model = self.mj_model
        spec, model = RobotSpec.from_model(mj_model), mjx.put_model(mj_model)

        def step(params, inputs):
            return jax.vmap(lambda x: self._one(spec, model, params, x))(inputs)

        return step

    def init_fn(self):
        """`init(params, {}) -> carry` of batch 1: an empty history, not yet started."""
        shapes = carry_shapes(self.cfg)

        def init(params, inputs):
            return {k: jnp.zeros((1, *s), jnp.float32) for k, s in shapes.items()}

        return init
