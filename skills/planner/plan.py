"""The typed plan: coarse tasks, skill calls, their JSON form, parser and validator.

A `Task` is one step of the coarse decomposition ("pick up the trash", skill `pick`, args
{object: trash}, query "trash in the hallway"). Grounding a task in the scene graph gives a
`SkillCall`: a registered skill, its text arguments and its target waypoint. A `Plan` is the
instruction, the tasks and the calls; it round-trips through JSON. `parse_plan` reads a plan
(or a bare list of calls) from an LLM's JSON, and `check_plan` verifies it against the skill
library and the graph - unknown skills or nodes, missing text arguments, abstract targets, and
symbolic preconditions simulated call by call - before anything executes.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from typing import Any

from skills.interface import Precondition, SkillSpec, SymbolicState
from skills.planner.llm import parse_json
from skills.planner.scene_graph import SceneGraph
from skills.registry import SkillRegistry


class PlanError(ValueError):
    """A plan is malformed or infeasible; `problems` lists each issue."""

    def __init__(self, problems: Sequence[str]):
        self.problems = tuple(problems)
        super().__init__("invalid plan:\n" + "\n".join(f"  - {p}" for p in self.problems))


def _str_map(where: str, v: Any) -> dict[str, str]:
    if v is None:
        return {}
    if not isinstance(v, Mapping) or not all(
        isinstance(k, str) and isinstance(x, str) for k, x in v.items()
    ):
        raise PlanError([f"{where} must be an object of strings, got {v!r}"])
    return dict(v)


@dataclasses.dataclass(frozen=True)
class Task:
    """One coarse step.

    Attributes:
      skill: the skill that performs it.
      args: its text arguments.
      query: where it happens, in words; the fine planner scores nodes against it ("" = where the
        robot already is).
      text: the step in words, for traces ("pick up the trash").
    """

    skill: str
    args: Mapping[str, str] = dataclasses.field(default_factory=dict)
    query: str = ""
    text: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "skill": self.skill,
            "args": dict(self.args),
            "query": self.query,
            "text": self.text,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "task") -> Task:
        if not isinstance(d, Mapping):
            raise PlanError([f"{where} must be an object, got {d!r}"])
        skill = d.get("skill")
        if not isinstance(skill, str) or not skill:
            raise PlanError([f"{where}.skill must be a non-empty string, got {skill!r}"])
        query = d.get("query", d.get("where", ""))
        text = d.get("text", "")
        if not isinstance(query, str) or not isinstance(text, str):
            raise PlanError([f"{where}.query and {where}.text must be strings"])
        return cls(skill, _str_map(f"{where}.args", d.get("args")), query, text)


@dataclasses.dataclass(frozen=True)
class SkillCall:
    """One executable step.

    Attributes:
      skill: registered skill name.
      args: text arguments by name.
      target: waypoint id the call happens at (navigation goal, or where a skill acts).
      task: index of the `Task` this call grounds (for replanning), -1 if none.
    """

    skill: str
    args: Mapping[str, str] = dataclasses.field(default_factory=dict)
    target: str | None = None
    task: int = -1

    def to_dict(self) -> dict[str, Any]:
        return {
            "skill": self.skill,
            "args": dict(self.args),
            "target": self.target,
            "task": self.task,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "call") -> SkillCall:
        if not isinstance(d, Mapping):
            raise PlanError([f"{where} must be an object, got {d!r}"])
        skill = d.get("skill")
        if not isinstance(skill, str) or not skill:
            raise PlanError([f"{where}.skill must be a non-empty string, got {skill!r}"])
        target = d.get("target")
        if target is not None and not isinstance(target, str):
            raise PlanError([f"{where}.target must be a node id string or null, got {target!r}"])
        task = d.get("task", -1)
        if not isinstance(task, int) or isinstance(task, bool):
            raise PlanError([f"{where}.task must be an integer, got {task!r}"])
        return cls(skill, _str_map(f"{where}.args", d.get("args")), target, task)

    def __str__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.args.items())
        at = f" @ {self.target}" if self.target else ""
        return f"{self.skill}({args}){at}"


@dataclasses.dataclass(frozen=True)
class Plan:
    """An instruction, its coarse tasks and the grounded skill calls."""

    instruction: str
    calls: tuple[SkillCall, ...]
    tasks: tuple[Task, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "instruction": self.instruction,
            "tasks": [t.to_dict() for t in self.tasks],
            "calls": [c.to_dict() for c in self.calls],
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Plan:
        if not isinstance(d, Mapping):
            raise PlanError([f"a plan must be a JSON object, got {type(d).__name__}"])
        calls = d.get("calls")
        if not isinstance(calls, list):
            raise PlanError([f"plan 'calls' must be a list, got {calls!r}"])
        tasks = d.get("tasks", [])
        if not isinstance(tasks, list):
            raise PlanError([f"plan 'tasks' must be a list, got {tasks!r}"])
        instruction = d.get("instruction", "")
        if not isinstance(instruction, str):
            raise PlanError(["plan 'instruction' must be a string"])
        return cls(
            instruction,
            tuple(SkillCall.from_dict(c, f"calls[{i}]") for i, c in enumerate(calls)),
            tuple(Task.from_dict(t, f"tasks[{i}]") for i, t in enumerate(tasks)),
        )

    @classmethod
    def from_json(cls, text: str) -> Plan:
        return parse_plan(text)


def parse_plan(reply: str | Mapping[str, Any] | Sequence[Any], instruction: str = "") -> Plan:
    """Read a plan from an LLM reply.

    Accepts a `Plan.to_dict` object, an object {"calls": [...]} or a bare list of calls, as parsed
    JSON or as text (code fences and surrounding prose are tolerated; see `llm.parse_json`).

    Raises:
      PlanError: naming the malformed part.
    """
    obj: Any = reply
    if isinstance(reply, str):
        try:
            obj = parse_json(reply)
        except ValueError as e:
            raise PlanError([f"the plan is not valid JSON: {e}"]) from None
    if isinstance(obj, list):
        obj = {"calls": obj}
    if isinstance(obj, Mapping) and "instruction" not in obj and instruction:
        obj = {**obj, "instruction": instruction}
    return Plan.from_dict(obj)


def check_plan(
    plan: Plan,
    registry: SkillRegistry,
    graph: SceneGraph,
    start: SymbolicState | None = None,
) -> list[str]:
    """Every problem of `plan` against the library and the graph (empty if it may run).

    Checks, per call: the skill is registered; its text arguments are exactly the declared ones and
    non-empty, and each is a name the target waypoint lists (the held object's `object` argument
    is checked against the hand instead); a target is given when the skill needs one and names a
    waypoint of the graph; and the skill's preconditions hold in the symbolic state reached by the
    calls before it.
    """
    problems: list[str] = []
    state = start if start is not None else SymbolicState()
    for i, c in enumerate(plan.calls):
        where = f"call {i} {c}"
        if c.skill not in registry:
            problems.append(
                f"{where}: unknown skill {c.skill!r}; the library has {list(registry.names)}"
            )
            continue
        spec = registry.spec(c.skill)
        missing = [a for a in spec.text_args if not c.args.get(a, "").strip()]
        extra = [a for a in c.args if a not in spec.text_args]
        if missing:
            problems.append(f"{where}: missing text argument(s) {missing} of {c.skill!r}")
        if extra:
            problems.append(
                f"{where}: unknown argument(s) {extra}; {c.skill!r} takes {list(spec.text_args)}"
            )
        if c.target is not None:
            if c.target not in graph:
                problems.append(f"{where}: unknown node {c.target!r}")
                continue
            if not graph.is_waypoint(c.target):
                problems.append(
                    f"{where}: target {c.target!r} is a {graph.node(c.target).level}, not a waypoint"
                )
                continue
        elif spec.needs_target:
            problems.append(f"{where}: {c.skill!r} needs a target waypoint")
            continue
        if 0 <= c.task < len(plan.tasks) or c.task == -1 or not plan.tasks:
            pass
        else:
            problems.append(f"{where}: task index {c.task} outside the {len(plan.tasks)} tasks")
        if c.target is not None:
            problems += [f"{where}: {u}" for u in _unlisted(spec, c.args, graph, c.target)]
        unmet = spec.check(state, c.args, c.target)
        problems += [f"{where}: {u}" for u in unmet]
        state = spec.apply(state, c.args, c.target)
    return problems


def _unlisted(
    spec: SkillSpec, args: Mapping[str, str], graph: SceneGraph, target: str
) -> list[str]:
    """Arguments the target waypoint does not list (the words the skills were trained on)."""
    listed = graph.waypoint(target).objects
    out = []
    for arg in spec.text_args:
        word = args.get(arg, "")
        from_hand = arg == "object" and Precondition.HOLDING in spec.preconditions
        if word.strip() and not from_hand and word not in listed:
            out.append(f"{arg} {word!r} is not listed at {target} (lists {list(listed)})")
    return out


def validate_plan(
    plan: Plan,
    registry: SkillRegistry,
    graph: SceneGraph,
    start: SymbolicState | None = None,
) -> Plan:
    """`plan` if `check_plan` finds nothing; otherwise raise PlanError listing the problems."""
    problems = check_plan(plan, registry, graph, start)
    if problems:
        raise PlanError(problems)
    return plan
