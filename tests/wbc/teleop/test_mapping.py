"""Eq. (1), pinch hysteresis, joystick deadzone, clutch and rate limits on hand-made poses."""

import dataclasses

import numpy as np
import pytest

from envs.math import axis_angle_to_mat, mat_to_quat, quat_to_mat, rotation_angle
from wbc.command import CommandLimits
from wbc.teleop import (
    OperatorFrame,
    RateLimits,
    TeleopConfig,
    ee_from_wrist,
    hysteresis,
    init_state,
    joystick_twist,
    pinch_distance,
    relative_wrist_pose,
    synthetic_landmarks,
    teleop_step,
)

# Rate limits high enough not to interfere where a test checks the mapping itself.
FAST = RateLimits(ee_speed=1e3, ee_angular_speed=1e3, lin_accel=1e3, yaw_accel=1e3)


def pose(R=None, p=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = np.eye(3) if R is None else R
    T[:3, 3] = p
    return T


def frame(
    t, right=None, left=None, right_pinch=0.08, left_pinch=0.08, right_middle=0.10, head=None
):
    right = pose(p=(0.3, -0.2, 1.0)) if right is None else right
    left = pose(p=(0.3, 0.2, 1.0)) if left is None else left
    return OperatorFrame(
        t=t,
        head=pose(p=(0, 0, 1.5)) if head is None else head,
        left_wrist=left,
        right_wrist=right,
        left_landmarks=synthetic_landmarks(left, left_pinch, 0.10),
        # A thumb-middle pinch on a spread hand (tips 12 cm apart) leaves the index tip ~12 cm away.
        right_landmarks=synthetic_landmarks(
            right, 0.12 if right_middle < 0.03 else right_pinch, right_middle
        ),
    )


def test_eq1_rotation_passes_through_translation_scaled():
    R = axis_angle_to_mat([0.3, -0.5, 0.8], 0.7)
    t = np.array([0.1, -0.05, 0.2])
    ref = pose(axis_angle_to_mat([0, 0, 1], 0.4), (0.3, -0.2, 1.0))
    now = pose(R @ ref[:3, :3], ref[:3, 3] + t)
    R_rel, t_rel = relative_wrist_pose(ref, now)
    np.testing.assert_allclose(R_rel, R, atol=1e-12)
    np.testing.assert_allclose(t_rel, t, atol=1e-12)
    pos, quat = ee_from_wrist(R_rel, t_rel, scale=1.7)
    np.testing.assert_allclose(pos, 1.7 * t, atol=1e-12)
    np.testing.assert_allclose(quat_to_mat(quat), R, atol=1e-9)


def test_eq1_heading_frame_rotates_translation():
    # Operator faces +y (head yaw 90 deg): moving the wrist along +y is "forward" (+x).
    ref = pose(p=(0, 0, 1))
    now = pose(p=(0, 0.1, 1))
    _, t = relative_wrist_pose(ref, now, heading=np.pi / 2)
    np.testing.assert_allclose(t, [0.1, 0, 0], atol=1e-12)


def test_teleop_step_composes_eq1_onto_home_pose():
    cfg = TeleopConfig(position_scale=2.0, rate=FAST)
    s = init_state(cfg)
    ref = pose(p=(0.3, -0.2, 1.0))
    s, c0 = teleop_step(s, frame(0.0, right=ref), cfg)
    np.testing.assert_allclose(c0.ee_pos, cfg.ee_home_pos, atol=1e-6)  # engagement: no jump
    R = axis_angle_to_mat([0, 1, 0], 0.5)
    now = pose(R, ref[:3, 3] + [0.05, 0.02, -0.03])
    s, c1 = teleop_step(s, frame(0.02, right=now), cfg)
    np.testing.assert_allclose(
        c1.ee_pos, np.array(cfg.ee_home_pos) + 2.0 * np.array([0.05, 0.02, -0.03]), atol=1e-5
    )
    np.testing.assert_allclose(quat_to_mat(c1.ee_quat), R, atol=1e-5)
    np.testing.assert_allclose(c1.base_twist, 0.0)


@pytest.mark.parametrize("dist,moving", [(0.049, False), (0.051, True)])
def test_joystick_deadzone(dist, moving):
    cfg = TeleopConfig()
    for direction in ([1, 0, 0], [0, -1, 0], [np.sqrt(0.5), np.sqrt(0.5), 0]):
        twist = joystick_twist(dist * np.array(direction), 0.0, cfg)
        assert np.any(twist != 0) == moving, (dist, direction, twist)
    if moving:
        assert joystick_twist(np.array([dist, 0, 0]), 0.0, cfg)[0] > 0


@pytest.mark.parametrize("dist,moving", [(0.049, False), (0.051, True)])
def test_joystick_deadzone_through_teleop_step(dist, moving):
    cfg = TeleopConfig(rate=FAST)
    s = init_state(cfg)
    left0 = pose(p=(0.3, 0.2, 1.0))
    s, _ = teleop_step(s, frame(0.0, left=left0, left_pinch=0.01), cfg)  # pinch: joystick on
    assert s.joystick_on
    s, c = teleop_step(s, frame(0.02, left=pose(p=(0.3 + dist, 0.2, 1.0)), left_pinch=0.01), cfg)
    assert (c.base_twist[0] > 0) == moving and c.base_twist[1] == 0 and c.base_twist[2] == 0
    # Releasing the pinch stops the base even though the wrist is still displaced.
    s, c = teleop_step(s, frame(0.04, left=pose(p=(0.3 + dist, 0.2, 1.0)), left_pinch=0.08), cfg)
    np.testing.assert_allclose(c.base_twist, 0.0)


def test_joystick_clips_to_command_limits_and_yaw():
    cfg = TeleopConfig(limits=CommandLimits(vx=(-0.5, 0.5)))
    tw = joystick_twist(np.array([1.0, -1.0, 0.0]), 1.0, cfg)
    np.testing.assert_allclose(tw, [0.5, -0.4, 1.0])
    assert joystick_twist(np.zeros(3), 0.2, cfg)[2] == 0.0  # inside the yaw deadzone
    assert joystick_twist(np.zeros(3), -0.4, cfg)[2] < 0.0


def test_pinch_hysteresis():
    on, off = 0.025, 0.045
    seq = [0.08, 0.03, 0.024, 0.03, 0.044, 0.046, 0.03, 0.02]
    expected = [False, False, True, True, True, False, False, True]
    state, got = False, []
    for d in seq:
        state = hysteresis(state, d, on, off)
        got.append(state)
    assert got == expected


def test_gripper_follows_right_pinch_with_hysteresis():
    cfg = TeleopConfig(rate=FAST)
    s = init_state(cfg)
    grips = []
    for i, d in enumerate([0.08, 0.03, 0.02, 0.035, 0.04, 0.05, 0.03]):
        s, c = teleop_step(s, frame(0.02 * i, right_pinch=d), cfg)
        grips.append(float(c.gripper))
    assert grips == [0, 0, 1, 1, 1, 0, 0]
    L = synthetic_landmarks(np.eye(4), 0.033, 0.1)
    assert pinch_distance(L) == pytest.approx(0.033)


def test_clutch_reengages_without_jump():
    cfg = TeleopConfig(rate=FAST)
    s = init_state(cfg)
    w0 = pose(p=(0.3, -0.2, 1.0))
    s, _ = teleop_step(s, frame(0.00, right=w0), cfg)
    s, c1 = teleop_step(s, frame(0.02, right=pose(p=(0.4, -0.2, 1.0))), cfg)
    assert c1.ee_pos[0] == pytest.approx(cfg.ee_home_pos[0] + 0.15, abs=1e-5)
    # Thumb-middle pinch toggles the clutch off; the command holds while the hand moves away.
    s, c2 = teleop_step(s, frame(0.04, right=pose(p=(0.4, -0.2, 1.0)), right_middle=0.01), cfg)
    assert not s.engaged
    s, c3 = teleop_step(s, frame(0.06, right=pose(p=(0.1, 0.1, 0.8))), cfg)
    np.testing.assert_allclose(c3.ee_pos, c1.ee_pos, atol=1e-6)
    # Toggle back on far from the old pose: no jump, then motion is relative to the new pose.
    s, c4 = teleop_step(s, frame(0.08, right=pose(p=(0.1, 0.1, 0.8)), right_middle=0.01), cfg)
    assert s.engaged
    np.testing.assert_allclose(c4.ee_pos, c1.ee_pos, atol=1e-6)
    s, c5 = teleop_step(s, frame(0.10, right=pose(p=(0.1, 0.1, 0.9))), cfg)
    np.testing.assert_allclose(c5.ee_pos, np.array(c1.ee_pos) + [0, 0, 0.15], atol=1e-5)


def test_tracking_loss_holds_then_reanchors():
    cfg = TeleopConfig(rate=FAST)
    s = init_state(cfg)
    s, _ = teleop_step(s, frame(0.0), cfg)
    s, c1 = teleop_step(s, frame(0.02, right=pose(p=(0.35, -0.2, 1.0))), cfg)
    lost = dataclasses.replace(frame(0.04, right=pose(p=(0.0, 0.0, 0.5))), right_tracked=False)
    s, c2 = teleop_step(s, lost, cfg)
    np.testing.assert_allclose(c2.ee_pos, c1.ee_pos, atol=1e-6)
    s, c3 = teleop_step(s, frame(0.06, right=pose(p=(0.0, 0.0, 0.5))), cfg)
    np.testing.assert_allclose(c3.ee_pos, c1.ee_pos, atol=1e-6)


def test_rate_limits_bound_each_step():
    cfg = TeleopConfig(
        rate=RateLimits(ee_speed=0.5, ee_angular_speed=1.0, lin_accel=1.0, yaw_accel=2.0)
    )
    s = init_state(cfg)
    s, c0 = teleop_step(s, frame(0.0, left_pinch=0.01), cfg)
    big = pose(axis_angle_to_mat([0, 0, 1], 1.0), (0.6, -0.2, 1.0))
    s, c1 = teleop_step(
        s, frame(0.02, right=big, left=pose(p=(0.6, 0.2, 1.0)), left_pinch=0.01), cfg
    )
    assert np.linalg.norm(np.asarray(c1.ee_pos) - c0.ee_pos) == pytest.approx(0.5 * 0.02, rel=1e-4)
    angle = rotation_angle(quat_to_mat(c0.ee_quat), quat_to_mat(c1.ee_quat))
    assert angle == pytest.approx(1.0 * 0.02, rel=1e-3)
    assert c1.base_twist[0] == pytest.approx(1.0 * 0.02, rel=1e-4)
    # Held long enough, the command converges to the target.
    for i in range(2, 200):
        s, c = teleop_step(
            s, frame(0.02 * i, right=big, left=pose(p=(0.6, 0.2, 1.0)), left_pinch=0.01), cfg
        )
    assert c.base_twist[0] == pytest.approx(0.8)
    np.testing.assert_allclose(quat_to_mat(c.ee_quat), big[:3, :3], atol=1e-4)


def test_time_must_not_go_back():
    cfg = TeleopConfig()
    s, _ = teleop_step(init_state(cfg), frame(1.0), cfg)
    with pytest.raises(ValueError, match="time-ordered"):
        teleop_step(s, frame(0.5), cfg)


def test_config_validation():
    with pytest.raises(ValueError, match="gripper_close_below"):
        TeleopConfig(gripper_close_below=0.05, gripper_open_above=0.04)
    with pytest.raises(ValueError, match="position_scale"):
        TeleopConfig(position_scale=0.0)
    assert TeleopConfig().position_scale > 1.0
    q = mat_to_quat(axis_angle_to_mat([1, 2, 3], 2.5))
    np.testing.assert_allclose(mat_to_quat(quat_to_mat(q)), q, atol=1e-12)
