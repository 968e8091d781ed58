"""The skill calls of a deployment: learned skills found (or not) in an artifact folder, and the
per-call record of what every call did.

A learned skill runs from `ARTIFACTS/skills/<name>/`. Where that folder has no artifact, the
skill is a `MissingSkill` whose run raises `MissingSkillArtifact` naming the skill and the path:
a deployment must stop there, not retry or replan around a skill that cannot exist, and never
report a success it did not see. `RecordedSkill` wraps any skill and appends one `CallRecord`
per run (also for the missing one, before it raises) and stops the run with `SafetyStop` once
the runtime's safety has the robot in damping; `RecordingPlanner` wraps the planner so
every replan the executor asks for is an event in the record.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from skills.interface import (
    Effect,
    Precondition,
    RobotInterface,
    Skill,
    SkillOutcome,
    SkillRequest,
    SkillSpec,
    Status,
)
from wbc.command import GRIPPER_CLOSED

MANIFEST = "manifest.json"
# How far [m] each finger must stop short of its commanded opening for the hand to hold something:
# the thinnest object of the grasp pools is 20 mm across (a wrapper; a marker 28 mm), so a held one
# keeps each finger >= 10 mm open less the contacts' penetration; a hand closing on nothing reaches
# its target (the policy's gripper command is continuous: 0.7 targets 12 mm, not 0).
MIN_HELD_OPENING = 0.004
READY_TOL = 0.03  # [m] the hand counts as at the skill's start pose within this


class MissingSkillArtifact(RuntimeError):
    """A learned skill has no exported artifact at the path the deployment looked in."""

    def __init__(self, skill: str, path: Path):
        self.skill, self.path = skill, path
        super().__init__(f"no artifact for skill {skill!r}: looked for {path / MANIFEST}")


class SafetyStop(RuntimeError):
    """The runtime's safety FSM went to DAMPING during a call: no skill can act any more (leaving
    DAMPING takes an operator's reset), so the deployment stops instead of retrying."""


class UnsupportedSkillArtifact(RuntimeError):
    """A skill artifact exists and loads, but this deployment cannot run its functions."""


def skill_artifact_dir(artifacts: Path, name: str) -> Path:
    return Path(artifacts) / "skills" / name


class MissingSkill:
    """The stand-in for a learned skill without an artifact: its run stops the deployment."""

    def __init__(self, spec: SkillSpec, path: Path):
        self._spec, self.path = spec, path

    @property
    def spec(self) -> SkillSpec:
        return self._spec

    def run(self, robot: RobotInterface, request: SkillRequest) -> SkillOutcome:
        raise MissingSkillArtifact(self._spec.name, self.path)


class ArtifactSkill:
    """A learned skill from its exported artifact (`runtime.skill.ArtifactSkill`), validated with
    `runtime.load` at startup.

    A run sets the request's texts (the planner's object words, as at training), then, once per
    policy step (the demonstrations' frame period, `hold_steps` control ticks): reads the robot's
    cameras and state, steps the artifact's chunk executor (temporal ensembling and the end rule of
    its manifest) and sends the action as a WBC command with the twist clipped to the WBC's
    limits. It ends SUCCESS on the end signal, FAILURE on a missing text argument, camera or a
    non-finite action, TIMEOUT after the time budget.

    The end signal of a grasping skill (`Effect.GRASP`) is checked against the gripper, as the
    paper's robot checks it sees the object in its hand: a hand closed on nothing (each finger
    less than `min_held_opening` short of its commanded opening, from the robot's own state, not
    the simulator's) is a FAILURE, so the executor retries or replans instead of carrying nothing to the bin. The hand
    is read after `settle_s` more of the last command, once the fingers have stopped closing.

    A skill that starts with an empty hand first returns the hand to `ready_command` (the pose
    the deployment started in, which is where every demonstration started: set by the caller
    after stand-up) with the gripper open, for `ready_s`, when the last command has it elsewhere:
    a retry after a failed grasp then starts where the policy was trained to start, not at the
    lift-and-hold pose that ends its demonstrations (which would fire the end signal at once).
    """

    def __init__(
        self,
        spec: SkillSpec,
        path: Path,
        timeout_s: float = 60.0,
        min_held_opening: float = MIN_HELD_OPENING,
        ready_s: float = 1.5,
        settle_s: float = 0.4,
    ):
        import runtime
        from runtime.skill import ArtifactSkill as Runner

        self._spec, self.path, self.timeout_s = spec, path, timeout_s
        self.min_held_opening = float(min_held_opening)
        self.ready_command: Any = None  # a wbc.command.Command, set after stand-up
        self.ready_s = float(ready_s)
        self.settle_s = float(settle_s)
        self.artifact = runtime.load(path)  # a bad artifact fails here, naming file and field
        try:
            self.runner = Runner(self.artifact)
        except (ValueError, KeyError) as e:
            raise UnsupportedSkillArtifact(
                f"skill {spec.name!r}: artifact {path} loads but is not a skill artifact: {e}"
            ) from e

    @property
    def spec(self) -> SkillSpec:
        return self._spec

    def run(self, robot: RobotInterface, request: SkillRequest) -> SkillOutcome:
        from skills.learned import action_to_command
        from wbc.command import CommandLimits

        t0, steps, last_p = robot.time(), 0, float("nan")

        def outcome(status: Status, reason: str) -> SkillOutcome:
            return SkillOutcome(
                status, reason, steps, robot.time() - t0, {"skill/end_prob": last_p}
            )

        try:
            self.runner.set_texts(request.texts(self._spec))
        except ValueError as e:
            return outcome(Status.FAILURE, str(e))
        timeout = request.timeout_s if request.timeout_s is not None else self.timeout_s
        self._get_ready(robot)
        t0 = robot.time()
        hold = self.runner.hold_steps(1.0 / robot.control_dt)
        limits = CommandLimits()
        while robot.time() - t0 < timeout:
            obs = robot.observe()
            try:
                action, last_p, stop = self.runner.step(obs, self.runner.proprio(obs["state"]))
            except ValueError as e:  # a camera the skill needs is not on this robot
                return outcome(Status.FAILURE, str(e))
            steps += 1
            if not (np.all(np.isfinite(action)) and np.isfinite(last_p)):
                return outcome(Status.FAILURE, "skill artifact returned a non-finite action")
            if stop:
                if Effect.GRASP not in self._spec.effects:
                    return outcome(Status.SUCCESS, "end signal")
                state = self._settled_state(robot)
                empty = self._empty_hand(state, robot.last_command)
                if empty:
                    return outcome(Status.FAILURE, f"end signal {empty}")
                opening = float(state.gripper_pos) * 1000
                return outcome(Status.SUCCESS, f"end signal, holding ({opening:.1f} mm open)")
            robot.send(action_to_command(action, limits))
            for _ in range(hold):
                robot.step()
        return outcome(Status.TIMEOUT, f"no end signal within {timeout:.1f} s")

    def _get_ready(self, robot: RobotInterface) -> None:
        """Bring the hand back to `ready_command` (see the class docstring), if it is away."""
        ready, last = self.ready_command, robot.last_command
        if ready is None or Precondition.HAND_EMPTY not in self._spec.preconditions:
            return
        if last is not None:
            away = float(np.linalg.norm(np.asarray(last.ee_pos) - np.asarray(ready.ee_pos)))
            if away <= READY_TOL and float(last.gripper) < GRIPPER_CLOSED:
                return
        command = dataclasses.replace(
            ready, base_twist=np.zeros(3, np.float32), gripper=np.float32(0.0)
        )
        for _ in range(int(round(self.ready_s / robot.control_dt))):
            robot.send(command)
            robot.step()

    def _settled_state(self, robot: RobotInterface) -> Any:
        """The robot state after holding the last command for `settle_s`: the end signal may
        come while the fingers are still closing (an end head that fires at the grasp pose), and
        the opening they pass through is not what they hold."""
        last = robot.last_command
        for _ in range(int(round(self.settle_s / robot.control_dt))):
            if last is not None:
                robot.send(last)
            robot.step()
        return robot.observe()["state"]

    def _empty_hand(self, state: Any, command: Any) -> str:
        """Why a grasp's end signal came with nothing held ("" when something is): the fingers
        reached their commanded opening (less than `min_held_opening` short of it), so nothing
        stopped them."""
        from wbc.controller import gripper_target  # the WBC's own command -> finger target map

        if command is None or float(command.gripper) < GRIPPER_CLOSED:
            return "with the gripper not commanded closed"
        target = gripper_target(command)
        opening = float(state.gripper_pos)
        if opening >= target + self.min_held_opening:
            return ""
        return (
            f"with nothing in the gripper (finger opening {opening * 1000:.1f} mm, commanded "
            f"{target * 1000:.1f} mm: less than {self.min_held_opening * 1000:.1f} mm short)"
        )


def learned_skill(spec: SkillSpec, artifacts: Path, timeout_s: float = 60.0) -> Skill:
    """The skill `spec.name` from `artifacts/skills/<name>/` (its calls' time budget `timeout_s`
    unless the request sets one), or its `MissingSkill`."""
    path = skill_artifact_dir(artifacts, spec.name)
    if (path / MANIFEST).is_file():
        return ArtifactSkill(spec, path, timeout_s=timeout_s)
    return MissingSkill(spec, path)


@dataclasses.dataclass(frozen=True)
class CallRecord:
    """One run of one skill call, as the outcome table shows it.

    Attributes:
      skill: the skill's name.
      args: its text arguments.
      waypoint: the waypoint id of the call's target (None: it had none).
      status: success | failure | timeout | missing | error.
      start_s: robot time [s] the call began.
      duration_s: robot time [s] it ran.
      reason: the skill's reason, with the safety fault if the loop went to damping meanwhile.
      metrics: the skill's named scalars.
    """

    skill: str
    args: dict[str, str]
    waypoint: str | None
    status: str
    start_s: float
    duration_s: float
    reason: str
    metrics: dict[str, float] = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class RecordedSkill:
    """`skill` with a `CallRecord` appended to `records` per run.

    Args:
      waypoint_of: target pose -> waypoint id (the executor resolves ids to poses).
      fault: () -> the robot's safety fault ("" when none), added to the reason.
    """

    def __init__(
        self,
        skill: Skill,
        records: list[CallRecord],
        waypoint_of: Callable[[Any], str],
        fault: Callable[[], str],
    ):
        self.skill, self.records, self._waypoint_of, self._fault = (
            skill,
            records,
            waypoint_of,
            fault,
        )

    @property
    def spec(self) -> SkillSpec:
        return self.skill.spec

    def _record(self, robot, request, t0, status, reason, metrics=None) -> None:
        fault = self._fault()
        self.records.append(
            CallRecord(
                skill=self.spec.name,
                args=dict(request.args),
                waypoint=None if request.target is None else self._waypoint_of(request.target),
                status=status,
                start_s=round(t0, 3),
                duration_s=round(robot.time() - t0, 3),
                reason=f"{reason}; safety: {fault}" if fault else reason,
                metrics={k: float(v) for k, v in (metrics or {}).items()},
            )
        )

    def run(self, robot: RobotInterface, request: SkillRequest) -> SkillOutcome:
        t0 = robot.time()
        try:
            outcome = self.skill.run(robot, request)
        except MissingSkillArtifact as e:
            self._record(robot, request, t0, "missing", str(e))
            raise
        except UnsupportedSkillArtifact as e:
            self._record(robot, request, t0, "error", str(e))
            raise
        self._record(robot, request, t0, outcome.status.value, outcome.reason, outcome.metrics)
        if fault := self._fault():
            raise SafetyStop(f"{self.spec.name} ended with the robot in damping: {fault}")
        return outcome


class RecordingPlanner:
    """The planner, with every `ground` call (the executor's replans) logged in `events`."""

    def __init__(self, planner, events: list[dict[str, Any]], now: Callable[[], float]):
        self._planner, self.events, self._now = planner, events, now

    def __getattr__(self, name: str):
        return getattr(self._planner, name)

    def ground(self, tasks, graph, *, start, exclude=None, task_offset: int = 0):
        event: dict[str, Any] = {
            "time_s": round(self._now(), 3),
            "from": start.at_node,
            "holding": start.holding,
            "excluded": {k: sorted(v) for k, v in (exclude or {}).items()},
        }
        try:
            r = self._planner.ground_traced(
                tasks, graph, start=start, exclude=exclude, task_offset=task_offset
            )
        except Exception as e:
            self.events.append({**event, "error": f"{type(e).__name__}: {e}"})
            raise
        calls = [c.to_dict() for c in r.calls]
        self.events.append({**event, "calls": calls, "grounding_replans": list(r.replans)})
        return r.calls, r.searches
