"""Navigation skill on a kinematic base: reaching waypoints, limits, stall and timeout."""

import math

import numpy as np
import pytest

from skills.interface import Disc, KinematicBase, Pose2D, SkillRequest, Status, wrap_angle
from skills.navigation import NavigationConfig, NavigationSkill, pd_twist
from skills.registry import NAVIGATE
from wbc.command import Command, CommandLimits


class Logged(KinematicBase):
    """A kinematic base that records every command it is sent."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.sent: list[Command] = []

    def send(self, command):
        self.sent.append(command)
        super().send(command)


@pytest.mark.parametrize("holonomic", [True, False])
@pytest.mark.parametrize("lag_s", [0.0, 0.2])
def test_reaches_waypoints_along_path(holonomic, lag_s):
    robot = Logged(Pose2D(0.0, 0.0, 0.0), holonomic=holonomic, lag_s=lag_s)
    nav = NavigationSkill(NAVIGATE)
    path = (Pose2D(2.0, 0.0), Pose2D(2.0, 2.0))
    goal = Pose2D(4.0, 2.5, -2.5)
    out = nav.run(robot, SkillRequest(target=goal, path=path))
    assert out.status is Status.SUCCESS, out
    assert out.reason == "arrived"
    pose = robot.base_pose()
    assert pose.distance(goal) <= nav.cfg.pos_tol
    assert abs(wrap_angle(pose.yaw - goal.yaw)) <= nav.cfg.yaw_tol
    assert out.metrics["nav/waypoints_passed"] == 2.0
    # It went through the path, not straight to the goal.
    assert robot.distance_travelled > 2.0 + 2.0 + math.hypot(2.0, 0.5) - 0.8
    twists = np.stack([np.asarray(c.base_twist) for c in robot.sent])
    lim = CommandLimits()
    assert twists[:, 0].max() <= lim.vx[1] + 1e-6 and twists[:, 0].min() >= lim.vx[0] - 1e-6
    assert np.abs(twists[:, 1]).max() <= lim.vy[1] + 1e-6
    assert np.abs(twists[:, 2]).max() <= lim.yaw_rate[1] + 1e-6
    np.testing.assert_array_equal(twists[-1], 0.0)  # stops on arrival
    assert out.duration_s == pytest.approx(out.steps * robot.control_dt)


def test_already_there_succeeds_immediately():
    robot = KinematicBase(Pose2D(1.0, 1.0, 0.5))
    out = NavigationSkill(NAVIGATE).run(robot, SkillRequest(target=Pose2D(1.02, 1.0, 0.52)))
    assert out.status is Status.SUCCESS and out.steps == 0


def test_reports_stall_when_blocked():
    robot = KinematicBase(Pose2D(0.0, 0.0, 0.0), obstacles=[Disc(1.5, 0.0, 0.5)])
    cfg = NavigationConfig(stall_window_s=1.0)
    out = NavigationSkill(NAVIGATE, cfg).run(robot, SkillRequest(target=Pose2D(3.0, 0.0, 0.0)))
    assert out.status is Status.FAILURE
    assert out.reason.startswith("stalled")
    assert 0.9 < robot.base_pose().x < 1.0  # stopped at the obstacle's edge
    assert out.metrics["nav/pos_error"] > 1.9
    assert out.duration_s < 5.0  # gave up soon after progress stopped, not at the timeout


def test_timeout():
    robot = KinematicBase(Pose2D(0.0, 0.0, 0.0))
    out = NavigationSkill(NAVIGATE).run(
        robot, SkillRequest(target=Pose2D(20.0, 0.0, 0.0), timeout_s=2.0)
    )
    assert out.status is Status.TIMEOUT
    assert out.duration_s == pytest.approx(2.0, abs=robot.control_dt)


def test_keeps_arm_command_while_driving():
    robot = Logged(Pose2D(0.0, 0.0, 0.0))
    held = Command(
        base_twist=np.zeros(3, np.float32),
        ee_pos=np.array([0.3, 0.1, 0.4], np.float32),
        ee_quat=np.array([0.0, 1.0, 0.0, 0.0], np.float32),
        gripper=np.float32(1.0),
    )
    robot.send(held)
    NavigationSkill(NAVIGATE).run(robot, SkillRequest(target=Pose2D(1.0, 0.0, 0.0)))
    for c in robot.sent[1:]:
        np.testing.assert_array_equal(c.ee_pos, held.ee_pos)
        assert float(c.gripper) == 1.0


def test_pd_twist_points_at_goal_and_clips():
    cfg = NavigationConfig()
    tw, err = pd_twist(
        cfg, Pose2D(0, 0, 0), Pose2D(10.0, 0.0), align=False, prev_error=None, dt=0.02
    )
    assert tw[0] == pytest.approx(cfg.limits.vx[1]) and tw[1] == pytest.approx(0.0)
    assert err[0] == pytest.approx(10.0)
    # Goal far behind: turn at full rate on a tight arc (the forward creep only, while facing
    # away); near behind: turn in place.
    tw, _ = pd_twist(cfg, Pose2D(0, 0, 0), Pose2D(-2.0, 0.1), align=False, prev_error=None, dt=0.02)
    assert tw[0] == pytest.approx(cfg.turn_speed) and abs(tw[2]) == pytest.approx(
        cfg.limits.yaw_rate[1]
    )
    tw, _ = pd_twist(cfg, Pose2D(0, 0, 0), Pose2D(-0.5, 0.1), align=False, prev_error=None, dt=0.02)
    assert tw[0] == pytest.approx(0.0) and abs(tw[2]) == pytest.approx(cfg.limits.yaw_rate[1])


def test_pd_twist_keeps_the_command_above_the_wbc_deadband_until_in_tolerance():
    """Near the goal the PD tapers off; the twist is held at min_speed / min_yaw_rate (the
    shipped WBC stands still under small twists) while outside the tolerances, and not at all
    within them or sideways while the robot still turns toward the goal."""
    cfg = NavigationConfig()
    start = Pose2D(0, 0, 0)
    tw, _ = pd_twist(cfg, start, Pose2D(0.2, 0.0), align=False, prev_error=None, dt=0.02)
    assert 1.2 * 0.2 < cfg.min_speed and tw[0] == pytest.approx(cfg.min_speed)
    tw, _ = pd_twist(cfg, start, Pose2D(0.05, 0.0), align=False, prev_error=None, dt=0.02)
    assert tw[0] == pytest.approx(cfg.kp_lin * 0.05)  # within pos_tol: the plain PD
    tw, _ = pd_twist(cfg, start, Pose2D(0.0, 0.0, 0.2), align=True, prev_error=None, dt=0.02)
    assert tw[2] == pytest.approx(cfg.min_yaw_rate)  # 2.0 * 0.2 < 1.0
    tw, _ = pd_twist(cfg, start, Pose2D(0.0, 0.0, 0.05), align=True, prev_error=None, dt=0.02)
    assert tw[2] == pytest.approx(cfg.kp_yaw * 0.05)  # within yaw_tol
    tw, _ = pd_twist(cfg, start, Pose2D(-0.5, 0.1), align=False, prev_error=None, dt=0.02)
    assert math.hypot(tw[0], tw[1]) == pytest.approx(cfg.kp_lin * 0.1)  # turning: no boost
    tw, _ = pd_twist(cfg, start, Pose2D(-2.0, 0.1), align=False, prev_error=None, dt=0.02)
    assert tw[0] == pytest.approx(cfg.turn_speed)  # far: the creep, not the min_speed boost
    assert tw[1] == pytest.approx(cfg.kp_lin * 0.1)
    tw, _ = pd_twist(cfg, start, Pose2D(0.0, 0.0, 2.0), align=True, prev_error=None, dt=0.02)
    assert tw[0] == pytest.approx(0.0)  # the final alignment turns in place
    off = NavigationConfig(min_speed=0.0, min_yaw_rate=0.0)
    tw, _ = pd_twist(off, start, Pose2D(0.2, 0.0), align=False, prev_error=None, dt=0.02)
    assert tw[0] == pytest.approx(off.kp_lin * 0.2)


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"min_speed": 0.9}, "min_speed"),
        ({"turn_speed": 0.9}, "turn_speed"),
        ({"pos_tol": 0.0}, "pos_tol must be > 0"),
        ({"pass_tol": 0.05}, "pass_tol"),
        ({"kp_lin": -1.0}, "kp_lin"),
    ],
)
def test_config_validation(kw, message):
    with pytest.raises(ValueError, match=message):
        NavigationConfig(**kw)


def test_no_target_is_a_failure():
    out = NavigationSkill(NAVIGATE).run(KinematicBase(Pose2D(0, 0)), SkillRequest())
    assert out.status is Status.FAILURE and "target" in out.reason
