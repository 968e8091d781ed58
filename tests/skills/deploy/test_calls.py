"""The deployment's call record: missing artifacts stop the run, every call is a row, replans are
events."""

import pytest

from skills.deploy.calls import (
    MissingSkill,
    MissingSkillArtifact,
    RecordedSkill,
    RecordingPlanner,
    SafetyStop,
    learned_skill,
    skill_artifact_dir,
)
from skills.interface import KinematicBase, Pose2D, SkillRequest, SymbolicState
from skills.navigation import NavigationSkill
from skills.planner.plan import Task
from skills.registry import NAVIGATE, PICK


def test_a_skill_without_artifact_is_missing_and_names_its_path(tmp_path):
    skill = learned_skill(PICK, tmp_path)
    assert isinstance(skill, MissingSkill)
    assert skill.path == tmp_path / "skills" / "pick" == skill_artifact_dir(tmp_path, "pick")
    with pytest.raises(MissingSkillArtifact, match=r"'pick'.*skills/pick/manifest\.json"):
        skill.run(KinematicBase(Pose2D(0, 0)), SkillRequest(args={"object": "soda can"}))


def test_a_broken_artifact_folder_fails_at_load_not_at_run(tmp_path):
    (tmp_path / "skills" / "pick").mkdir(parents=True)
    (tmp_path / "skills" / "pick" / "manifest.json").write_text("{}")
    with pytest.raises(Exception, match="manifest"):
        learned_skill(PICK, tmp_path)


def test_recorded_skill_rows_for_success_and_missing(tmp_path):
    rows = []
    robot = KinematicBase(Pose2D(0, 0))
    nav = RecordedSkill(NavigationSkill(NAVIGATE), rows, lambda p: f"wp@{p.x:.0f}", lambda: "")
    out = nav.run(robot, SkillRequest(target=Pose2D(1.0, 0.0)))
    assert out.ok and rows[0].status == "success" and rows[0].waypoint == "wp@1"
    assert rows[0].duration_s == pytest.approx(out.duration_s, abs=1e-3) and rows[0].duration_s > 1
    pick = RecordedSkill(
        MissingSkill(PICK, tmp_path / "skills" / "pick"), rows, str, lambda: "tilt"
    )
    with pytest.raises(MissingSkillArtifact):
        pick.run(robot, SkillRequest(args={"object": "soda can"}))
    assert (rows[1].skill, rows[1].status, rows[1].args) == (
        "pick",
        "missing",
        {"object": "soda can"},
    )
    assert "skills/pick/manifest.json" in rows[1].reason and rows[1].reason.endswith("safety: tilt")
    assert rows[1].start_s == pytest.approx(robot.time(), abs=1e-3)


def test_a_call_that_ends_in_damping_stops_the_run_after_its_row():
    rows, fault = [], []
    nav = RecordedSkill(NavigationSkill(NAVIGATE), rows, str, lambda: "".join(fault))
    robot = KinematicBase(Pose2D(0, 0))
    assert nav.run(robot, SkillRequest(target=Pose2D(0.5, 0.0))).ok
    fault.append("tilt 1.20 rad > 1.00")
    with pytest.raises(SafetyStop, match="navigate ended with the robot in damping: tilt"):
        nav.run(robot, SkillRequest(target=Pose2D(1.0, 0.0)))
    assert [r.status for r in rows] == ["success", "success"]
    assert rows[1].reason == "arrived; safety: tilt 1.20 rad > 1.00"


class _Planner:
    registry = "the registry"

    def __init__(self, fail):
        self.fail = fail

    def ground_traced(self, tasks, graph, *, start, exclude, task_offset):
        if self.fail:
            raise ValueError("nothing left")

        class R:
            calls, searches, replans = (), ("s",), ("gave up kitchen/bin",)

        return R


def test_recording_planner_logs_each_replan_and_delegates():
    events = []
    p = RecordingPlanner(_Planner(False), events, lambda: 1.5)
    assert p.registry == "the registry"
    task = Task(skill="pick", query="trash")
    calls, searches = p.ground([task], None, start=SymbolicState("a"), exclude={"trash": {"b"}})
    assert (calls, searches) == ((), ("s",))
    assert events == [{"time_s": 1.5, "from": "a", "holding": None, "excluded": {"trash": ["b"]},
                       "calls": [], "grounding_replans": ["gave up kitchen/bin"]}]  # fmt: skip
    with pytest.raises(ValueError):
        RecordingPlanner(_Planner(True), events, lambda: 2.0).ground(
            [], None, start=SymbolicState()
        )
    assert events[-1]["error"] == "ValueError: nothing left"
