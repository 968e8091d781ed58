"""One teleoperated episode in C MuJoCo: command source -> low-level controller -> physics, with
cameras rendered at their own rate.

Control runs at `control_hz` (50 Hz, the WBC's rate) with `physics substeps` of the model's
timestep in between; frames (proprioception, images, the command) are recorded at `record_hz`,
which must divide the control rate, so the renderer only runs on recorded steps. The operator
is asked for a command at each recorded frame and that command is held until the next one: one
action per frame, exactly what a learned skill acting at the recorded rate sends. The controller
is anything with the `LowLevelController` shape: `reset(model, data)` and
`__call__(data, command) -> ctrl (nu,)` (wbc.controller's decoupled IK arm or the trained WBC).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import mujoco
import numpy as np

from envs import robot
from envs.scenes.base import Scene, SceneVariant
from runtime.skill import hold_steps
from wbc.command import COMMAND_SIZE, Command


class LowLevelController(Protocol):
    def reset(self, mj_model: mujoco.MjModel, mj_data: mujoco.MjData) -> None: ...

    def __call__(self, mj_data: mujoco.MjData, command: Command) -> np.ndarray: ...


class Operator(Protocol):
    """A command source that may read sim state (scripted experts); teleop sources ignore it."""

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> Command: ...

    def command(self, t: float, model: mujoco.MjModel, data: mujoco.MjData) -> Command: ...

    @property
    def finished(self) -> bool: ...


@dataclasses.dataclass(frozen=True)
class RolloutConfig:
    """Episode timing.

    Attributes:
      control_hz: command / controller rate.
      record_hz: frames recorded (and cameras rendered) per second; divides control_hz.
      max_seconds: episode time limit (None: the scene's `episode_seconds`).
      settle_seconds: unrecorded stand-still before the operator starts (the robot lands on
        its feet, objects settle).
      tail_seconds: recorded time after the operator finishes (the end of the demo at rest).
      stop_after_success: end the demo `tail_seconds` after the task is done, as a
        teleoperator stops recording then: in scenes whose success latches (a press) when the
        detector first fires, in the others (an object lifted, a door open) once it has held
        for `success_hold_seconds` without a break. The end label (the demo's last frames)
        then marks the event, so a skill trained on it signals the end when the task is done,
        not at the expert's withdrawal or at the time limit (ground grasps ran to the 12 s
        limit, so their end frames were wherever the clock stopped).
      success_hold_seconds: how long a non-latching detector must hold before the demo ends.
    """

    control_hz: float = 50.0
    record_hz: float = 25.0
    max_seconds: float | None = None
    settle_seconds: float = 0.5
    tail_seconds: float = 0.4
    stop_after_success: bool = True
    success_hold_seconds: float = 0.5

    def __post_init__(self):
        if self.success_hold_seconds < 0 or self.tail_seconds < 0:
            raise ValueError("RolloutConfig success_hold_seconds and tail_seconds must be >= 0")
        # The rule a skill's actions are held by at deploy time: one recorded frame per action.
        try:
            hold_steps(self.record_hz, self.control_hz)
        except ValueError as e:
            raise ValueError(f"RolloutConfig record_hz / control_hz: {e}") from None

    @property
    def record_every(self) -> int:
        return hold_steps(self.record_hz, self.control_hz)


@dataclasses.dataclass(frozen=True)
class Rollout:
    """A recorded episode.

    Attributes:
      qpos: (T, 27) robot qpos (root 7, legs 12, arm 6, fingers 2).
      qvel: (T, 26) robot qvel (root 6, legs 12, arm 6, fingers 2).
      images: camera -> (T, H, W, 3) uint8 (empty without a renderer).
      command: (T, 11) commands sent (wbc.command layout).
      success: the scene's success detector at the end (at any recorded step for scenes whose
        success latches, e.g. a button press); False when it already held after the settle.
      seconds: simulated episode time (recorded part).
      retries: expert recoveries used (0 for non-scripted operators).
      diverged: physics went non-finite (the episode was cut there).
      first_success_s: simulated time [s] from the operator's start to the first recorded step
        at which the scene's detector held (a completion time; for a scene whose success does
        not latch the episode may still end unsolved). None: it never held, or the episode was
        solved before the operator acted or diverged.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    images: dict[str, np.ndarray]
    command: np.ndarray
    success: bool
    seconds: float
    retries: int = 0
    diverged: bool = False
    first_success_s: float | None = None

    @property
    def length(self) -> int:
        return int(self.qpos.shape[0])


def robot_state_index(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """qpos (27,) and qvel (26,) addresses of the robot's joints in a scene model."""
    idx = robot.RobotIndex.from_model(model)
    qpos = np.concatenate(
        [np.arange(idx.root_qpos, idx.root_qpos + 7), idx.leg_qpos, idx.arm_qpos, idx.finger_qpos]
    )
    fv = np.array([model.jnt_dofadr[model.joint(n).id] for n in robot.FINGER_JOINTS])
    qvel = np.concatenate(
        [np.arange(idx.root_qvel, idx.root_qvel + 6), idx.leg_qvel, idx.arm_qvel, fv]
    )
    return qpos, qvel


def run_episode(
    scene: Scene,
    variant: SceneVariant,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    controller: LowLevelController,
    operator: Operator,
    renderer: Any | None = None,
    cfg: RolloutConfig | None = None,
) -> Rollout:
    """Reset the scene, settle, then run the operator through the controller until it finishes
    (plus a short tail) or the time limit.

    Args:
      scene, variant, model, data: the built scene (`scene.build(variant)`).
      controller: command -> actuator targets.
      operator: command source (e.g. a `ScriptedExpert`).
      renderer: `envs.render.CameraRenderer` or None (no images).
      cfg: timing.

    Returns:
      The recorded `Rollout`.
    """
    cfg = cfg if cfg is not None else RolloutConfig()
    substeps = int(round(1.0 / (cfg.control_hz * model.opt.timestep)))
    if substeps < 1:
        raise ValueError(f"control_hz {cfg.control_hz} is faster than the physics rate")
    max_s = cfg.max_seconds if cfg.max_seconds is not None else scene.episode_seconds
    qi, vi = robot_state_index(model)

    scene.reset(model, data, variant)
    controller.reset(model, data)
    hold = operator.reset(model, data)
    for _ in range(int(round(cfg.settle_seconds * cfg.control_hz))):
        data.ctrl[:] = controller(data, hold)
        mujoco.mj_step(model, data, nstep=substeps)
    operator.reset(model, data)  # re-anchor on the settled pose
    # Solved before the operator acted (a plate within the resting gripper's reach): not a
    # demonstration of the task, whatever happens next.
    solved_at_start = scene.success(model, data, variant)

    qpos, qvel, cmds, frames = [], [], [], {}
    n_steps = int(round(max_s * cfg.control_hz))
    tail = int(round(cfg.tail_seconds * cfg.control_hz))
    diverged = False
    fired = False  # the task is done: a latching detector fired, another held long enough
    first_success_s: float | None = None
    held_since: float | None = None  # a non-latching detector's current hold began then
    for step in range(n_steps):
        t = step / cfg.control_hz
        if step % cfg.record_every == 0:
            # A zero-order hold at the recording rate: the recorded action is the command the
            # robot tracks until the next frame, as a skill acting at this rate will send it.
            cmd = operator.command(t, model, data)
            qpos.append(data.qpos[qi].copy())
            qvel.append(data.qvel[vi].copy())
            cmds.append(np.asarray(cmd.to_array(), np.float32))
            if renderer is not None:
                rgb, _ = renderer.render(data)
                for k, img in rgb.items():
                    frames.setdefault(k, []).append(img)
        data.ctrl[:] = controller(data, cmd)
        mujoco.mj_step(model, data, nstep=substeps)
        if not np.all(np.isfinite(data.qpos)):
            diverged = True
            break
        # The detector at recorded steps (read-only: it reads positions): until it first holds
        # in a latching scene (fired from then on), every frame until the task is done in the
        # others (a hold must last `success_hold_seconds`).
        now = (step + 1) / cfg.control_hz
        latches = scene.success_latches
        if step % cfg.record_every == 0 and not fired and (first_success_s is None or not latches):
            ok = scene.success(model, data, variant)
            if ok and first_success_s is None:
                first_success_s = now
            if not latches:
                held_since = (now if held_since is None else held_since) if ok else None
        if latches:
            fired = first_success_s is not None
        elif held_since is not None and now - held_since >= cfg.success_hold_seconds - 1e-9:
            fired = True
        if operator.finished or (fired and cfg.stop_after_success):
            tail -= 1
            if tail < 0:
                break
    # A latching scene succeeded when it fired; in the others the detector must hold at the end
    # (an object dropped during the tail is a failure).
    done = scene.success_latches and fired
    success = not diverged and not solved_at_start and (done or scene.success(model, data, variant))
    command = np.stack(cmds) if cmds else np.zeros((0, COMMAND_SIZE), np.float32)
    return Rollout(
        qpos=np.stack(qpos).astype(np.float32),
        qvel=np.stack(qvel).astype(np.float32),
        images={k: np.stack(v) for k, v in frames.items()},
        command=command,
        success=bool(success),
        seconds=len(qpos) / cfg.record_hz,
        retries=int(getattr(operator, "retries", 0)),
        diverged=diverged,
        first_success_s=None if diverged or solved_at_start else first_success_s,
    )
