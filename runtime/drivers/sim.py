"""The C MuJoCo driver: a full scene model stepped at its own physics rate, PD inside.

The motors' PD law runs inside physics through the model's position actuators, whose gains are
rewritten from each command (kp -> gainprm/biasprm, the velocity target folded into the set
point: kp (q* - q) + kd (dq* - dq) = kp ((q* + kd/kp dq*) - q) - kd dq), so MuJoCo integrates the
stiff servos implicitly (`implicitfast`) exactly as in the scenes; feed-forward torque goes to
`qfrc_applied`. Each actuator's `forcerange` is the motor's torque saturation. The driver takes
ownership of the model it is given (it edits actuator gains in place).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from envs import robot
from runtime.clock import Clock, FakeClock
from runtime.robot_io import JointCommand, RobotState


@dataclasses.dataclass(frozen=True)
class SimConfig:
    control_dt: float = 0.02  # one `step()`; a whole number of model timesteps
    camera_height: int = 240
    camera_width: int = 320


@dataclasses.dataclass(frozen=True)
class SimIds:
    """Addresses of the policy joints and sensors in one compiled model (the sim driver's, and
    `wbc.artifact_controller`'s, which reads a `RobotState` from a caller's `MjData`)."""

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    gripper_ctrl: int
    finger_qpos: int
    quat: slice
    gyro: slice
    acc: slice
    feet: frozenset[int]
    foot_order: tuple[int, ...]
    root_qpos: int  # free joint: position, then quaternion
    root_qvel: int  # free joint: world linear velocity, then body angular velocity

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> SimIds:
        idx = robot.RobotIndex.from_model(model)

        def sensor(name):
            s = model.sensor(name)
            return slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))

        return cls(
            qpos=np.concatenate([idx.leg_qpos, idx.arm_qpos]),
            qvel=np.concatenate([idx.leg_qvel, idx.arm_qvel]),
            ctrl=np.concatenate([idx.leg_ctrl, idx.arm_ctrl]),
            gripper_ctrl=idx.gripper_ctrl,
            finger_qpos=int(idx.finger_qpos[0]),
            quat=sensor("trunk_quat"),
            gyro=sensor("gyro"),
            acc=sensor("accelerometer"),
            feet=frozenset(int(g) for g in idx.feet_geom),
            foot_order=tuple(int(g) for g in idx.feet_geom),
            root_qpos=int(idx.root_qpos),
            root_qvel=int(idx.root_qvel),
        )


def actuator_gains(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kd) of the leg then arm position actuators of `model` (policy joint order): the gains
    a deploy-step artifact's targets were exported for."""
    ctrl = SimIds.from_model(model).ctrl
    return model.actuator_gainprm[ctrl, 0].copy(), -model.actuator_biasprm[ctrl, 2].copy()


def apply_command(
    model: mujoco.MjModel, data: mujoco.MjData, ids: SimIds, cmd: JointCommand
) -> None:
    """Write a JointCommand into the position actuators (gains, set points) and qfrc_applied."""
    kp, kd = np.asarray(cmd.kp, float), np.asarray(cmd.kd, float)
    model.actuator_gainprm[ids.ctrl, 0] = kp
    model.actuator_biasprm[ids.ctrl, 1] = -kp
    model.actuator_biasprm[ids.ctrl, 2] = -kd
    fold = np.where(kp > 1e-9, kd / np.where(kp > 1e-9, kp, 1.0), 0.0) * cmd.dq
    data.ctrl[ids.ctrl] = cmd.q + fold
    data.ctrl[ids.gripper_ctrl] = cmd.gripper
    data.qfrc_applied[:] = 0.0
    data.qfrc_applied[ids.qvel] = cmd.tau


def foot_contacts(data: mujoco.MjData, ids: SimIds) -> np.ndarray:
    touching = set()
    for c in data.contact[: data.ncon]:
        if c.dist <= 0:
            touching.update(int(g) for g in c.geom if int(g) in ids.feet)
    return np.array([g in touching for g in ids.foot_order])


def read_state(data: mujoco.MjData, ids: SimIds, stamp: float, tick: int) -> RobotState:
    return RobotState(
        joint_pos=data.qpos[ids.qpos].copy(),
        joint_vel=data.qvel[ids.qvel].copy(),
        joint_tau=data.actuator_force[ids.ctrl].copy() + data.qfrc_applied[ids.qvel],
        gripper_pos=float(data.qpos[ids.finger_qpos]),
        base_quat=data.sensordata[ids.quat].copy(),
        base_gyro=data.sensordata[ids.gyro].copy(),
        base_acc=data.sensordata[ids.acc].copy(),
        foot_contact=foot_contacts(data, ids),
        stamp=stamp,
        tick=tick,
        base_pos=data.qpos[ids.root_qpos : ids.root_qpos + 3].copy(),
        base_lin_vel=data.qvel[ids.root_qvel : ids.root_qvel + 3].copy(),
    )


class MujocoDriver:
    """Driver over C MuJoCo; `model` defaults to the robot with full collisions on a floor.

    Args:
      clock: stamps states; share it with the loop (default: a FakeClock of sim time).
      keyframe: reset pose (the standing HOME keyframe when the model has it).
    """

    def __init__(
        self,
        model: mujoco.MjModel | None = None,
        cfg: SimConfig | None = None,
        clock: Clock | None = None,
        keyframe: str | None = robot.HOME_KEY,
    ):
        self.cfg = cfg or SimConfig()
        self.model = model if model is not None else robot.load_model("full")
        self.data = mujoco.MjData(self.model)
        self.clock = clock or FakeClock()
        ratio = self.cfg.control_dt / self.model.opt.timestep
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"control_dt {self.cfg.control_dt} is not a multiple of the timestep {self.model.opt.timestep}"
            )
        self.n_substeps = int(round(ratio))
        self.ids = SimIds.from_model(self.model)
        if keyframe is not None and self.model.nkey:
            mujoco.mj_resetDataKeyframe(self.model, self.data, self.model.key(keyframe).id)
        mujoco.mj_forward(self.model, self.data)
        self._tick = 0
        self._stamp = self.clock.now()
        self._renderer: mujoco.Renderer | None = None

    def observe(self) -> RobotState:
        return read_state(self.data, self.ids, self._stamp, self._tick)

    def send(self, cmd: JointCommand) -> None:
        apply_command(self.model, self.data, self.ids, cmd)

    def step(self) -> None:
        for _ in range(self.n_substeps):
            mujoco.mj_step(self.model, self.data)
        # mj_step evaluates sensors and contacts before it integrates, so after it they describe
        # the state one timestep ago; one forward pass makes every RobotState field (IMU, foot
        # contact, joints) the same instant, as a policy that reads qpos/qvel directly sees it.
        mujoco.mj_forward(self.model, self.data)
        self._tick += 1
        self._stamp = self.clock.now()

    def render(self, camera: str) -> np.ndarray:
        """(H, W, 3) uint8 RGB from a named camera (head_cam, wrist_cam, a scene camera)."""
        if self._renderer is None:
            self._renderer = mujoco.Renderer(
                self.model, self.cfg.camera_height, self.cfg.camera_width
            )
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
