"""Learned-skill adapter: chunk execution, the end signal, command mapping, failures."""

import re

import numpy as np
import pytest

from skills.interface import KinematicBase, Pose2D, SkillRequest, Status
from skills.learned import LearnedSkill, LearnedSkillConfig, action_to_command
from skills.registry import PLACE
from wbc.command import COMMAND_SIZE, CommandLimits


class Logged(KinematicBase):
    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.sent = []

    def send(self, command):
        self.sent.append(command)
        super().send(command)


def chunk(vx=0.3, gripper=1.0, k=5):
    a = np.zeros((k, COMMAND_SIZE), np.float32)
    a[:, 0] = vx
    a[:, 3:6] = (0.5, 0.0, 0.2)
    a[:, 6] = 1.0
    a[:, 10] = gripper
    return a


def first_window_end(probs, tau, window):
    """1-based index of the step where `window` consecutive probabilities first exceed tau."""
    run = 0
    for i, p in enumerate(probs, 1):
        run = run + 1 if p > tau else 0
        if run == window:
            return i
    raise AssertionError("never fires")


def test_runs_chunks_until_end_detector_fires():
    calls = []

    def policy(obs, texts):
        calls.append(texts)
        n = len(calls)
        return chunk(), np.linspace(0.1 * n + 0.05, 0.1 * n + 0.45, 5)  # rising end probability

    robot = Logged(Pose2D(0, 0, 0))
    skill = LearnedSkill(PLACE, policy, cfg=LearnedSkillConfig(n_action_steps=3))  # EndDetector
    out = skill.run(robot, SkillRequest(args={"receptacle": "trash bin", "object": "trash"}))
    assert out.status is Status.SUCCESS and out.reason == "end signal"
    assert calls[0] == ("trash", "trash bin")  # texts in the spec's order
    assert out.steps == len(robot.sent)
    # Executed probabilities: call n runs its first 3 of linspace(0.1 n + .05, 0.1 n + .45, 5); the
    # detector (tau 0.8, window 10) fires on the 10th consecutive one above 0.8.
    executed = [p for n in range(1, 20) for p in np.linspace(0.1 * n + 0.05, 0.1 * n + 0.45, 5)[:3]]
    assert out.steps == first_window_end(executed, tau=0.8, window=10)
    assert out.metrics["skill/end_prob"] > 0.8
    c = robot.sent[0]
    np.testing.assert_allclose(c.ee_pos, (0.5, 0.0, 0.2))
    assert float(c.gripper) == 1.0
    assert robot.base_pose().x > 0.0  # the twist reached the base
    # Detector state is reset between runs: a second run needs the full window again.
    calls.clear()
    assert skill.run(robot, SkillRequest(args={"object": "a", "receptacle": "b"})).ok


def test_simple_stop_rule_and_timeout():
    robot = KinematicBase(Pose2D(0, 0, 0))
    skill = LearnedSkill(
        PLACE,
        lambda o, t: (chunk(), np.full(5, 0.5)),
        should_stop=lambda p: p > 0.9,
        cfg=LearnedSkillConfig(timeout_s=0.5),
    )
    out = skill.run(robot, SkillRequest(args={"object": "a", "receptacle": "b"}))
    assert out.status is Status.TIMEOUT and out.duration_s == pytest.approx(0.5, abs=0.021)


@pytest.mark.parametrize(
    "result, message",
    [
        ((np.zeros((4, 7)), np.zeros(4)), r"shape \(4, 7\)"),
        ((np.full((2, COMMAND_SIZE), np.nan), np.zeros(2)), "non-finite"),
        ((np.zeros((4, COMMAND_SIZE)), np.zeros(3)), "3 end probabilities for 4 actions"),
    ],
)
def test_bad_policy_output_is_a_failure(result, message):
    skill = LearnedSkill(PLACE, lambda o, t: result, should_stop=lambda p: False)
    out = skill.run(
        KinematicBase(Pose2D(0, 0)), SkillRequest(args={"object": "a", "receptacle": "b"})
    )
    assert out.status is Status.FAILURE and re.search(message, out.reason)


def test_missing_text_args_is_a_failure():
    skill = LearnedSkill(PLACE, lambda o, t: (chunk(), np.ones(5)), should_stop=lambda p: True)
    out = skill.run(KinematicBase(Pose2D(0, 0)), SkillRequest(args={"object": "a"}))
    assert out.status is Status.FAILURE and "receptacle" in out.reason


def test_action_to_command_clips_twist():
    a = chunk(vx=5.0)[0]
    a[2] = -3.0
    c = action_to_command(a, CommandLimits())
    np.testing.assert_allclose(c.base_twist, (0.8, 0.0, -1.0))
    np.testing.assert_allclose(c.to_array()[3:], a[3:])


def test_defaults_come_from_a_clip_act_policy_config():
    class Cfg:
        end_tau, end_window, n_action_steps = 0.5, 2, 3

    class Policy:
        cfg = Cfg()

        def __call__(self, obs, texts):
            return chunk(), np.full(5, 0.6)

    skill = LearnedSkill(PLACE, Policy())
    assert skill.cfg.n_action_steps == 3
    out = skill.run(
        KinematicBase(Pose2D(0, 0)), SkillRequest(args={"object": "a", "receptacle": "b"})
    )
    assert out.ok and out.steps == 2  # window 2 at tau 0.5


def test_a_policy_with_a_frame_rate_holds_each_action_for_its_frame_period():
    def policy(obs, texts):
        return chunk(k=4), np.zeros(4)

    policy.fps = 25.0  # the training data's rate; KinematicBase ticks at 50 Hz
    robot = Logged(Pose2D(0, 0, 0))
    skill = LearnedSkill(PLACE, policy, cfg=LearnedSkillConfig(n_action_steps=4, timeout_s=0.4))
    out = skill.run(robot, SkillRequest(args={"receptacle": "bin", "object": "can"}))
    assert out.status is Status.TIMEOUT
    assert len(robot.sent) == 10 and robot.time() == pytest.approx(0.4)
