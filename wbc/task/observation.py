"""Observations of the WBC: the actor's frame and its history, the frame's noise, and the critic's
privileged features.

The actor sees `obs_history` stacked frames of proprioception and command (`actor_frame`,
`push_history`); these maps are pure and shared by the training env and the deploy-time step, so
what is exported is what was trained. The critic (training only) sees the newest frame and
sim-only state (`privileged`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs import math as rot
from envs import robot
from envs.base import ObservationSpec
from wbc.command import Command
from wbc.task.config import TaskConfig, action_size
from wbc.task.kinematics import Kinematics, RobotSpec, penetration_size


def frame_layout(n_actions: int) -> tuple[tuple[str, int, float], ...]:
    """(name, size, noise level) of each block of `actor_frame`, in order. The noise levels are
    legged_gym-like, per unit of the scaled channel; the commands and last action are exact."""
    return (
        ("gravity_body", 3, 0.05),
        ("ang_vel_body", 3, 0.2 * 0.25),
        ("leg_q", 12, 0.01),
        ("arm_q", 6, 0.01),
        ("leg_qd", 12, 1.5 * 0.05),
        ("arm_qd", 6, 1.5 * 0.05),
        ("finger_q", 1, 0.0),
        ("foot_contact", 4, 0.0),
        ("last_action", n_actions, 0.0),
        ("base_twist", 3, 0.0),
        ("ee_pos", 3, 0.0),
        ("ee_rot6", 6, 0.0),
    )


def actor_frame(kin: Kinematics, command: Command, last_action: jax.Array) -> jax.Array:
    """One actor observation frame (proprioception + commands), unnoised.

    Args:
      kin: kinematics of the robot now.
      command: the command it is asked to track now.
      last_action: (A,) the policy's previous action, as it output it (unscaled).

    Returns:
      (F,) the frame in the layout of `frame_layout(A)`.
    """
    ee_rot = rot.quat_to_mat(command.ee_quat)
    return jnp.concatenate(
        [
            kin.gravity_body,
            kin.ang_vel_body * 0.25,
            kin.leg_q - jnp.asarray(robot.DEFAULT_LEG_POS),
            kin.arm_q - jnp.asarray(robot.DEFAULT_ARM_POS),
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


def start_history(frame: jax.Array, length: int) -> jax.Array:
    """(length, F) history of an episode's first frame (F,), repeated: no zeros the policy never
    saw in training."""
    return jnp.broadcast_to(frame, (length, frame.shape[-1]))


def push_history(history: jax.Array, frame: jax.Array) -> jax.Array:
    """(H, F) history with the oldest frame dropped and `frame` (F,) appended (newest last)."""
    return jnp.concatenate([history[1:], frame[None]], axis=0)


def frame_noise(cfg: TaskConfig, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    """Uniform noise per channel of the frame layout, scaled by `cfg.obs_noise`; `shape` (..., F)."""
    levels = jnp.concatenate(
        [jnp.full(size, level) for _, size, level in frame_layout(action_size(cfg.mode))]
    )
    return cfg.obs_noise * levels * jax.random.uniform(key, shape, minval=-1.0, maxval=1.0)


def frame_size(n_actions: int) -> int:
    """F, the length of one actor frame."""
    return sum(size for _, size, _ in frame_layout(n_actions))


def privileged_size() -> int:
    """Length of `privileged`: velocity 3, height 1, friction 1, mass 1, CoM 3, kp, kd and force
    1 each, foot forces 4, EE error 3, penetration K."""
    return 3 + 1 + 1 + 1 + 3 + 3 + 4 + 3 + penetration_size()


def observation_spec(cfg: TaskConfig) -> ObservationSpec:
    """Flat actor (history of frames) and critic (newest frame + privileged) sizes of the task."""
    frame = frame_size(action_size(cfg.mode))
    return ObservationSpec(actor=frame * cfg.obs_history, critic=frame + privileged_size())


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


def foot_contact_rows(
    mj_model: mujoco.MjModel, data: mjx.Data, idx: robot.RobotIndex
) -> np.ndarray:
    """Rows of the constraint solver that hold the 4 foot-floor contacts in the feet-only model
    (at the end of efc), checked on `data` after a forward pass.

    Raises:
      ValueError: the model does not have exactly the 4 foot-floor contacts.
    """
    impl = data._impl
    geoms = np.asarray(impl.contact.geom)
    if geoms.shape[0] != 4 or set(geoms[:, 1].tolist()) != set(idx.feet_geom.tolist()):
        raise ValueError(
            f"expected exactly 4 foot-floor contacts in the training model, got geoms {geoms}"
        )
    nefc = impl.efc_force.shape[0]
    per = 4 if mj_model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL else 1
    return np.arange(nefc - 4 * per, nefc)


def foot_forces(data: mjx.Data, contact_rows: np.ndarray) -> jax.Array:
    """(4,) normal force per foot [N] from the contact rows of the constraint solver."""
    impl = data._impl
    rows = impl.efc_force[contact_rows].reshape(4, -1)
    # Pyramidal cone: the normal force is the sum over the pyramid edges.
    active = (impl.contact.dist < 0.0).astype(jnp.float32)
    return jnp.sum(rows, axis=-1) * active


def privileged(
    model: mjx.Model,
    data: mjx.Data,
    kin: Kinematics,
    command: Command,
    *,
    spec: RobotSpec,
    nominal: dict[str, np.ndarray],
    contact_rows: np.ndarray,
) -> jax.Array:
    """Sim-only state for the critic: true velocity, height, DR parameters, contact forces."""
    idx = spec.idx
    leg0 = idx.leg_ctrl[0]
    foot_force = foot_forces(data, contact_rows)
    return jnp.concatenate(
        [
            kin.lin_vel_yaw,
            jnp.atleast_1d(kin.base_pos[2]),
            jnp.atleast_1d(model.geom_friction[idx.feet_geom[0], 0]),
            jnp.atleast_1d(model.body_mass[idx.trunk_body] - nominal["trunk_mass"]) * 0.1,
            (model.body_ipos[idx.trunk_body] - nominal["trunk_ipos"]) * 10.0,
            jnp.atleast_1d(model.actuator_gainprm[leg0, 0] / nominal["leg_kp"]),
            jnp.atleast_1d(model.actuator_biasprm[leg0, 2] / nominal["leg_kd"]),
            jnp.atleast_1d(model.actuator_forcerange[leg0, 1] / nominal["leg_force"]),
            foot_force * 0.005,
            (kin.ee_pos_frame - command.ee_pos),
            kin.penetration,
        ]
    )
