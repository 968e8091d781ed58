"""Proprioception: what the skill policy reads of an episode's recorded qpos.

The kinds, recorded in the policy's data spec (`skills.act.config.ACTSpec.proprio`):

- "robot": our robot's recorded qpos (27: root 7, legs 12, arm 6, fingers 2, as
  `wbc.teleop.rollout` records it) through `envs.robot.proprio_from_qpos`: gravity in the trunk
  frame, joint angles and the gripper opening. The free joint's world position and yaw never
  reach the policy: a real robot does not know them, and a policy that reads them learns where
  in the scene it stood during the demos instead of what it sees.
- "qpos": the recorded vector as is, for data of other robots (LeRobot datasets) whose layout
  we do not know; checkpoints from before the spec had the field were trained this way.
- "privileged": "robot" plus the task target's position in the base's yaw frame (relative to
  the trunk), read from a 30-wide vector (recorded qpos + the target's world position,
  `skills.data.privileged`). A simulator-only bound on what imitation through the WBC reaches
  when perception is perfect; such a policy cannot deploy (export refuses it).
- "robot_hand", "privileged_hand": the same with the EE site's position relative to the trunk
  in the trunk's yaw frame appended (`envs.robot.hand_position`: the arm's forward kinematics,
  computed from the same qpos, so the exported skill and the runtime derive it too). The
  imitated command is an EE pose; with the hand's own position given, the policy need not learn
  the arm's kinematics to place it.

`proprio_kind` picks "robot" for vectors of the robot's recorded size, so a run never has to be
told; the same function then builds the state at training, in the exported artifact's golden
inputs and at deployment (`runtime.skill.proprio_from_state` builds the same vector from a
driver's `RobotState`).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from envs import robot

Proprio = Literal["qpos", "robot", "privileged", "robot_hand", "privileged_hand"]
PROPRIO_KINDS: tuple[str, ...] = ("qpos", "robot", "privileged", "robot_hand", "privileged_hand")
TARGET_SIZE = 3  # the privileged target position appended to the recorded qpos
PRIVILEGED_QPOS = robot.RECORDED_QPOS + TARGET_SIZE


def with_hand(kind: str) -> str:
    """The kind that also reads the hand's position ("robot" -> "robot_hand")."""
    check_kind(kind)
    if kind == "qpos":
        raise ValueError("the hand position needs our robot's qpos, not proprio 'qpos'")
    return kind if kind.endswith("_hand") else f"{kind}_hand"


def is_privileged(kind: str) -> bool:
    """Whether the kind reads the simulator's target position (never deployable)."""
    return kind.startswith("privileged")


def proprio_kind(qpos_dim: int) -> Proprio:
    """ "robot" for our robot's recorded qpos (`envs.robot.RECORDED_QPOS` wide), else "qpos"."""
    return "robot" if int(qpos_dim) == robot.RECORDED_QPOS else "qpos"


def check_kind(kind: str) -> None:
    if kind not in PROPRIO_KINDS:
        raise ValueError(f"proprio must be one of {PROPRIO_KINDS}, got {kind!r}")


def state_dim(kind: str, qpos_dim: int) -> int:
    """S, the policy's state size, for recorded qpos of width `qpos_dim`."""
    check_kind(kind)
    if kind == "qpos":
        return int(qpos_dim)
    size = robot.PROPRIO_SIZE + (TARGET_SIZE if is_privileged(kind) else 0)
    return size + (robot.HAND_SIZE if kind.endswith("_hand") else 0)


def qpos_dim(kind: str, state_dim: int) -> int:
    """Width of the vector the policy takes for a state of `state_dim` (inverse of `state_dim`)."""
    check_kind(kind)
    if kind == "qpos":
        return int(state_dim)
    return PRIVILEGED_QPOS if is_privileged(kind) else robot.RECORDED_QPOS


def state_from_qpos(qpos, kind: str):
    """The policy state (..., S) of recorded qpos (..., nq); numpy or jax, as the input."""
    check_kind(kind)
    if kind == "qpos":
        return qpos
    state = privileged_state(qpos) if is_privileged(kind) else robot.proprio_from_qpos(qpos)
    if not kind.endswith("_hand"):
        return state
    xp = getattr(qpos, "__array_namespace__", lambda: np)()
    hand = robot.hand_position(qpos[..., : robot.RECORDED_QPOS])
    return xp.concatenate([state, hand.astype(state.dtype)], axis=-1)


def privileged_state(qpos):
    """(..., PROPRIO_SIZE + 3): the robot's proprio and the target's offset from the trunk in the
    trunk's yaw frame, of a (..., PRIVILEGED_QPOS) vector (recorded qpos, target world xyz)."""
    xp = getattr(qpos, "__array_namespace__", lambda: np)()
    if qpos.shape[-1] != PRIVILEGED_QPOS:
        raise ValueError(
            f"privileged proprio needs (..., {PRIVILEGED_QPOS}) (recorded qpos "
            f"{robot.RECORDED_QPOS} + target xyz), got shape {qpos.shape}"
        )
    local = robot.to_yaw_frame(qpos, qpos[..., robot.RECORDED_QPOS :] - qpos[..., 0:3])
    return xp.concatenate([robot.proprio_from_qpos(qpos[..., : robot.RECORDED_QPOS]), local], -1)


def episode_state(qpos: np.ndarray, kind: str) -> np.ndarray:
    """(T, S) float32 state of one episode's (T, nq) qpos."""
    return np.asarray(state_from_qpos(np.asarray(qpos, np.float64), kind), np.float32)
