"""Learned skills: a CLIP-ACT policy behind the common skill interface.

`LearnedSkill` wraps any `policy(obs, texts) -> (action_chunk, end_prob)` callable (the deployed
`skills.act.policy.SkillPolicy`, or anything with that signature) and a stop rule
`should_stop(end_prob) -> bool` (by default CLIP-ACT's sliding-window `EndDetector`). Each
action is a WBC command vector (`wbc.command.COMMAND_SIZE` entries) and is sent to the robot as
`Command.from_array`, with the base twist clipped to the WBC's `CommandLimits`. Like CLIP-ACT's
deployment loop, a chunk is predicted, its first `n_action_steps` actions are executed one per
control step (held for one frame period of the training data when the policy has an `fps`), and
each executed step's end probability is fed to the stop rule. The run ends with
SUCCESS on the end signal, FAILURE on a malformed or non-finite action, or TIMEOUT. (CLIP-ACT's
temporal ensembling is not reproduced here: with it, use n_action_steps=1 or its `SkillRunner`.)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from runtime.end_signal import EndDetector
from runtime.skill import hold_steps
from skills.interface import RobotInterface, SkillOutcome, SkillRequest, SkillSpec, Status
from wbc.command import COMMAND_SIZE, Command, CommandLimits

Policy = Callable[[Any, Sequence[str]], tuple[Any, Any]]


@dataclasses.dataclass(frozen=True)
class LearnedSkillConfig:
    """Execution of a learned skill.

    Attributes:
      n_action_steps: actions executed from each predicted chunk before predicting again.
      timeout_s: default time budget [s] of one call.
      limits: the WBC's command ranges; the base twist is clipped to them.
    """

    n_action_steps: int = 10
    timeout_s: float = 60.0
    limits: CommandLimits = dataclasses.field(default_factory=CommandLimits)

    def __post_init__(self):
        if self.n_action_steps < 1:
            raise ValueError(
                f"LearnedSkillConfig.n_action_steps must be >= 1, got {self.n_action_steps}"
            )
        if not self.timeout_s > 0:
            raise ValueError(f"LearnedSkillConfig.timeout_s must be > 0, got {self.timeout_s}")


def action_to_command(action: np.ndarray, limits: CommandLimits) -> Command:
    """A (COMMAND_SIZE,) action as a Command with the twist clipped to `limits`."""
    a = np.asarray(action, np.float32).copy()
    lo = np.array([limits.vx[0], limits.vy[0], limits.yaw_rate[0]], np.float32)
    hi = np.array([limits.vx[1], limits.vy[1], limits.yaw_rate[1]], np.float32)
    a[:3] = np.clip(a[:3], lo, hi)
    return Command.from_array(a)


class LearnedSkill:
    """A CLIP-ACT (or any chunking) policy as a `Skill`."""

    def __init__(
        self,
        spec: SkillSpec,
        policy: Policy,
        should_stop: Callable[[float], bool] | None = None,
        cfg: LearnedSkillConfig | None = None,
    ):
        if not callable(policy):
            raise TypeError(f"learned skill {spec.name!r}: policy must be callable, got {policy!r}")
        # A CLIP-ACT SkillPolicy carries its deployment settings in `.cfg` (ACTConfig): use its
        # end-detector threshold / window and its n_action_steps unless told otherwise.
        pcfg = getattr(policy, "cfg", None)
        if should_stop is None:
            tau, window = getattr(pcfg, "end_tau", None), getattr(pcfg, "end_window", None)
            det = EndDetector(tau=tau, window=window) if tau and window else EndDetector()
            should_stop = det.update
        if cfg is None:
            n = getattr(pcfg, "n_action_steps", None)
            cfg = (
                LearnedSkillConfig(n_action_steps=n) if isinstance(n, int) else LearnedSkillConfig()
            )
        self._spec = spec
        self.policy = policy
        self.should_stop = should_stop
        self.cfg = cfg

    @property
    def spec(self) -> SkillSpec:
        return self._spec

    def _reset_stop_rule(self) -> None:
        owner = getattr(self.should_stop, "__self__", self.should_stop)
        reset = getattr(owner, "reset", None)
        if callable(reset):
            reset()

    def run(self, robot: RobotInterface, request: SkillRequest) -> SkillOutcome:
        """Run the policy at the robot's current pose until the end signal or timeout.

        Returns:
          SUCCESS "end signal" when `should_stop` fires, FAILURE on a malformed action chunk,
          TIMEOUT after the time budget; metrics hold the last end probability.
        """
        cfg = self.cfg
        try:
            texts = request.texts(self._spec)
        except ValueError as e:
            return SkillOutcome(Status.FAILURE, str(e))
        timeout = request.timeout_s if request.timeout_s is not None else cfg.timeout_s
        self._reset_stop_rule()
        # A policy that knows its training data's frame rate acts at it: each action is held for
        # the control ticks of one frame period (2 at 25 Hz frames and 50 Hz control).
        fps = getattr(self.policy, "fps", None)
        hold = hold_steps(fps, 1.0 / robot.control_dt) if isinstance(fps, int | float) else 1
        t0, steps, last_p = robot.time(), 0, float("nan")

        def outcome(status: Status, reason: str) -> SkillOutcome:
            return SkillOutcome(
                status, reason, steps, robot.time() - t0, {"skill/end_prob": last_p}
            )

        while True:
            chunk, end = self.policy(robot.observe(), texts)
            chunk = np.asarray(chunk, np.float32)
            if chunk.ndim == 1:
                chunk = chunk[None]
            if chunk.ndim != 2 or chunk.shape[1] != COMMAND_SIZE or chunk.shape[0] == 0:
                return outcome(
                    Status.FAILURE,
                    f"policy returned actions of shape {chunk.shape}; expected (k, {COMMAND_SIZE}) "
                    "WBC command vectors",
                )
            try:
                end = np.broadcast_to(np.asarray(end, np.float32).reshape(-1), (chunk.shape[0],))
            except ValueError:
                return outcome(
                    Status.FAILURE,
                    f"policy returned {np.size(end)} end probabilities for {chunk.shape[0]} actions",
                )
            for action, p in zip(
                chunk[: cfg.n_action_steps], end[: cfg.n_action_steps], strict=True
            ):
                if not np.all(np.isfinite(action)) or not math.isfinite(float(p)):
                    return outcome(
                        Status.FAILURE, "policy returned a non-finite action or end prob"
                    )
                if robot.time() - t0 >= timeout:
                    return outcome(Status.TIMEOUT, f"no end signal within {timeout:.1f} s")
                robot.send(action_to_command(action, cfg.limits))
                for _ in range(hold):
                    robot.step()
                steps += 1
                last_p = float(p)
                if self.should_stop(last_p):
                    return outcome(Status.SUCCESS, "end signal")


def make_learned_skill(
    spec: SkillSpec,
    policy: Policy | None = None,
    should_stop: Callable[[float], bool] | None = None,
    cfg: LearnedSkillConfig | None = None,
    checkpoint: str | None = None,
) -> LearnedSkill:
    """Registry factory for learned skills.

    Args:
      spec: the skill's spec.
      policy: a loaded policy callable; or
      checkpoint: a CLIP-ACT checkpoint path, loaded with `skills.act.policy.load_policy`.
      should_stop: stop rule (default: the policy's `EndDetector`).
      cfg: execution settings (default: the policy's n_action_steps).
    """
    if (policy is None) == (checkpoint is None):
        raise ValueError(
            f"learned skill {spec.name!r} needs exactly one of policy=<callable (obs, texts) -> "
            "(actions, end_prob)> or checkpoint=<CLIP-ACT checkpoint path>"
        )
    if checkpoint is not None:
        from skills.act.policy import load_policy

        policy = load_policy(checkpoint)
    assert policy is not None
    return LearnedSkill(spec, policy, should_stop, cfg)
