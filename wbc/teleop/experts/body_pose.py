"""The decoupled baseline's operator: body pose first, then the arm (paper Table A6).

A person teleoperating a decoupled robot (`wbc.body_pose.BodyPoseController`) switches modes:
they first set the trunk's height and pitch for the target (lower and pitched down for the
floor, neutral for a table, raised for a high shelf), wait for the body to settle, and only then
drive the arm with the task's usual script. `BodyPoseOperator` wraps any scripted expert that way;
`make_expert(..., controller=...)` applies it when the controller has a body-pose input, and
every other controller gets the expert unchanged.

While the body moves, the operator commands the hand where it is (re-read each step), so the
arm rides along with the trunk instead of the IK holding it fixed in the world. The sequencing,
not the physics, is what makes these demonstrations slower than whole-body ones: the arm script
starts only after the body phase.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs.scenes.base import SceneVariant
from wbc.command import Command
from wbc.teleop.experts.poses import ee_pose, world_to_command
from wbc.teleop.experts.script import ScriptedExpert

BODY_PHASE = "body_pose"


@dataclasses.dataclass(frozen=True)
class BodyPosePlan:
    """How the operator picks the body pose from the target's height (a person's rule of thumb).

    Attributes:
      floor_below: [m] targets whose centre is below this get `floor_pose`.
      raise_above: [m] targets above this get `raised_pose`; in between the body stays neutral
        (no body phase: the operator goes straight to the arm).
      floor_pose: (height [m], pitch [rad, nose down +]) for floor targets: as low and pitched as
        the legs allow (`wbc.body_pose.BodyPoseLimits`), so the arm base comes closest.
      raised_pose: (height, pitch) for high targets.
      settle_s: [s] the operator waits this long after the legs' commanded pose arrived, for
        the trunk to stop swaying, before switching to the arm.
      timeout_s: [s] the body phase ends after this long even if it has not settled.
    """

    floor_below: float = 0.25
    raise_above: float = 0.85
    floor_pose: tuple[float, float] = (-0.18, 0.35)
    raised_pose: tuple[float, float] = (0.04, 0.0)
    settle_s: float = 0.5
    timeout_s: float = 5.0

    def __post_init__(self):
        if not self.floor_below < self.raise_above:
            raise ValueError(
                f"BodyPosePlan.floor_below={self.floor_below} must be below "
                f"raise_above={self.raise_above}"
            )

    def pose_for(self, height: float | None) -> tuple[float, float]:
        """(height offset, pitch) for a target whose centre is `height` [m] above the floor
        (None: a fixture with no object, e.g. a door handle: neutral)."""
        if height is None:
            return (0.0, 0.0)
        if height < self.floor_below:
            return self.floor_pose
        if height > self.raise_above:
            return self.raised_pose
        return (0.0, 0.0)


def target_height(variant: SceneVariant) -> float | None:
    """World height [m] of the variant's target object's centre (None: the target is a fixture)."""
    try:
        return float(variant.obj(variant.target).pos[2])
    except KeyError:
        return None


class BodyPoseOperator:
    """`expert` behind a body-pose phase on `controller` (anything with `set_body_pose` and
    `body_pose_reached`, i.e. a `BodyPoseController`).

    The same `Operator` shape as the expert (`reset`, `command`, `finished`), plus what
    `experiments/expert_success.py` reads: `events` (the body phase's, then the expert's, on one
    clock), `phase` and `retries`. The body pose is set at the operator's first command (after
    the rollout's settle), so its time counts in the episode.
    """

    def __init__(self, expert: ScriptedExpert, controller, pose: tuple[float, float],
                 plan: BodyPosePlan | None = None):  # fmt: skip
        self.expert, self.controller = expert, controller
        self.pose = (float(pose[0]), float(pose[1]))
        self.plan = plan or BodyPosePlan()
        controller.limits.check(*self.pose)  # a bad plan fails here, not mid-episode
        self._reset_state()

    def _reset_state(self) -> None:
        self._body_events: list[tuple[float, str, str]] = []
        self._t_set: float | None = None
        self._t_reached: float | None = None
        self._t_arm: float | None = None if self.pose != (0.0, 0.0) else 0.0

    @property
    def in_body_phase(self) -> bool:
        return self._t_arm is None

    @property
    def arm_start_s(self) -> float | None:
        """When the arm script started [s of the operator's clock] (None: not yet)."""
        return self._t_arm

    @property
    def phase(self) -> str:
        return BODY_PHASE if self.in_body_phase else self.expert.phase

    @property
    def finished(self) -> bool:
        return not self.in_body_phase and self.expert.finished

    @property
    def retries(self) -> int:
        return self.expert.retries

    @property
    def events(self) -> list[tuple[float, str, str]]:
        shift = self._t_arm or 0.0
        return self._body_events + [(t + shift, p, o) for t, p, o in self.expert.events]

    def reset(self, model, data) -> Command:
        self._reset_state()
        return self.expert.reset(model, data)

    def command(self, t: float, model, data) -> Command:
        if self.in_body_phase:
            if self._t_set is None:
                self.controller.set_body_pose(*self.pose)
                self._t_set = t
            if self.controller.body_pose_reached and self._t_reached is None:
                self._t_reached = t
            settled = self._t_reached is not None and t - self._t_reached >= self.plan.settle_s
            timed_out = t - self._t_set > self.plan.timeout_s
            if not (settled or timed_out):
                return self._hold_hand(model, data)
            self._body_events.append((t, BODY_PHASE, "reached" if settled else "timeout"))
            self._t_arm = t
            self.expert.reset(model, data)  # the arm script starts from the settled pose
        assert self._t_arm is not None
        return self.expert.command(t - self._t_arm, model, data)

    def _hold_hand(self, model, data) -> Command:
        """The hand where it is, gripper open: the arm's joints hold while the trunk moves."""
        p, rot = ee_pose(model, data)
        pos, quat = world_to_command(model, data, p, rot, self.expert.cfg.command)
        return Command(
            base_twist=np.zeros(3, np.float32),
            ee_pos=pos.astype(np.float32),
            ee_quat=quat.astype(np.float32),
            gripper=np.asarray(0.0, np.float32),
        )


def with_body_pose(
    expert: ScriptedExpert, controller, plan: BodyPosePlan | None = None
) -> BodyPoseOperator:
    """`expert` operated in the decoupled way on `controller`: a body pose from `plan` for the
    target's height (`target_height`), then the arm script."""
    plan = plan or BodyPosePlan()
    return BodyPoseOperator(expert, controller, plan.pose_for(target_height(expert.variant)), plan)
