"""Executor: real navigation on a kinematic base, learned-skill adapters with scripted policies,
retries and replanning after failure."""

import dataclasses
import math

import numpy as np
import pytest

from skills.interface import KinematicBase, SymbolicState
from skills.learned import LearnedSkillConfig
from skills.navigation import NavigationConfig
from skills.planner.executor import ExecutorConfig, PlanExecutor
from skills.planner.fine import FunctionScorer
from skills.planner.offline import RuleDecomposer
from skills.planner.plan import Plan, PlanError, SkillCall
from skills.planner.planner import Planner
from skills.planner.scene_graph import SceneGraph
from skills.registry import default_registry


def keyword_scorer():
    def fn(task, query, cands):
        words = query.lower().split()
        return [sum(w in c.text().lower() for w in words) / len(words) for c in cands]

    return FunctionScorer(fn)


def scripted_policy(works_at, gripper):
    """A chunking policy that signals 'end' only when the base is within 0.3 m of `works_at`."""

    def policy(obs, texts):
        assert isinstance(texts, tuple) and all(isinstance(t, str) for t in texts)
        x, y, _ = obs["base_pose"]
        near = works_at is None or math.hypot(x - works_at[0], y - works_at[1]) < 0.3
        chunk = np.zeros((8, 11), np.float32)
        chunk[:, 3:6] = (0.5, 0.0, 0.1)
        chunk[:, 6] = 1.0
        chunk[:, 10] = gripper
        return chunk, np.full(8, 0.95 if near else 0.2, np.float32)

    return policy


def make(home, pick_works_at, cfg=None, start="hallway/entrance"):
    reg = default_registry()
    planner = Planner(RuleDecomposer(), keyword_scorer(), reg)
    lcfg = LearnedSkillConfig(n_action_steps=4, timeout_s=1.0)
    skills = {
        "navigate": reg.make("navigate", cfg=NavigationConfig(timeout_s=60.0)),
        "pick": reg.make("pick", policy=scripted_policy(pick_works_at, 1.0), cfg=lcfg),
        "place": reg.make("place", policy=scripted_policy(None, 0.0), cfg=lcfg),
    }
    robot = KinematicBase(home.waypoint(start).pose, lag_s=0.05)
    return planner, PlanExecutor(planner, home, skills, robot, cfg), robot


def test_clean_the_trash_runs_to_completion(home):
    planner, ex, robot = make(home, pick_works_at=home.waypoint("hallway/middle").pose.as_tuple())
    result = planner.plan(
        "clean the trash in the hallway", home, start=SymbolicState("hallway/entrance")
    )
    report = ex.execute(result.plan)
    assert report.success, report.format()
    assert [s.call.skill for s in report.steps] == ["navigate", "pick", "navigate", "place"]
    assert report.state == SymbolicState("kitchen/bin", None)
    assert robot.base_pose().distance(home.waypoint("kitchen/bin").pose) < 0.1
    # The navigation went along the edges: hallway/middle -> kitchen/door -> kitchen/bin.
    assert robot.distance_travelled == pytest.approx(4.5 + 2.0 + math.hypot(2.0, 1.5), abs=0.6)
    assert report.steps[1].outcome.reason == "end signal"


def trash_all_along_the_hallway(home):
    """The sample home with a paper cup (trash, by the grounding's categories) at the hallway
    waypoints that list no trash: a call may only pick trash where the graph lists some, so each
    replan needs a place that does."""
    wps = tuple(
        dataclasses.replace(w, objects=(*w.objects, "paper cup"))
        if w.parent == "hallway" and "trash" not in w.objects
        else w
        for w in home.waypoints
    )
    return SceneGraph(home.nodes, wps, home.edges)


def test_failure_retries_then_replans_to_next_best_place(home):
    home = trash_all_along_the_hallway(home)
    east = home.waypoint("hallway/east_end").pose.as_tuple()
    planner, ex, robot = make(home, pick_works_at=east)
    plan = planner.plan(
        "clean the trash in the hallway", home, start=SymbolicState("hallway/entrance")
    ).plan
    assert plan.calls[1].target == "hallway/middle"  # the planner's first guess is wrong
    report = ex.execute(plan)
    assert report.success, report.format()
    picks = [
        (s.call.target, s.attempt, s.outcome.status.value)
        for s in report.steps
        if s.call.skill == "pick"
    ]
    # Retry budget 1 at each place, then replan excluding it: middle, entrance, east end.
    assert picks == [
        ("hallway/middle", 0, "timeout"),
        ("hallway/middle", 1, "timeout"),
        ("hallway/entrance", 0, "timeout"),
        ("hallway/entrance", 1, "timeout"),
        ("hallway/east_end", 0, "success"),
    ]
    assert len(report.replans) == 2
    assert report.final_plan.calls[-1].target == "kitchen/bin"
    assert report.state.holding is None


def test_replan_skips_places_that_do_not_list_the_object(home):
    """In the sample home only hallway/middle and living_room/sofa list trash: after the pick
    fails at the middle, the replan goes to the sofa, never to a hallway waypoint without trash."""
    sofa = home.waypoint("living_room/sofa").pose.as_tuple()
    planner, ex, _ = make(home, pick_works_at=sofa)
    plan = planner.plan(
        "clean the trash in the hallway", home, start=SymbolicState("hallway/entrance")
    ).plan
    report = ex.execute(plan)
    assert report.success, report.format()
    picks = [
        (s.call.target, s.outcome.status.value) for s in report.steps if s.call.skill == "pick"
    ]
    assert picks == [
        ("hallway/middle", "timeout"),
        ("hallway/middle", "timeout"),
        ("living_room/sofa", "success"),
    ]
    assert len(report.replans) == 1


def test_replan_stops_when_no_other_place_lists_the_object(home):
    planner, ex, _ = make(home, pick_works_at=(100.0, 100.0), cfg=ExecutorConfig(max_replans=5))
    plan = planner.plan("pick up the trash bin", home, start=SymbolicState("hallway/entrance")).plan
    assert [c.target for c in plan.calls if c.skill == "pick"] == ["kitchen/bin"]
    report = ex.execute(plan)
    assert not report.success
    assert "replanning found no alternative" in report.reason
    assert "'trash bin' is not listed at" in report.reason
    # the error says where the operator could look instead (planner -> Grounder.alternatives)
    assert (
        "'trash bin' is listed only at kitchen/bin, given up after failing there" in report.reason
    )
    assert "nearest other waypoints: " in report.reason
    assert {s.call.target for s in report.steps if s.call.skill == "pick"} == {"kitchen/bin"}


def test_gives_up_after_replan_budget(home):
    planner, ex, _ = make(
        home, pick_works_at=(100.0, 100.0), cfg=ExecutorConfig(retry_budget=0, max_replans=1)
    )
    plan = planner.plan(
        "clean the trash in the hallway", home, start=SymbolicState("hallway/entrance")
    ).plan
    report = ex.execute(plan)
    assert not report.success
    assert "1 replans used" in report.reason
    assert len([s for s in report.steps if s.call.skill == "pick"]) == 2


def test_rejects_invalid_plan_before_moving(home):
    _, ex, robot = make(home, pick_works_at=None)
    with pytest.raises(PlanError, match="unknown node 'kitchen/attic'"):
        ex.execute(Plan("x", (SkillCall("navigate", {}, "kitchen/attic"),)))
    with pytest.raises(PlanError, match=r"no runnable skill given for \['open_door'\]"):
        ex.execute(
            Plan(
                "x",
                (
                    SkillCall("navigate", {}, "hallway/east_end"),
                    SkillCall("open_door", {"object": "office door"}, "hallway/east_end"),
                ),
            )
        )
    assert robot.time() == 0.0
