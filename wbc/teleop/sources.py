"""Command sources: recorded VR streams, terminal keys and scripted experts, behind one interface.

Every source turns its operator's input into a `wbc.command.Command` through the same shaping
(`shape_command`: clipping to `CommandLimits`, the EE workspace and rate limits), so a scripted
expert's demonstrations look like a person's. A control loop asks `source.command(t)` once per
control step with the time since `reset()`; sources that run slower (a 30-90 Hz headset) hold
their last command in between.
"""

from __future__ import annotations

import dataclasses
import os
import select
import sys
from pathlib import Path
from typing import Protocol

import numpy as np

from envs.math import axis_angle_to_mat, mat_to_quat, quat_to_mat
from wbc.command import Command
from wbc.teleop.mapping import TeleopConfig, TeleopState, init_state, teleop_step
from wbc.teleop.shaping import make_command, shape_command
from wbc.teleop.stream import VRStream, load_stream


class CommandSource(Protocol):
    """Anything that produces WBC commands over time."""

    def reset(self) -> Command:
        """Restart; returns the command to hold before the first step."""
        ...

    def command(self, t: float) -> Command:
        """The command to issue at time `t` [s] since `reset()` (non-decreasing)."""
        ...

    @property
    def finished(self) -> bool:
        """True when the source has nothing more to say (end of a recording, operator quit)."""
        ...


class VRStreamSource:
    """Replays a recorded VR stream through the hand-tracking mapping (eq. 1)."""

    def __init__(self, stream: VRStream | str | Path, cfg: TeleopConfig | None = None):
        self.stream = stream if isinstance(stream, VRStream) else load_stream(stream)
        self.cfg = cfg if cfg is not None else TeleopConfig()
        self.reset()

    def reset(self) -> Command:
        self._state: TeleopState = init_state(self.cfg)
        self._next = 0
        return self._state.command

    @property
    def state(self) -> TeleopState:
        return self._state

    def command(self, t: float) -> Command:
        ts = self.stream.timestamps
        while self._next < len(ts) and ts[self._next] <= t + 1e-9:
            self._state, _ = teleop_step(self._state, self.stream.frame(self._next), self.cfg)
            self._next += 1
        return self._state.command

    @property
    def finished(self) -> bool:
        return self._next >= len(self.stream)


@dataclasses.dataclass(frozen=True)
class KeyBindings:
    """Terminal keys (one character each) and their steps.

    Attributes:
      forward/back/left/right/turn_left/turn_right: base-twist increments.
      stop: zero the base twist.
      ee_*: EE position increments (x forward, y left, z up, w.r.t. the arm base).
      pitch_up/pitch_down: EE pitch increments.
      gripper: toggle the gripper.
      home: EE back to the home pose.
      quit: end the session.
      lin_step: [m/s] per press; yaw_step: [rad/s]; ee_step: [m]; rot_step: [rad].
    """

    forward: str = "w"
    back: str = "s"
    left: str = "a"
    right: str = "d"
    turn_left: str = "q"
    turn_right: str = "e"
    stop: str = "x"
    ee_forward: str = "i"
    ee_back: str = "k"
    ee_left: str = "j"
    ee_right: str = "l"
    ee_up: str = "u"
    ee_down: str = "o"
    pitch_up: str = "["
    pitch_down: str = "]"
    gripper: str = " "
    home: str = "h"
    quit: str = "\x1b"
    lin_step: float = 0.1
    yaw_step: float = 0.2
    ee_step: float = 0.02
    rot_step: float = 0.1

    def __post_init__(self):
        keys = [getattr(self, f.name) for f in dataclasses.fields(self) if f.type == "str"]
        if any(len(k) != 1 for k in keys):
            raise ValueError(f"KeyBindings: every key must be one character, got {keys}")
        if len(set(keys)) != len(keys):
            raise ValueError(f"KeyBindings: keys must be distinct, got {keys}")


class KeyboardSource:
    """Keys from a person at a terminal -> commands (increments on a held target, then shaping).

    `press(key)` is the pure part (tests drive it); `poll()` reads whatever keys are waiting on
    stdin without blocking (inside `TerminalKeys()`, which puts the terminal in cbreak mode).
    """

    def __init__(self, cfg: TeleopConfig | None = None, keys: KeyBindings | None = None):
        self.cfg = cfg if cfg is not None else TeleopConfig()
        self.keys = keys if keys is not None else KeyBindings()
        self.reset()

    def reset(self) -> Command:
        self._target = self.cfg.home_command()
        self._command = self._target
        self._t = 0.0
        self._quit = False
        return self._command

    @property
    def target(self) -> Command:
        return self._target

    def press(self, key: str) -> None:
        """Apply one key press to the target command; unknown keys are ignored."""
        k, tw = self.keys, np.array(self._target.base_twist, dtype=np.float64)
        pos = np.array(self._target.ee_pos, dtype=np.float64)
        quat, grip = np.array(self._target.ee_quat, dtype=np.float64), float(self._target.gripper)
        twist_keys = {
            k.forward: (0, k.lin_step), k.back: (0, -k.lin_step),
            k.left: (1, k.lin_step), k.right: (1, -k.lin_step),
            k.turn_left: (2, k.yaw_step), k.turn_right: (2, -k.yaw_step),
        }  # fmt: skip
        ee_keys = {
            k.ee_forward: (0, k.ee_step), k.ee_back: (0, -k.ee_step),
            k.ee_left: (1, k.ee_step), k.ee_right: (1, -k.ee_step),
            k.ee_up: (2, k.ee_step), k.ee_down: (2, -k.ee_step),
        }  # fmt: skip
        if key in twist_keys:
            i, step = twist_keys[key]
            tw[i] += step
        elif key in ee_keys:
            i, step = ee_keys[key]
            pos[i] += step
        elif key in (k.pitch_up, k.pitch_down):
            sign = -1.0 if key == k.pitch_up else 1.0  # +pitch about y points the gripper down
            quat = mat_to_quat(quat_to_mat(quat) @ axis_angle_to_mat([0, 1, 0], sign * k.rot_step))
        elif key == k.stop:
            tw[:] = 0.0
        elif key == k.gripper:
            grip = 1.0 - grip
        elif key == k.home:
            home = self.cfg.home_command()
            pos, quat = np.array(home.ee_pos), np.array(home.ee_quat)
        elif key == k.quit:
            self._quit = True
        self._target = make_command(
            np.clip(tw, [self.cfg.limits.vx[0], self.cfg.limits.vy[0], self.cfg.limits.yaw_rate[0]],
                    [self.cfg.limits.vx[1], self.cfg.limits.vy[1], self.cfg.limits.yaw_rate[1]]),
            self.cfg.workspace.clip(pos), quat, grip,
        )  # fmt: skip

    def poll(self) -> None:
        """Apply every key waiting on stdin (non-blocking; needs a tty in cbreak mode)."""
        while select.select([sys.stdin], [], [], 0)[0]:
            ch = os.read(sys.stdin.fileno(), 1).decode(errors="ignore")
            if not ch:
                break
            self.press(ch)

    def command(self, t: float) -> Command:
        cfg = self.cfg
        self._command = shape_command(
            self._command, self._target, max(t - self._t, 0.0), cfg.limits, cfg.rate, cfg.workspace
        )
        self._t = t
        return self._command

    @property
    def finished(self) -> bool:
        return self._quit


class TerminalKeys:
    """Context manager: put stdin in cbreak mode (keys arrive unbuffered, unechoed)."""

    def __enter__(self):
        import termios
        import tty

        if not sys.stdin.isatty():
            raise RuntimeError("KeyboardSource needs an interactive terminal (stdin is not a tty)")
        self._fd = sys.stdin.fileno()
        self._old = termios.tcgetattr(self._fd)
        tty.setcbreak(self._fd)
        return self

    def __exit__(self, *exc):
        import termios

        termios.tcsetattr(self._fd, termios.TCSADRAIN, self._old)
        return False


@dataclasses.dataclass(frozen=True)
class OperatorNoise:
    """Operator-like imperfection added to scripted targets.

    Attributes:
      ee_pos_std: stationary std [m] of a smooth (Ornstein-Uhlenbeck) EE position wobble.
      ee_rot_std: stationary std [rad] of the EE orientation wobble.
      twist_std: stationary std of the base-twist wobble (m/s and rad/s).
      time_constant: correlation time [s] of the wobble (hand tremor is fast, drift slow).
    """

    ee_pos_std: float = 0.005
    ee_rot_std: float = 0.02
    twist_std: float = 0.03
    time_constant: float = 0.3

    def __post_init__(self):
        if min(self.ee_pos_std, self.ee_rot_std, self.twist_std) < 0 or self.time_constant <= 0:
            raise ValueError(f"OperatorNoise needs stds >= 0 and time_constant > 0, got {self}")


class ScriptedSource:
    """A program in the operator's seat: `set_target(...)` each step, `command(t)` as any source.

    Targets pass through the same shaping as the hand mapping, plus smooth operator noise
    (seeded), so scripted demonstrations move like teleoperated ones.
    """

    def __init__(
        self,
        cfg: TeleopConfig | None = None,
        noise: OperatorNoise | None = None,
        seed: int = 0,
    ):
        self.cfg = cfg if cfg is not None else TeleopConfig()
        self.noise = noise if noise is not None else OperatorNoise()
        self.seed = seed
        self.reset()

    def reset(self, seed: int | None = None) -> Command:
        if seed is not None:
            self.seed = seed
        self._rng = np.random.default_rng(self.seed)
        self._target = self.cfg.home_command()
        self._command = self._target
        self._ou = np.zeros(9)  # pos(3), rotvec(3), twist(3)
        self._t = 0.0
        self._done = False
        return self._command

    def set_target(
        self,
        ee_pos: np.ndarray | None = None,
        ee_quat: np.ndarray | None = None,
        base_twist: np.ndarray | None = None,
        gripper: float | None = None,
    ) -> None:
        """Update any part of the target command (others are kept)."""
        t = self._target
        self._target = make_command(
            t.base_twist if base_twist is None else base_twist,
            t.ee_pos if ee_pos is None else ee_pos,
            t.ee_quat if ee_quat is None else ee_quat,
            t.gripper if gripper is None else gripper,
        )

    def finish(self) -> None:
        self._done = True

    @property
    def target(self) -> Command:
        return self._target

    def command(self, t: float) -> Command:
        dt = max(t - self._t, 0.0)
        self._t = t
        n = self.noise
        if dt > 0:
            a = np.exp(-dt / n.time_constant)
            std = np.repeat([n.ee_pos_std, n.ee_rot_std, n.twist_std], 3)
            self._ou = a * self._ou + np.sqrt(1 - a * a) * std * self._rng.standard_normal(9)
        tgt = self._target
        pos = np.asarray(tgt.ee_pos, np.float64) + self._ou[0:3]
        rv = self._ou[3:6]
        R = quat_to_mat(tgt.ee_quat)
        if np.linalg.norm(rv) > 0:
            R = axis_angle_to_mat(rv, np.linalg.norm(rv)) @ R
        twist = np.asarray(tgt.base_twist, np.float64)
        twist = twist + self._ou[6:9] * (np.abs(twist) > 1e-6)  # no wobble while standing still
        noisy = make_command(twist, pos, mat_to_quat(R), tgt.gripper)
        cfg = self.cfg
        self._command = shape_command(self._command, noisy, dt, cfg.limits, cfg.rate, cfg.workspace)
        return self._command

    @property
    def finished(self) -> bool:
        return self._done
