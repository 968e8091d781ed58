"""The plan executor: runs skill calls on a robot, retries failures, then replans the rest.

Each call is resolved against the scene graph into a `SkillRequest` (a navigation call gets the
poses of the shortest edge path from the robot's current waypoint; any call gets its target pose)
and run by the skill of that name. A call that does not succeed is retried up to `retry_budget`
times. If it still fails, the executor replans the remaining tasks from the failed call's task on
with `Planner.ground`, excluding the waypoint where that task failed for its place query (so the
next-best place is tried), and continues with the new calls; after `max_replans` replans, or
when no remaining waypoint lists the task's words (grounding fails), it gives up. The symbolic state (waypoint, held object) is updated from the skills' effects.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from skills.interface import (
    Effect,
    RobotInterface,
    Skill,
    SkillOutcome,
    SkillRequest,
    Status,
    SymbolicState,
)
from skills.planner.fine import SearchError, SearchResult
from skills.planner.plan import Plan, PlanError, SkillCall, validate_plan
from skills.planner.planner import Planner
from skills.planner.scene_graph import SceneGraph


@dataclasses.dataclass(frozen=True)
class ExecutorConfig:
    """Failure handling.

    Attributes:
      retry_budget: extra attempts of a failed call before replanning.
      max_replans: replans of the remaining tasks before giving up.
      on_path_tol: if the robot is farther than this [m] from its nearest waypoint, navigation
        first goes to that waypoint (it is off the graph).
    """

    retry_budget: int = 1
    max_replans: int = 2
    on_path_tol: float = 0.5

    def __post_init__(self):
        if self.retry_budget < 0 or self.max_replans < 0:
            raise ValueError(
                f"retry_budget ({self.retry_budget}) and max_replans ({self.max_replans}) must be >= 0"
            )
        if self.on_path_tol <= 0:
            raise ValueError(f"ExecutorConfig.on_path_tol must be > 0, got {self.on_path_tol}")


@dataclasses.dataclass(frozen=True)
class StepRecord:
    """One attempt of one call."""

    call: SkillCall
    attempt: int
    outcome: SkillOutcome


@dataclasses.dataclass(frozen=True)
class ExecutionReport:
    """What happened.

    Attributes:
      success: every call (of the final plan) succeeded.
      steps: every attempt, in order.
      replans: (failed call, searches of the replan) per replan.
      final_plan: the plan as it stood at the end (original calls done + replanned rest).
      state: the final symbolic state.
      reason: why execution stopped, if it failed.
    """

    success: bool
    steps: tuple[StepRecord, ...]
    replans: tuple[tuple[SkillCall, tuple[SearchResult, ...]], ...]
    final_plan: Plan
    state: SymbolicState
    reason: str = ""

    def format(self) -> str:
        lines = []
        for s in self.steps:
            o = s.outcome
            lines.append(
                f"  {s.call}  attempt {s.attempt}: {o.status.value} ({o.reason}), "
                f"{o.steps} steps, {o.duration_s:.1f} s"
            )
        for failed, _ in self.replans:
            lines.append(f"  replanned after {failed}")
        lines.append(f"  {'success' if self.success else 'FAILED: ' + self.reason}")
        return "\n".join(lines)


class PlanExecutor:
    """Executes plans with retries and replanning (see the module docstring)."""

    def __init__(
        self,
        planner: Planner,
        graph: SceneGraph,
        skills: Mapping[str, Skill],
        robot: RobotInterface,
        cfg: ExecutorConfig | None = None,
    ):
        self.planner = planner
        self.graph = graph
        self.skills = dict(skills)
        self.robot = robot
        self.cfg = cfg if cfg is not None else ExecutorConfig()

    def current_node(self, state: SymbolicState) -> str:
        """The waypoint the robot is at (symbolic state, else the nearest one)."""
        if state.at_node is not None:
            return state.at_node
        return self.graph.nearest_waypoint(self.robot.base_pose())

    def request(self, call: SkillCall, state: SymbolicState) -> SkillRequest:
        """The call resolved against the graph: target pose, and edge path for navigation."""
        target = self.graph.waypoint(call.target).pose if call.target is not None else None
        path = ()
        spec = self.planner.registry.spec(call.skill)
        if Effect.MOVE in spec.effects and call.target is not None:
            here = self.current_node(state)
            ids = self.graph.shortest_path(here, call.target)
            path = tuple(self.graph.waypoint(i).pose for i in ids[1:-1])
            here_pose = self.graph.waypoint(here).pose
            if len(ids) > 1 and self.robot.base_pose().distance(here_pose) > self.cfg.on_path_tol:
                path = (here_pose, *path)
        return SkillRequest(args=dict(call.args), target=target, path=path)

    def execute(self, plan: Plan, state: SymbolicState | None = None) -> ExecutionReport:
        """Run `plan` from `state` (default: at the robot's nearest waypoint, hand empty).

        Raises:
          PlanError: the plan fails validation, or a skill it names was not provided.
        """
        if state is None:
            state = SymbolicState(at_node=self.graph.nearest_waypoint(self.robot.base_pose()))
        validate_plan(plan, self.planner.registry, self.graph, state)
        absent = sorted({c.skill for c in plan.calls if c.skill not in self.skills})
        if absent:
            raise PlanError([f"no runnable skill given for {absent}"])
        calls = list(plan.calls)
        steps: list[StepRecord] = []
        replans: list[tuple[SkillCall, tuple[SearchResult, ...]]] = []
        exclude: dict[str, set[str]] = {}
        i = 0
        while i < len(calls):
            call = calls[i]
            spec = self.planner.registry.spec(call.skill)
            outcome = None
            for attempt in range(self.cfg.retry_budget + 1):
                outcome = self.skills[call.skill].run(self.robot, self.request(call, state))
                steps.append(StepRecord(call, attempt, outcome))
                if outcome.status is Status.SUCCESS:
                    break
                if Effect.MOVE in spec.effects:  # stopped somewhere along the way
                    state = dataclasses.replace(state, at_node=None)
            assert outcome is not None
            if outcome.status is Status.SUCCESS:
                state = spec.apply(state, call.args, call.target)
                i += 1
                continue
            final = Plan(plan.instruction, tuple(calls), plan.tasks)
            failed = f"{call} failed ({outcome.reason})"
            if len(replans) >= self.cfg.max_replans or not (0 <= call.task < len(plan.tasks)):
                why = "no task to replan" if call.task < 0 else f"{len(replans)} replans used"
                return _stopped(steps, replans, final, state, f"{failed}; {why}")
            task = plan.tasks[call.task]
            if task.query and call.target is not None:
                exclude.setdefault(task.query, set()).add(call.target)
            here = SymbolicState(self.current_node(state), state.holding)
            try:
                new, searches = self.planner.ground(
                    plan.tasks[call.task :],
                    self.graph,
                    start=here,
                    exclude=exclude,
                    task_offset=call.task,
                )
            except (SearchError, PlanError) as e:
                why = f"replanning found no alternative: {e}"
                return _stopped(steps, replans, final, state, f"{failed}; {why}")
            # A task already achieved (e.g. the navigation before a failed pick) is re-grounded
            # too; its calls are harmless (navigation from here to a new place).
            replans.append((call, searches))
            validate_plan(
                Plan(plan.instruction, new, plan.tasks), self.planner.registry, self.graph, here
            )
            state = here
            calls = calls[:i] + list(new)
        return ExecutionReport(
            True,
            tuple(steps),
            tuple(replans),
            Plan(plan.instruction, tuple(calls), plan.tasks),
            state,
        )


def _stopped(
    steps: list[StepRecord],
    replans: list[tuple[SkillCall, tuple[SearchResult, ...]]],
    plan: Plan,
    state: SymbolicState,
    reason: str,
) -> ExecutionReport:
    """The report of an execution that gave up at a failed call."""
    return ExecutionReport(False, tuple(steps), tuple(replans), plan, state, reason)
