"""One closed-loop episode of a learned skill: the policy drives the robot through the WBC in C
MuJoCo (full scene model, full collisions), judged by the scene's own success detector.

The loop mirrors demonstration collection (`wbc.teleop.rollout.run_episode`) so that what the
policy sees and does at evaluation is what it was trained on: the same settle phase, control at
`control_hz` with the scene's physics substeps, and the policy acting at the demonstrations' frame
rate `policy_hz` (one action per recorded frame, each held for `control_hz / policy_hz` control
steps). At each decision step the cameras are rendered, the policy is stepped (temporal ensembling
and the end rule live in the stepper, e.g. `skills.act.policy.SkillRunner`), and its action is
sent as a WBC command with the twist clipped to the WBC's limits.

An episode ends on the first of: the end signal (the skill says it is done), the time limit, a
fall (trunk below `FALL_HEIGHT` or tilted past `FALL_UPRIGHT`, as the WBC's training env), a
non-finite action or end probability, or diverged physics. Success is the detector at the end
(latching scenes: at any decision step). Besides, the first decision step at which the detector
held is recorded, so the end signal's timeliness (stop time minus first success) and false early
stops (the end signal while the detector does not hold) can be reported. Where the variant's
target is one of its movable objects (the object of a pick), the hand's offset from it when the policy
first commands the gripper closed is recorded too: how far off a grasp was, in metres.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, Protocol

import mujoco
import numpy as np

from envs import robot
from envs.scenes.base import Scene, SceneVariant
from runtime.skill import hold_steps
from skills.act.policy import SkillObservation
from skills.data.privileged import target_position
from skills.eval.closes import CloseRecorder, close_timing
from skills.learned import action_to_command
from wbc.command import COMMAND_SIZE, CommandLimits
from wbc.task.config import FALL_HEIGHT, FALL_UPRIGHT
from wbc.teleop.rollout import LowLevelController, robot_state_index

END_SIGNAL, TIMEOUT, FALL, NON_FINITE, DIVERGED, SOLVED_AT_START = (
    "end_signal",
    "timeout",
    "fall",
    "non_finite",
    "diverged",
    "solved_at_start",
)
# How a trial ends. SOLVED_AT_START is not among them: the detector held once the robot had
# settled, before the skill acted (e.g. a button plate within the resting gripper's reach), so
# the skill was not tested and the episode is no trial (`skills.eval.stats.summarize`).
END_REASONS = (END_SIGNAL, TIMEOUT, FALL, NON_FINITE, DIVERGED)


class ClosedLoopPolicy(Protocol):
    """A skill stepped once per decision: `SkillRunner`, or anything of its shape."""

    def reset(self) -> None: ...

    def step(self, obs: SkillObservation) -> tuple[np.ndarray, float, bool]: ...


@dataclasses.dataclass(frozen=True)
class ClosedLoopConfig:
    """Timing of a closed-loop episode.

    Attributes:
      control_hz: WBC command rate (the demonstrations' control rate).
      policy_hz: decision rate: the demonstrations' recording rate; divides `control_hz`.
      max_seconds: time limit (None: the scene's `episode_seconds`).
      settle_seconds: stand-still before the policy starts, as in collection.
      record_frames: keep every decision step's camera images (for videos and contact sheets).
      privileged_target: append the target's spawn position to the qpos the policy gets (a
        policy of a "privileged" proprio, `skills.data.privileged`).
    """

    control_hz: float = 50.0
    policy_hz: float = 25.0
    max_seconds: float | None = None
    settle_seconds: float = 0.5
    record_frames: bool = False
    privileged_target: bool = False

    def __post_init__(self):
        try:
            hold_steps(self.policy_hz, self.control_hz)
        except ValueError as e:  # the runtime's rate rule, in this config's words
            raise ValueError(
                f"policy_hz {self.policy_hz} must divide control_hz {self.control_hz} (the policy "
                f"acts at the demonstrations' frame rate): {e}"
            ) from e

    @property
    def hold_steps(self) -> int:
        return hold_steps(self.policy_hz, self.control_hz)


@dataclasses.dataclass(frozen=True)
class ClosedLoopEpisode:
    """What happened in one episode.

    Attributes:
      seed, split: the scene variant.
      success: the scene's detector at the end (latching scenes: at any decision step).
      end_reason: one of `END_REASONS`, or `SOLVED_AT_START` (no trial).
      seconds: time from the policy's start to the end of the episode [s].
      first_success_s: first decision time at which the detector held (None: never).
      decisions: policy steps taken.
      end_prob: (decisions,) end probability of each step.
      actions: (decisions, 11) commands sent.
      frames: camera -> (decisions, H, W, 3) uint8 when recorded, else empty.
      close_offset_m: (horizontal, vertical) offset [m] of the EE site from the target body's
        position at the first decision that commanded the gripper closed (>= `GRIPPER_CLOSED` after an open
        one); None where the policy never closed it or the scene has no target body.
      close_other_m: at that decision, the EE site's horizontal distance [m] to the nearest
        other movable object (a distractor), None without one: a close nearer to it than to the
        target went for the wrong object.
      close_ahead_m: (forward, lateral) [m] of the target from the EE site at that decision, in
        the trunk's yaw frame (+ forward: the hand stopped short; + lateral: target to the left),
        which tells a depth error from a bearing error.
      close_nearest_before, close_nearest_after: (distance [m], seconds from the close) of the
        hand's nearest approach to the target with the jaws open before the first close, and in
        the second after it (`CloseRecorder`; `close_timing` reads them).
    """

    seed: int
    split: str
    success: bool
    end_reason: str
    seconds: float
    first_success_s: float | None
    decisions: int
    end_prob: np.ndarray
    actions: np.ndarray
    frames: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)
    close_offset_m: tuple[float, float] | None = None
    close_other_m: float | None = None
    close_ahead_m: tuple[float, float] | None = None
    close_nearest_before: tuple[float, float] | None = None
    close_nearest_after: tuple[float, float] | None = None

    @property
    def close_timing(self) -> str | None:
        """How the first close met the hand's approach: "on_time", "late", "early" or "missed"
        (`close_timing`); None without a close, or where the approach was not recorded
        (evaluations from before it was)."""
        if self.close_nearest_before is None and self.close_nearest_after is None:
            return None
        return close_timing(
            self.close_offset_m, self.close_nearest_before, self.close_nearest_after
        )

    @property
    def false_early_stop(self) -> bool:
        """The end signal fired while the task was not done."""
        return self.end_reason == END_SIGNAL and not self.success

    @property
    def stop_delay_s(self) -> float | None:
        """Seconds from the detector's first success to the end signal (successful, signalled)."""
        if self.end_reason != END_SIGNAL or not self.success or self.first_success_s is None:
            return None
        return self.seconds - self.first_success_s

    def to_json(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "split": self.split,
            "success": self.success,
            "end_reason": self.end_reason,
            "seconds": round(self.seconds, 3),
            "first_success_s": None
            if self.first_success_s is None
            else round(self.first_success_s, 3),
            "stop_delay_s": None if self.stop_delay_s is None else round(self.stop_delay_s, 3),
            "false_early_stop": self.false_early_stop,
            "decisions": self.decisions,
            "max_end_prob": float(np.max(self.end_prob)) if self.decisions else None,
            "close_offset_m": None
            if self.close_offset_m is None
            else [round(float(x), 4) for x in self.close_offset_m],
            "close_other_m": None if self.close_other_m is None else round(self.close_other_m, 4),
            "close_ahead_m": None
            if self.close_ahead_m is None
            else [round(float(x), 4) for x in self.close_ahead_m],
            "close_nearest_before": _rounded(self.close_nearest_before),
            "close_nearest_after": _rounded(self.close_nearest_after),
            "close_timing": self.close_timing,
        }


def _rounded(pair: tuple[float, float] | None) -> list[float] | None:
    return None if pair is None else [round(float(x), 4) for x in pair]


def fallen(model: mujoco.MjModel, data: mujoco.MjData, trunk_body: int) -> bool:
    """The WBC env's fall rule on the C MuJoCo state."""
    del model
    z_axis_up = float(data.xmat[trunk_body].reshape(3, 3)[2, 2])
    return bool(data.xpos[trunk_body][2] < FALL_HEIGHT or z_axis_up < FALL_UPRIGHT)


def run_closed_loop(
    scene: Scene,
    variant: SceneVariant,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    controller: LowLevelController,
    policy: ClosedLoopPolicy,
    renderer: Any,
    cfg: ClosedLoopConfig | None = None,
    limits: CommandLimits | None = None,
) -> ClosedLoopEpisode:
    """Run `policy` on a built scene variant until it ends (see the module docstring).

    Args:
      scene, variant, model, data: the built scene (`scene.build(variant)`).
      controller: WBC command -> actuator targets (the one the demonstrations used).
      policy: the stepped skill; reset here.
      renderer: `envs.render.CameraRenderer` with at least the policy's cameras, at the
        demonstrations' image size.
      cfg: timing.
      limits: the WBC's command ranges (the twist is clipped to them).
    """
    cfg = cfg if cfg is not None else ClosedLoopConfig()
    limits = limits if limits is not None else CommandLimits()
    substeps = int(round(1.0 / (cfg.control_hz * model.opt.timestep)))
    if substeps < 1:
        raise ValueError(f"control_hz {cfg.control_hz} is faster than the physics rate")
    max_s = cfg.max_seconds if cfg.max_seconds is not None else scene.episode_seconds
    qi, _ = robot_state_index(model)
    trunk = robot.RobotIndex.from_model(model).trunk_body

    scene.reset(model, data, variant)
    # where `skills.data.privileged` reads it at training: after the reset, before the settle
    extra = target_position(model, data, variant) if cfg.privileged_target else np.zeros(0)
    controller.reset(model, data)
    policy.reset()
    hold = settle_command(scene, variant, model, data, controller)
    for _ in range(int(round(cfg.settle_seconds * cfg.control_hz))):
        data.ctrl[:] = controller(data, hold)
        mujoco.mj_step(model, data, nstep=substeps)

    n_decisions = int(round(max_s * cfg.policy_hz))
    if scene.success(model, data, variant):
        return ClosedLoopEpisode(
            seed=int(variant.seed), split=str(variant.split), success=False, end_reason=SOLVED_AT_START,
            seconds=0.0, first_success_s=0.0, decisions=0, end_prob=np.zeros(0, np.float32),
            actions=np.zeros((0, COMMAND_SIZE), np.float32),
        )  # fmt: skip
    end_probs, actions, frames = [], [], {}
    first_success, fired, reason = None, False, TIMEOUT
    closes = CloseRecorder(model, variant)
    executed = 0  # decisions whose action ran for its hold steps
    for decision in range(n_decisions):
        t = decision / cfg.policy_hz
        done_now = scene.success(model, data, variant)
        fired = fired or done_now
        if done_now and first_success is None:
            first_success = t
        rgb, _ = renderer.render(data)
        if cfg.record_frames:
            for k, img in rgb.items():
                frames.setdefault(k, []).append(img)
        qpos = np.concatenate([data.qpos[qi], extra]).astype(np.float32)
        obs = SkillObservation(images=rgb, qpos=qpos)
        action, p, stop = policy.step(obs)
        action = np.asarray(action, np.float32)
        end_probs.append(float(p))
        if action.shape != (11,) or not np.all(np.isfinite(action)) or not math.isfinite(p):
            reason = NON_FINITE
            break
        if stop:
            reason = END_SIGNAL
            break
        actions.append(action)
        closes.update(action[-1], model, data, t)
        ctrl_cmd = action_to_command(action, limits)
        for _ in range(cfg.hold_steps):
            data.ctrl[:] = controller(data, ctrl_cmd)
            mujoco.mj_step(model, data, nstep=substeps)
        executed += 1
        if not np.all(np.isfinite(data.qpos)):
            reason = DIVERGED
            break
        if fallen(model, data, trunk):
            reason = FALL
            break
    seconds = executed / cfg.policy_hz
    done_end = reason not in (DIVERGED, NON_FINITE) and scene.success(model, data, variant)
    if done_end and first_success is None:
        first_success = seconds
    success = reason != DIVERGED and (
        done_end or (scene.success_latches and fired and reason != FALL)
    )
    return ClosedLoopEpisode(
        seed=int(variant.seed),
        split=str(variant.split),
        success=bool(success),
        end_reason=reason,
        seconds=float(seconds),
        first_success_s=first_success,
        decisions=len(end_probs),
        end_prob=np.asarray(end_probs, np.float32),
        actions=np.stack(actions) if actions else np.zeros((0, COMMAND_SIZE), np.float32),
        frames={k: np.stack(v) for k, v in frames.items()},
        close_offset_m=closes.offset,
        close_other_m=closes.other,
        close_ahead_m=closes.ahead,
        close_nearest_before=closes.nearest_before,
        close_nearest_after=closes.nearest_after,
    )


def settle_command(scene: Scene, variant: SceneVariant, model, data, controller):
    """The settle-phase command of collection: the scripted expert's first command (no twist,
    the arm where it is, gripper open), from the same code, so the policy starts where the
    demonstrations started."""
    from wbc.teleop.experts.config import expert_config_for
    from wbc.teleop.experts.registry import make_expert

    expert = make_expert(scene, variant, expert_config_for(controller), seed=int(variant.seed))
    return expert.reset(model, data)
