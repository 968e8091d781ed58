"""An exported skill artifact runs as a deployment's skill call: texts from the request, one policy
step per frame period, commands to the robot, and the outcomes a caller must tell apart."""

import dataclasses

import numpy as np
import pytest

from experiments import export_skill
from runtime.robot_io import RobotState
from skills.deploy.calls import ArtifactSkill, UnsupportedSkillArtifact, learned_skill
from skills.interface import SkillRequest, Status
from skills.registry import PICK


class FakeRobot:
    """A `RobotInterface` that stands still and counts what the skill does."""

    control_dt = 0.02

    def __init__(self, size=32):
        self.t, self.sent, self.ticks, self.size = 0.0, [], 0, size
        self.last_command = None

    def time(self):
        return self.t

    def observe(self):
        state = RobotState(
            joint_pos=np.zeros(18), joint_vel=np.zeros(18), joint_tau=np.zeros(18),
            gripper_pos=0.04, base_quat=np.array([1.0, 0, 0, 0]), base_gyro=np.zeros(3),
            base_acc=np.array([0, 0, 9.81]), foot_contact=np.ones(4, bool), stamp=self.t,
            tick=self.ticks,
        )  # fmt: skip
        img = np.full((self.size, self.size, 3), 90, np.uint8)
        return {"state": state, "head": img, "wrist": img}

    def send(self, command):
        self.sent.append(command)
        self.last_command = command

    def step(self):
        self.ticks += 1
        self.t += self.control_dt


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory, smoke_skill_run):
    tmp_path = tmp_path_factory.mktemp("skill")
    run, _ = smoke_skill_run(tmp_path)
    out = tmp_path / "artifacts" / "skills" / PICK.name
    export_skill.main(export_skill.parse_args([str(run), "--out", str(out)]))
    return tmp_path / "artifacts"


def test_exported_skill_runs_as_a_deploy_call_until_its_budget(artifacts):
    skill = learned_skill(PICK, artifacts)
    assert isinstance(skill, ArtifactSkill)
    robot = FakeRobot()
    out = skill.run(robot, SkillRequest(args={"object": "red cube"}, timeout_s=0.4))
    # A random-init policy never signals the end: the budget ends the call. The smoke skill acts
    # at 25 Hz, so each action is held for two 50 Hz ticks.
    assert out.status in (Status.TIMEOUT, Status.SUCCESS)
    if out.status is Status.TIMEOUT:
        assert robot.ticks == 20 and len(robot.sent) == 10 and out.steps == 10
    assert all(np.all(np.isfinite(c.to_array())) for c in robot.sent)
    assert "skill/end_prob" in out.metrics


def test_missing_text_or_camera_is_a_failure_not_a_crash(artifacts):
    skill = learned_skill(PICK, artifacts)
    out = skill.run(FakeRobot(), SkillRequest(args={}, timeout_s=0.1))
    assert out.status is Status.FAILURE and "object" in out.reason
    out = skill.run(FakeRobot(size=16), SkillRequest(args={"object": "cube"}, timeout_s=0.1))
    assert out.status is Status.FAILURE and "expected uint8 (32, 32, 3)" in out.reason


def test_a_wbc_artifact_in_a_skill_folder_is_unsupported(tmp_path):
    import shutil

    from experiments.cli import REPO_ROOT

    dst = tmp_path / "skills" / PICK.name
    shutil.copytree(REPO_ROOT / "checkpoints" / "wbc" / "artifact", dst)
    with pytest.raises(UnsupportedSkillArtifact, match="not a skill artifact"):
        learned_skill(PICK, tmp_path)


class _Ends:
    """A runner step that signals the end on its first call, hand commanded closed or open."""

    def __init__(self, gripper):
        self.gripper = gripper

    def __call__(self, obs, proprio):
        from wbc.command import COMMAND_SIZE

        action = np.zeros(COMMAND_SIZE, np.float32)
        action[3:6], action[6], action[-1] = (0.45, 0.0, 0.25), 1.0, self.gripper
        return action, 0.99, True


@pytest.mark.parametrize(
    "opening, gripper, status, reason",
    [
        (
            0.0005,
            1.0,
            Status.FAILURE,
            "nothing in the gripper (finger opening 0.5 mm, commanded 0.0 mm",
        ),
        (0.012, 1.0, Status.SUCCESS, "end signal, holding (12.0 mm open)"),
        # A gripper command of 0.7 targets 12 mm: fingers there are not blocked by anything.
        (0.012, 0.7, Status.FAILURE, "finger opening 12.0 mm, commanded 12.0 mm"),
        (0.018, 0.7, Status.SUCCESS, "end signal, holding (18.0 mm open)"),
        (0.012, 0.0, Status.FAILURE, "gripper not commanded closed"),
    ],
)
def test_a_grasps_end_signal_with_an_empty_hand_is_a_failure(
    artifacts, opening, gripper, status, reason
):
    from wbc.command import Command

    skill = learned_skill(PICK, artifacts)
    robot = FakeRobot()
    observe = robot.observe

    def holding():
        obs = observe()
        import dataclasses

        return {**obs, "state": dataclasses.replace(obs["state"], gripper_pos=opening)}

    robot.observe = holding
    # The hand state of the last command: the end signal is read before this step's send.
    robot.send(Command.from_array(_Ends(gripper)(None, None)[0]))
    skill.runner.step = _Ends(gripper)
    out = skill.run(robot, SkillRequest(args={"object": "red cube"}, timeout_s=1.0))
    assert out.status is status and reason in out.reason, out


def test_a_place_is_not_checked_for_a_held_object(artifacts):
    from skills.deploy.calls import ArtifactSkill
    from skills.registry import PLACE

    skill = ArtifactSkill(PLACE, artifacts / "skills" / PICK.name)
    skill.runner.step = _Ends(0.0)
    robot = FakeRobot()
    out = skill.run(
        robot, SkillRequest(args={"object": "red cube", "receptacle": "bin"}, timeout_s=1.0)
    )
    assert out.status is Status.SUCCESS, out


def test_a_skill_that_starts_empty_handed_first_returns_the_hand_to_its_start_pose(artifacts):
    """A retry after a failed grasp starts where the demonstrations started, gripper open."""
    from wbc.command import Command

    skill = learned_skill(PICK, artifacts)
    ready = Command(
        base_twist=np.zeros(3, np.float32), ee_pos=np.array([0.45, 0.0, 0.25], np.float32),
        ee_quat=np.array([1.0, 0, 0, 0], np.float32), gripper=np.float32(0.0),
    )  # fmt: skip
    skill.ready_command = ready
    skill.runner.step = _Ends(1.0)
    robot = FakeRobot()
    lifted = Command.from_array(_Ends(1.0)(None, None)[0])  # the hand closed, elsewhere
    robot.send(dataclasses.replace(lifted, ee_pos=np.array([0.6, 0.0, -0.2], np.float32)))
    skill.run(robot, SkillRequest(args={"object": "red cube"}, timeout_s=1.0))
    n_ready = round(skill.ready_s / robot.control_dt)
    n_settle = round(skill.settle_s / robot.control_dt)  # the grasp's end is read after these
    moves = robot.sent[1 : 1 + n_ready]
    assert robot.ticks == n_ready + n_settle and len(robot.sent) == 1 + n_ready + n_settle
    for c in moves:
        np.testing.assert_array_equal(c.ee_pos, ready.ee_pos)
        assert float(c.gripper) == 0.0 and not np.any(c.base_twist)
    # At the start pose already: no move.
    robot = FakeRobot()
    robot.send(ready)
    skill.run(robot, SkillRequest(args={"object": "red cube"}, timeout_s=1.0))
    assert robot.ticks == n_settle  # no move first
