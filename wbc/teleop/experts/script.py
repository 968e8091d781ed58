"""The phase runner every scripted expert shares.

An expert is a list of phases. Each phase sets a world-frame EE target (converted to the command
frame of `wbc.controller.command_frame`, the one the controllers map it back with), a gripper
state and a base twist, and ends when the EE is there (or a timeout passes). Per-episode
randomness (seeded): grasp offsets, approach heights, phase timing, and the source's smooth
operator noise. Recoveries: a grasp that comes up empty, a plate that did not click or a door that
did not open sends the expert back to the approach phase (a bounded number of times), as a person
would retry.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs.scenes.base import Scene, SceneVariant, body_pos
from wbc.command import Command
from wbc.teleop.experts.config import ExpertConfig, Phase
from wbc.teleop.experts.poses import (
    base_pose,
    ee_pose,
    hand_and_fixed_geoms,
    hand_on_fixed_surface,
    world_to_command,
)
from wbc.teleop.mapping import TeleopConfig
from wbc.teleop.sources import ScriptedSource


class ScriptedExpert:
    """Runs a phase script for one scene variant; `command(t, model, data)` each control step.

    `events` logs how each phase ended, and `phase` is the one running (or "done"), so a failed
    episode tells where it failed: a phase that timed out (the controller did not get the hand
    there), a check that failed (the object not in the jaws), an attempt given up because the hand
    pushed the object away (`Phase.pushed_tol`), or a phase cut by the time limit."""

    watched: str | None = None  # body whose displacement `Phase.pushed_tol` watches
    # Whether this operator servos the hand onto its targets (`ExpertConfig.servo_gain`). The
    # servo corrects an offset the controller leaves, and through the learned WBC it also moves
    # the command the legs answer to, so the trunk crouches for a floor target the arm alone
    # cannot reach (the ground and trash grasps at `--arm-residual-gain 0` need it).
    servo: bool = True

    def __init__(
        self, scene: Scene, variant: SceneVariant, cfg: ExpertConfig | None = None, seed: int = 0
    ):
        self.scene, self.variant = scene, variant
        self.cfg = cfg if cfg is not None else ExpertConfig()
        self.rng = np.random.default_rng(seed)
        self.source = ScriptedSource(TeleopConfig(rate=self.cfg.rate), self.cfg.noise, seed=seed)
        self.offset = self.rng.normal(0.0, self.cfg.offset_std, 3)
        self.phases = self.script()
        self.retries = 0
        # (time [s], phase, "reached" | "timeout" | "check_failed" | "pushed"): where an
        # attempt went wrong (experiments/expert_success.py sums them per task).
        self.events: list[tuple[float, str, str]] = []
        self._i, self._t0, self._min = 0, 0.0, 0.0
        self._started = False

    def script(self) -> list[Phase]:
        raise NotImplementedError

    def restart_index(self) -> int:
        """Phase to go back to on a failed check."""
        return 0

    def base_goal(self, xy: np.ndarray, yaw: float) -> tuple[np.ndarray, float]:
        """Where the joystick holds the base, given the pose at engagement (default: there)."""
        return xy, yaw

    @property
    def phase(self) -> str:
        return self.phases[self._i].name if self._i < len(self.phases) else "done"

    @property
    def finished(self) -> bool:
        return self._i >= len(self.phases)

    def reset(self, model, data) -> Command:
        cmd = self.source.reset()
        # Start from where the arm is, so the first command does not jump.
        p, R = ee_pose(model, data)
        pos, quat = world_to_command(model, data, p, R, self.cfg.command)
        self.source._command = dataclasses.replace(
            cmd, ee_pos=pos.astype(np.float32), ee_quat=quat.astype(np.float32)
        )
        self.source.set_target(ee_pos=pos, ee_quat=quat, gripper=0.0)
        self._anchor = self.base_goal(*base_pose(model, data))
        self._servo, self._t_last = np.zeros(3), 0.0
        self._held: tuple[np.ndarray, np.ndarray] | None = None  # last world target
        self._surfaces = hand_and_fixed_geoms(model)  # once per model, not per control step
        self._i, self._t0 = 0, 0.0
        self.events = []
        self._enter(0.0)
        return self.source._command

    def _enter(self, t: float) -> None:
        self._t0 = t
        self._watched_xy: np.ndarray | None = None  # where `watched` was as the phase began
        if self._i < len(self.phases):
            ph = self.phases[self._i]
            rate = self.cfg.rate
            if ph.ee_speed is not None:
                rate = dataclasses.replace(rate, ee_speed=min(ph.ee_speed, rate.ee_speed))
            self.source.cfg = dataclasses.replace(self.source.cfg, rate=rate)
            self._min = ph.min_time * (1 + self.rng.uniform(-1, 1) * self.cfg.timing_jitter)

    def command(self, t: float, model, data) -> Command:
        dt, self._t_last = max(t - self._t_last, 0.0), t
        if self.cfg.base_hold.enabled:
            xy, yaw = base_pose(model, data)
            self.source.set_target(base_twist=self.cfg.base_hold.twist(*self._anchor, xy, yaw))
        if not self.finished:
            ph = self.phases[self._i]
            ee = ee_pose(model, data)[0]
            target = ph.target(model, data) if ph.target is not None else None
            if target is not None:
                self._held = target
            elif self.cfg.hold_world:
                target = self._held
            if target is not None:
                pos, rot = target
                if self.servo and self.cfg.servo_gain > 0:
                    err = np.asarray(pos) - ee
                    servo = self._servo + self.cfg.servo_gain * dt * err
                    leak = self.cfg.servo_contact_leak
                    if (
                        leak > 0
                        and self._servo[2] < 0
                        and hand_on_fixed_surface(data, self._surfaces)
                    ):
                        servo[2] = self._servo[2] * np.exp(-leak * dt)  # ease off, not deeper
                    n = float(np.linalg.norm(servo))
                    self._servo = servo * min(1.0, self.cfg.servo_max / n) if n > 0 else servo
                cpos, cquat = world_to_command(
                    model, data, np.asarray(pos) + self._servo, rot, self.cfg.command
                )
                self.source.set_target(ee_pos=cpos, ee_quat=cquat)
            if ph.gripper is not None:
                self.source.set_target(gripper=ph.gripper)
            elapsed = t - self._t0
            reached = True
            if ph.tol is not None and ph.target is not None:
                reached = np.linalg.norm(ee - target[0]) < ph.tol
            if ph.base_tol is not None:
                xy, _ = base_pose(model, data)
                reached = reached and float(np.linalg.norm(xy - self._anchor[0])) < ph.base_tol
            if self._pushed(ph, model, data) and self._retry(t):  # with retries spent, go on
                self.events.append((t, ph.name, "pushed"))
            elif elapsed >= self._min and (reached or elapsed > ph.timeout):
                self.events.append((t, ph.name, "reached" if reached else "timeout"))
                failed = ph.check is not None and not ph.check(model, data)
                if failed:
                    self.events.append((t, ph.name, "check_failed"))
                if not (failed and self._retry(t)):
                    self._i += 1
                    self._enter(t)
        return self.source.command(t)

    def _pushed(self, ph: Phase, model, data) -> bool:
        """Whether `watched` moved more than `ph.pushed_tol` since the phase began."""
        if ph.pushed_tol is None or self.watched is None:
            return False
        xy = body_pos(model, data, self.watched)[:2]
        if self._watched_xy is None:
            self._watched_xy = xy
        return float(np.linalg.norm(xy - self._watched_xy)) > ph.pushed_tol

    def _retry(self, t: float) -> bool:
        """Back to `restart_index` if retries are left; False when they are spent."""
        if self.retries >= self.cfg.max_retries:
            return False
        self.retries += 1
        self._i = self.restart_index()
        self._enter(t)
        return True
