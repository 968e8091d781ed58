"""The deployed robot: `skills.interface.RobotInterface` over a runtime driver and control loop.

Skills send `wbc.command.Command`s; this robot hands them as the high-level command to a
`runtime.loop.ControlLoop`, whose policy (the exported WBC step, `runtime.policy.ArtifactPolicy`,
or the in-process `ControllerPolicy` below) turns them into joint targets that pass the runtime's
safety rules before the driver (C MuJoCo sim, or the Unitree UDP stub) applies them. So a skill
drives exactly the path a real deployment drives, FSM and clamps included; one `step()` is one
deadline-scheduled control tick.

The base pose the navigation skill needs comes from `pose`, a callable given by the owner: in
sim the simulator's ground truth stands in for the localisation a real robot would run.
`observers` are called after every tick (detectors, video), so recording stays out of the skills.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from envs import robot
from runtime.clock import Clock
from runtime.drivers.sim import actuator_gains  # noqa: F401  (re-exported for skills.deploy)
from runtime.loop import ControlLoop
from runtime.robot_io import Driver
from runtime.safety import Mode, Operator, PolicyOutput, SafetyConfig, stand_progress
from skills.interface import Pose2D
from wbc.command import (  # noqa: F401  (re-exported: the loop's command mapping)
    COMMAND_KEYS,
    TWIST_KEY,
    Command,
    command_from_inputs,
    command_inputs,
)

# The pose the robot holds before a skill speaks: standing still, the arm at the stow pose the
# navigation skill also uses when no command was sent yet, the gripper open.
HOLD = Command(
    base_twist=np.zeros(3, np.float32),
    ee_pos=np.array([0.45, 0.0, 0.25], np.float32),
    ee_quat=np.array([1.0, 0.0, 0.0, 0.0], np.float32),
    gripper=np.float32(0.0),
)


class ControllerPolicy:
    """A `wbc.controller` low-level controller as the runtime loop's policy (the in-process path).

    The controller computes its observation from the simulator's full state (`data`: root pose
    and velocity, which the driver's `RobotState` does not carry), so this path exists only in
    simulation; the exported artifact is what runs from `RobotState` alone. `kp`/`kd` are the
    gains the controller was trained with (the PD law now runs in the driver, not in the model).
    """

    def __init__(self, controller, model: mujoco.MjModel, data: mujoco.MjData, kp, kd):
        self.controller, self.model, self.data = controller, model, data
        self.kp, self.kd = np.asarray(kp, float), np.asarray(kd, float)
        idx = robot.RobotIndex.from_model(model)
        self._joints = np.concatenate([idx.leg_ctrl, idx.arm_ctrl])
        self._gripper = idx.gripper_ctrl

    def reset(self) -> None:
        self.controller.reset(self.model, self.data)

    def __call__(self, state, cmd: Mapping[str, np.ndarray]) -> PolicyOutput:
        ctrl = self.controller(self.data, command_from_inputs(cmd))
        return PolicyOutput(
            q=np.asarray(ctrl[self._joints], float),
            kp=self.kp,
            kd=self.kd,
            gripper=float(ctrl[self._gripper]),
        )


class StartupError(RuntimeError):
    """The robot did not reach POLICY mode (a safety fault during stand-up)."""


class RuntimeRobot:
    """`RobotInterface` over `ControlLoop(driver, policy, safety, clock)` (module docstring).

    Args:
      pose: () -> (x, y, yaw) of the base in the map frame.
      observers: called with this robot after every control tick.
      images: () -> {camera name: (H, W, 3) uint8} for `observe()` (learned skills), or None.
    """

    def __init__(
        self,
        driver: Driver,
        policy,
        safety: SafetyConfig,
        clock: Clock,
        pose: Callable[[], tuple[float, float, float]],
        *,
        observers: Sequence[Callable[[RuntimeRobot], None]] = (),
        images: Callable[[], dict[str, np.ndarray]] | None = None,
    ):
        self.driver, self.clock, self._pose, self._images = driver, clock, pose, images
        self.observers = list(observers)
        self._command: Command | None = None
        self._stamp = clock.now()
        self.loop = ControlLoop(driver, policy, safety, clock, self._operator, self._high_level)
        self._t0 = clock.now()
        self._deadline: float | None = None
        self.estop = False

    # ---- what the loop reads -------------------------------------------------------------------

    def _operator(self, tick: int, now: float) -> Operator:
        # Stand up, then hand over to the policy once standing; DAMPING is never left on its own.
        return Operator(estop=self.estop, stand_up=True, start_policy=True)

    def _high_level(self) -> tuple[Mapping[str, np.ndarray], float]:
        return command_inputs(self._command or HOLD), self._stamp

    # ---- RobotInterface ------------------------------------------------------------------------

    @property
    def control_dt(self) -> float:
        return self.loop.safety.control_dt

    @property
    def last_command(self) -> Command | None:
        return self._command

    @property
    def mode(self) -> Mode:
        return self.loop.state.mode

    @property
    def fault(self) -> str:
        """Why the loop entered DAMPING ("" while it has not)."""
        return self.loop.state.reason if self.mode == Mode.DAMPING else ""

    def time(self) -> float:
        return self.clock.now() - self._t0

    def base_pose(self) -> Pose2D:
        return Pose2D(*self._pose())

    def observe(self) -> dict[str, Any]:
        obs: dict[str, Any] = {"state": self.driver.observe(), "base_pose": self._pose()}
        if self._images is not None:
            obs.update(self._images())
        return obs

    def send(self, command: Command) -> None:
        self._command, self._stamp = command, self.clock.now()

    def step(self) -> None:
        if self._deadline is None:
            self._deadline = self.clock.now()
        self.loop.run(1)
        # The tick's period ends at the next deadline: robot time is then the time physics
        # reached, as `KinematicBase` defines "send, then step" (a FakeClock jumps there). The
        # deadline accumulates as the loop's does, so both name the same float.
        self._deadline += self.control_dt
        self.clock.sleep_until(self._deadline)
        for observe in self.observers:
            observe(self)

    # ---- deployment ----------------------------------------------------------------------------

    def start(self, max_seconds: float, hold: Callable[[], Command] = lambda: HOLD) -> float:
        """Stand up and enter POLICY mode; returns the seconds it took.

        Args:
          hold: the command sent while standing up and left as the last command, so the first
            skill keeps its arm part (e.g. the hand where it is: the policy then takes over
            without a jump of the arm target).

        Raises:
          StartupError: safety went to DAMPING, or POLICY was not reached in `max_seconds`.
        """
        self.send(hold())
        for _ in range(int(np.ceil(max_seconds / self.control_dt))):
            # The command is read by the tick that enters POLICY: take the hand's pose afresh
            # for that tick only (`hold` may be slow), and keep the first one's stamp fresh.
            due = stand_progress(self.loop.safety, self.loop.state, self.clock.now()) >= 1.0
            self.send(hold() if self.mode == Mode.STAND_UP and due else self._command or HOLD)
            self.step()
            if self.mode == Mode.POLICY:
                return self.time()
            if self.mode == Mode.DAMPING:
                raise StartupError(f"safety stopped the stand-up: {self.loop.state.reason}")
        raise StartupError(f"not in POLICY mode after {max_seconds:.1f} s (mode {self.mode.name})")
