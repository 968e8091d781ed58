"""Scripted-operator settings: the phase of a script, joystick station keeping, the expert config
and the settings each controller gets."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from envs.math import wrap_angle
from wbc.task.config import CommandConfig
from wbc.teleop.shaping import RateLimits
from wbc.teleop.sources import OperatorNoise


@dataclasses.dataclass(frozen=True)
class Phase:
    """One step of a script.

    Attributes:
      name: for logs.
      target: (model, data) -> ((3,) EE world position, (3, 3) EE world rotation), or None to
        hold the current target (the last world target with `ExpertConfig.hold_world`, else the
        last command).
      gripper: 0 open / 1 closed (None keeps the previous).
      tol: position tolerance [m] that ends the phase (None: only the timeout ends it).
      timeout: [s].
      min_time: [s] the phase lasts at least this long (settling, closing the jaws).
      check: optional (model, data) -> bool; False at the end of this phase triggers a retry.
      base_tol: [m] the phase also waits until the trunk is this close to the expert's base goal
        (`ScriptedExpert.base_goal`; the joystick drives it there).
      ee_speed: [m/s] the operator's hand speed in this phase (None: `ExpertConfig.rate`), e.g.
        slow for the last centimetres to an object.
      pushed_tol: [m] the phase gives up (logged "pushed", then a retry like a failed check) when
        the expert's object (`ScriptedExpert.watched`) has moved this far horizontally since the
        phase began: the hand is pushing it, and a person backs off and re-aims instead of
        chasing it. None: never. With retries spent, the phase goes on.
    """

    name: str
    target: Callable[[Any, Any], tuple[np.ndarray, np.ndarray]] | None
    gripper: float | None = None
    tol: float | None = 0.015
    timeout: float = 3.0
    min_time: float = 0.0
    check: Callable[[Any, Any], bool] | None = None
    base_tol: float | None = None
    ee_speed: float | None = None
    pushed_tol: float | None = None


@dataclasses.dataclass(frozen=True)
class BaseHold:
    """Station keeping through the joystick: a person nudges it when the robot creeps.

    The expert anchors the base (trunk xy and heading) when it engages and commands a twist
    proportional to the drift from that anchor, in the trunk's yaw frame, beyond a deadzone. A
    whole-body policy moves its feet while it pitches or crouches for the arm; without this, the
    base walks over low targets and puts them outside the workspace the WBC was trained on.

    Attributes:
      enabled: on for controllers whose base moves (`expert_config_for` turns it on for the
        learned WBC); the decoupled baseline stands still and ignores twist.
      gain: [1/s] commanded speed per metre of drift.
      yaw_gain: [1/s] commanded yaw rate per radian of heading drift.
      deadzone: [m] drift the operator does not react to.
      yaw_deadzone: [rad].
      max_speed: [m/s] cap on the corrective speed.
      max_yaw_rate: [rad/s].
    """

    enabled: bool = False
    gain: float = 1.5
    yaw_gain: float = 1.5
    deadzone: float = 0.02
    yaw_deadzone: float = 0.03
    max_speed: float = 0.3
    max_yaw_rate: float = 0.5

    def twist(
        self, anchor_xy: np.ndarray, anchor_yaw: float, xy: np.ndarray, yaw: float
    ) -> np.ndarray:
        """(3,) corrective [vx, vy, yaw rate] in the trunk's yaw frame."""
        c, s = np.cos(yaw), np.sin(yaw)
        err = np.array([[c, s], [-s, c]]) @ (np.asarray(anchor_xy) - np.asarray(xy))
        dist = float(np.linalg.norm(err))
        speed = min(self.gain * max(dist - self.deadzone, 0.0), self.max_speed)
        v = err / dist * speed if dist > 0 else np.zeros(2)
        yaw_err = wrap_angle(anchor_yaw - yaw)
        w = np.sign(yaw_err) * min(
            self.yaw_gain * max(abs(yaw_err) - self.yaw_deadzone, 0.0), self.max_yaw_rate
        )
        return np.array([v[0], v[1], w])


@dataclasses.dataclass(frozen=True)
class ExpertConfig:
    """Scripted-operator knobs.

    Attributes:
      noise: operator noise of the scripted source.
      rate: rate limits (slower than a person's peak, like careful teleop).
      max_retries: recoveries per episode.
      offset_std: std [m] of the per-episode grasp/contact point offset.
      timing_jitter: relative jitter of phase min-times.
      command: command-frame definition; must match the controller's (`DecoupledController`'s
        `command_cfg`, or the WBC checkpoint's `task.command`).
      base_hold: joystick station keeping and base positioning (see `BaseHold`).
      servo_gain: [1/s] the operator's visual servoing: the commanded EE target moves by this
        times the EE error per second (integral action), so a controller's steady offset is
        corrected the way a person corrects what they see. 0 commands the target as is. An
        expert whose `servo` is False (the shelf's) never servos.
      servo_max: [m] bound on that correction.
      servo_contact_leak: [1/s] while the hand touches a fixed surface (a table, the floor, a
        shelf board: geoms welded to the world), the correction stops pushing it down: its
        downward part decays at this rate instead of integrating, as a person stops pressing
        when the gripper meets the table. Without it, the correction built against a policy's
        free-space height bias presses the hand into the table and shoves the trunk back while
        the jaws close. 0: off.
      pushed_tol: [m] a pick's approach (`above`, `down`) gives up and retries when the object
        has moved this far horizontally since the phase began (`Phase.pushed_tol`). None: the
        hand follows the object wherever it is pushed.
      hold_world: a phase without a target (closing the jaws, letting go) keeps the hand at the
        last world target, re-expressed in the command frame each step, as a person keeps a hand
        still on an object while the robot under it moves. False keeps the last command, fixed
        in the trunk's frame, so the hand goes wherever the trunk drifts.
      pause_before_close: [s] a pick's hand stays still on the object, jaws open, this long
        before they close, as a teleoperator settles over an object before pinching. Without it
        the close follows a moving hand (the last approach sweeps ~10 cm in its last second), so
        a policy that imitates it must time the close within a fraction of a second; after a
        pause the close follows a still hand. 0 (the default): none, because the shipped WBC
        does not hold the hand still on a floor object; it runs past and pushes it
        (docs/notes/skills-cpu.md, "Late, early or missed").
    """

    noise: OperatorNoise = dataclasses.field(default_factory=OperatorNoise)
    rate: RateLimits = dataclasses.field(
        default_factory=lambda: RateLimits(ee_speed=0.35, ee_angular_speed=1.5)
    )
    max_retries: int = 2
    offset_std: float = 0.004
    timing_jitter: float = 0.2
    command: CommandConfig = dataclasses.field(default_factory=CommandConfig)
    base_hold: BaseHold = dataclasses.field(default_factory=BaseHold)
    servo_gain: float = 0.0
    servo_max: float = 0.08
    servo_contact_leak: float = 0.0
    pushed_tol: float | None = None
    hold_world: bool = False
    pause_before_close: float = 0.0

    def __post_init__(self):
        if not self.pause_before_close >= 0.0:
            raise ValueError(f"pause_before_close must be >= 0 s, got {self.pause_before_close}")


def expert_config_for(controller: object) -> ExpertConfig:
    """Expert settings for `controller`: its command frame (`command_cfg`, e.g. a WBC
    checkpoint's `task.command`; the default frame for controllers that do not name one), and,
    for controllers whose base moves (`moves_base`, the learned WBC), joystick base control,
    visual servoing and world-fixed holds. The decoupled baseline stands still and integrates its
    own IK error.

    `hold_world` is on for the learned WBC because an operator keeps the hand on the object
    while the robot under it moves. `servo_contact_leak` is on for it too: the servo stops
    pressing the hand into the table."""
    moves_base = bool(getattr(controller, "moves_base", False))
    return ExpertConfig(
        command=getattr(controller, "command_cfg", None) or CommandConfig(),
        base_hold=BaseHold(enabled=moves_base),
        servo_gain=1.0 if moves_base else 0.0,
        servo_contact_leak=5.0 if moves_base else 0.0,
        hold_world=moves_base,
    )
