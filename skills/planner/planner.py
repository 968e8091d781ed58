"""WildLMa-Planner: coarse decomposition, then fine grounding of each task in the scene graph.

`Planner.plan(instruction, graph)` runs the coarse planner (tasks), then for each task the fine
planner's breadth-first search (`fine.bfs_search`) for the waypoint it happens at. The chosen
waypoint becomes the task's navigation goal: a navigation task becomes `navigate @ waypoint`, and a
manipulation task becomes its skill call at that waypoint, preceded by a `navigate` if the robot is
not already there. Consecutive navigations collapse into the last one. Searches are cached per
place query within a plan. The plan is checked against the library and the graph
(`plan.validate_plan`) before it is returned. `Planner.ground` is also the replanning entry point:
the executor passes the remaining tasks, the robot's symbolic state and waypoints to avoid.

Every text argument of a call is grounded (`grounding.Grounder`) in the names the graph lists at
the call's waypoint, or in the held object's name: the skills only understand the words they were
trained on, so the instruction's words ("the trash", "trash can") are never passed on verbatim.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping, Sequence
from typing import Any

from skills.interface import Precondition, SkillSpec, SymbolicState
from skills.planner.coarse import Decomposer, LLMDecomposer
from skills.planner.fine import LLMScorer, NodeScorer, SearchError, SearchResult, bfs_search
from skills.planner.grounding import (
    AmbiguousArgument,
    Grounder,
    Grounding,
    NoAlternative,
    UnlistedArgument,
)
from skills.planner.llm import LLMClient
from skills.planner.plan import Plan, PlanError, SkillCall, Task, validate_plan
from skills.planner.prompts import task_text
from skills.planner.scene_graph import SceneGraph
from skills.registry import SkillRegistry, default_registry


@dataclasses.dataclass(frozen=True)
class PlanResult:
    """A validated plan and how it was found.

    Attributes:
      plan: the skill calls (and the tasks they ground).
      reasoning: the coarse planner's reasoning.
      searches: one fine-planner search per distinct place query, in task order.
      groundings: (task index, argument, grounding) of every text argument of the calls.
      replans: why a chosen waypoint was given up while grounding (one line each).
    """

    plan: Plan
    reasoning: str
    searches: tuple[SearchResult, ...]
    groundings: tuple[tuple[int, str, Grounding], ...] = ()
    replans: tuple[str, ...] = ()

    def format(self) -> str:
        """Human-readable plan and search trace."""
        lines = [f"instruction: {self.plan.instruction}", f"reasoning: {self.reasoning}", "tasks:"]
        lines += [
            f"  {i}. {task_text(t)}  [query: {t.query!r}]" for i, t in enumerate(self.plan.tasks)
        ]
        lines.append("search trace:")
        lines += ["  " + ln for s in self.searches for ln in s.format().splitlines()]
        if self.groundings:
            lines.append("grounding:")
            lines += [f"  task {i} {arg}: {g}" for i, arg, g in self.groundings]
        lines += [f"  replanned: {r}" for r in self.replans]
        lines.append("plan:")
        lines += [f"  {i}. {c}" for i, c in enumerate(self.plan.calls)]
        return "\n".join(lines)


@dataclasses.dataclass(frozen=True)
class Grounded:
    """The output of `Planner.ground_traced`: calls, searches and the grounding trace."""

    calls: tuple[SkillCall, ...]
    searches: tuple[SearchResult, ...]
    groundings: tuple[tuple[int, str, Grounding], ...]
    replans: tuple[str, ...]


class _NoPlace(Exception):
    """The search for a place query found no waypoint left (all excluded)."""

    def __init__(self, error: SearchError, query: str):
        super().__init__(str(error))
        self.error, self.query = error, query


class _Unlisted(Exception):
    """An argument the chosen waypoint does not list, with the query that chose it."""

    def __init__(self, error: UnlistedArgument, query: str, node: str):
        super().__init__(str(error))
        self.error, self.query, self.node = error, query, node


def _from_hand(spec: SkillSpec, arg: str) -> bool:
    """Whether the argument names the held object (the `object` of a skill that needs one)."""
    return arg == "object" and Precondition.HOLDING in spec.preconditions


class Planner:
    """Coarse-to-fine planner over a skill registry."""

    def __init__(
        self,
        decomposer: Decomposer,
        scorer: NodeScorer,
        registry: SkillRegistry | None = None,
        *,
        beam_width: int = 1,
        grounder: Grounder | None = None,
    ):
        self.decomposer = decomposer
        self.scorer = scorer
        self.registry = registry if registry is not None else default_registry()
        self.beam_width = beam_width
        self.grounder = grounder if grounder is not None else Grounder()
        self.nav_skill = self.registry.navigation_skill()

    def ground(
        self, tasks: Sequence[Task], graph: SceneGraph, **kwargs: Any
    ) -> tuple[tuple[SkillCall, ...], tuple[SearchResult, ...]]:
        """The calls and searches of `ground_traced` (same arguments), without the trace."""
        r = self.ground_traced(tasks, graph, **kwargs)
        return r.calls, r.searches

    def ground_traced(
        self,
        tasks: Sequence[Task],
        graph: SceneGraph,
        *,
        start: SymbolicState | None = None,
        exclude: Mapping[str, Collection[str]] | None = None,
        task_offset: int = 0,
    ) -> Grounded:
        """Skill calls for `tasks` (fine planning), their text arguments grounded in the graph.

        A word the chosen waypoint does not list is a planning error: that waypoint, and every
        other that cannot ground the word, is excluded for the task's place query and the tasks
        are grounded again (the executor's replanning, before anything runs), so the search
        moves to the best place that lists it. A word no waypoint lists cannot be fixed that way
        and fails at once, as does an ambiguous one.

        Args:
          tasks: coarse tasks, in order.
          graph: the scene graph.
          start: where the robot is and what it holds.
          exclude: place query -> waypoint ids not to choose for it (failed there before).
          task_offset: index of `tasks[0]` in the full task list (stored in `SkillCall.task`).

        Returns:
          The calls, the searches run (one per distinct query), each argument's grounding and
          each replan grounding caused.

        Raises:
          PlanError: an argument is listed nowhere the search can go, or is ambiguous.
        """
        start = start if start is not None else SymbolicState()
        avoid = {q: set(ws) for q, ws in (exclude or {}).items()}
        self._check_listed_somewhere(tasks, graph, start)
        replans: list[str] = []
        while True:
            try:
                return self._ground_once(tasks, graph, start, avoid, task_offset, tuple(replans))
            except _Unlisted as e:
                if not e.query:
                    raise e.error from None
                # One replan, not one per waypoint: every place that cannot ground the word
                # leaves the search for this query (each excluded node is one the scorer chose).
                fits = {w.id for w in graph.waypoints if self._fits(e.error.word, w.objects)}
                avoid.setdefault(e.query, set()).update(
                    {e.node} | {w.id for w in graph.waypoints} - fits
                )
                replans.append(
                    f"{e.error.problems[0]}; replanning {e.query!r} among the waypoints that "
                    f"list it: {sorted(fits - avoid[e.query])}"
                )
            except _NoPlace as e:
                why = [f"no waypoint left for {e.query!r}: {e.error}", *replans[-1:]]
                word = self._placed_word(tasks, e.query)
                if word is None:
                    raise PlanError(why) from None
                # Say where the object could still be (or the nearest places and containers
                # when only the failed waypoints list it) instead of only "nothing left".
                listing = {w.id for w in graph.waypoints if self._fits(word, w.objects)}
                failed = sorted(avoid.get(e.query, set()) & listing) or sorted(
                    avoid.get(e.query, ())
                )
                alt = self.grounder.alternatives(word, graph.waypoints, failed)
                raise NoAlternative(alt, why) from None

    def _fits(self, word: str, names: Sequence[str]) -> bool:
        return self.grounder.fits(word, names)

    def _placed_word(self, tasks: Sequence[Task], query: str) -> str | None:
        """The first object word a task of `query` grounds at its place (None: it has none)."""
        for t in tasks:
            if t.query != query or t.skill not in self.registry:
                continue
            spec = self.registry.spec(t.skill)
            for arg in spec.text_args:
                word = t.args.get(arg, "")
                if word.strip() and not _from_hand(spec, arg):
                    return word
        return None

    def _check_listed_somewhere(
        self, tasks: Sequence[Task], graph: SceneGraph, start: SymbolicState
    ) -> None:
        """Fail before any search when a word grounds at no waypoint (replanning cannot help)."""
        listed = tuple(dict.fromkeys(o for w in graph.waypoints for o in w.objects))
        for t in tasks:
            if t.skill not in self.registry:
                continue  # validate_plan names unknown skills
            spec = self.registry.spec(t.skill)
            for arg in spec.text_args:
                word = t.args.get(arg, "")
                if not word.strip() or _from_hand(spec, arg):
                    continue
                try:
                    self.grounder.resolve(word, listed, "any waypoint")
                except UnlistedArgument as e:
                    raise PlanError(
                        [f"task {task_text(t)!r}: {e.problems[0]}; no replan can ground it"]
                    ) from None
                except AmbiguousArgument:
                    pass  # several waypoints list a fit; the chosen waypoint decides

    def _ground_once(
        self,
        tasks: Sequence[Task],
        graph: SceneGraph,
        start: SymbolicState,
        exclude: Mapping[str, Collection[str]],
        task_offset: int,
        replans: tuple[str, ...],
    ) -> Grounded:
        cache: dict[str, SearchResult] = {}
        calls: list[SkillCall] = []
        groundings: list[tuple[int, str, Grounding]] = []
        at, held = start.at_node, start.holding
        for k, t in enumerate(tasks):
            idx = task_offset + k
            if t.query:
                if t.query not in cache:
                    try:
                        cache[t.query] = bfs_search(
                            graph,
                            t.query,
                            self.scorer,
                            task=task_text(t),
                            beam_width=self.beam_width,
                            exclude=exclude.get(t.query, ()),
                        )
                    except SearchError as e:
                        raise _NoPlace(e, t.query) from None
                node: str | None = cache[t.query].node
            else:
                node = at
            if t.skill == self.nav_skill:
                calls.append(SkillCall(t.skill, dict(t.args), node, idx))
                at = node
                continue
            if node is not None and node != at:
                calls.append(SkillCall(self.nav_skill, {}, node, idx))
                at = node
            args = {}
            spec = self.registry.spec(t.skill) if t.skill in self.registry else None
            for arg, word in t.args.items():
                g = self._ground_arg(spec, arg, word, graph, node, held, t.query)
                if g is not None:
                    groundings.append((idx, arg, g))
                args[arg] = g.name if g is not None else word
            calls.append(SkillCall(t.skill, args, node, idx))
            if spec is not None:
                held = spec.apply(SymbolicState(at, held), args, node).holding
        collapsed: list[SkillCall] = []
        for c in calls:
            if collapsed and c.skill == self.nav_skill and collapsed[-1].skill == self.nav_skill:
                collapsed[-1] = c
            else:
                collapsed.append(c)
        # A navigation to where the robot already stands is a no-op.
        here, kept = start.at_node, []
        for c in collapsed:
            if c.skill == self.nav_skill:
                if c.target == here:
                    continue
                here = c.target
            kept.append(c)
        return Grounded(tuple(kept), tuple(cache.values()), tuple(groundings), replans)

    def _ground_arg(
        self,
        spec: SkillSpec | None,
        arg: str,
        word: str,
        graph: SceneGraph,
        node: str | None,
        held: str | None,
        query: str,
    ) -> Grounding | None:
        """The grounding of one argument, None where `validate_plan` will name the problem."""
        if spec is None or arg not in spec.text_args or not word.strip():
            return None
        if _from_hand(spec, arg):
            if held is None:
                return None  # "needs a held object" is reported by validate_plan
            try:
                return self.grounder.resolve(word, (held,), "the hand")
            except UnlistedArgument:
                raise PlanError([f"{spec.name} of {word!r} but the robot holds {held!r}"]) from None
        if node is None:
            return None  # "needs a target waypoint"
        try:
            return self.grounder.resolve(word, graph.waypoint(node).objects, node)
        except UnlistedArgument as e:
            raise _Unlisted(e, query, node) from None

    def plan(
        self, instruction: str, graph: SceneGraph, *, start: SymbolicState | None = None
    ) -> PlanResult:
        """Decompose, ground and validate.

        Raises:
          PlanError: the decomposition or the grounded plan fails the library/graph checks.
        """
        start = start if start is not None else SymbolicState()
        dec = self.decomposer.decompose(instruction, self.registry)
        r = self.ground_traced(dec.tasks, graph, start=start)
        plan = Plan(instruction, r.calls, dec.tasks)
        validate_plan(plan, self.registry, graph, start)
        return PlanResult(plan, dec.reasoning, r.searches, r.groundings, r.replans)


def offline_planner(registry: SkillRegistry | None = None, *, beam_width: int = 1) -> Planner:
    """The no-network default: rule grammar + MiniLM embedding scorer.

    Greedy descent (beam 1) by default: cosine similarities of leaves under different rooms are
    not calibrated against each other ("trash" scores high at the trash bin), so the room level's
    decision is kept rather than overruled by a leaf elsewhere.
    """
    from skills.planner.offline import EmbeddingScorer, RuleDecomposer

    scorer = EmbeddingScorer()
    grounder = Grounder(embed=scorer.embed)  # one embedding cache for places and words
    return Planner(RuleDecomposer(), scorer, registry, beam_width=beam_width, grounder=grounder)


def llm_planner(
    client: LLMClient, registry: SkillRegistry | None = None, *, beam_width: int = 1
) -> Planner:
    """The LLM planner: chain-of-thought decomposition + LLM node scoring.

    Arguments are grounded with MiniLM as the last rule, loaded only when a word needs it (an
    LLM's words are usually listed, normalised or synonyms, and the `planner` extra may be absent).
    """
    from skills.planner.embedding import encode

    return Planner(
        LLMDecomposer(client),
        LLMScorer(client),
        registry,
        beam_width=beam_width,
        grounder=Grounder(embed=encode),
    )
