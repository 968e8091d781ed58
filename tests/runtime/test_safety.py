"""Every safety rule under an injected fault, on hand-made states (no physics)."""

import dataclasses

import numpy as np
import pytest

from runtime import robot_io
from runtime.safety import (
    Mode,
    Operator,
    PolicyOutput,
    SafetyConfig,
    command,
    gate_command,
    initial_state,
    tilt,
    update_mode,
)

N = len(robot_io.POLICY_JOINTS)
KP = (300.0,) * 12 + (400.0,) * 6
KD = (6.0,) * 12 + (40.0,) * 6
DT = 0.02


@pytest.fixture(scope="module")
def cfg():
    return SafetyConfig.for_robot(robot_io.robot_spec(KP, KD, DT))


def rs(stamp, pos=None, vel=None, quat=(1.0, 0, 0, 0)):
    return robot_io.RobotState(
        joint_pos=robot_io.default_pose() if pos is None else np.asarray(pos, float),
        joint_vel=np.zeros(N) if vel is None else np.asarray(vel, float),
        joint_tau=np.zeros(N), gripper_pos=0.04, base_quat=np.asarray(quat, float),
        base_gyro=np.zeros(3), base_acc=np.array([0, 0, 9.81]), foot_contact=np.ones(4, bool),
        stamp=stamp, tick=int(stamp * 500),
    )  # fmt: skip


def policy_out(q=None):
    return PolicyOutput(
        q=robot_io.default_pose() if q is None else np.asarray(q, float),
        kp=np.asarray(KP),
        kd=np.asarray(KD),
        gripper=0.02,
    )


def in_policy(cfg, t0=0.0):
    """Walk PASSIVE -> STAND_UP -> POLICY the legal way; returns (state, time)."""
    st = initial_state(N, t0)
    st = update_mode(cfg, st, rs(t0), t0, Operator(stand_up=True))
    assert st.mode == Mode.STAND_UP
    t = t0 + cfg.stand_up_seconds
    st = update_mode(cfg, st, rs(t), t, Operator(start_policy=True))
    assert st.mode == Mode.POLICY
    st, _ = command(cfg, st, rs(t), t, policy_out())
    return st, t


def test_passive_sends_zero_torque(cfg):
    st, cmd = command(cfg, initial_state(N, 0.0), rs(0.0), 0.0, None)
    assert st.mode == Mode.PASSIVE
    assert not cmd.kp.any() and not cmd.kd.any() and not cmd.tau.any()


def test_stand_up_interpolates_to_default_pose(cfg):
    crouch = robot_io.default_pose() + 0.3 * np.sign(np.arange(N) % 2 - 0.5)
    crouch = np.clip(crouch, cfg.q_min, cfg.q_max)
    st = update_mode(cfg, initial_state(N, 0.0), rs(0.0, crouch), 0.0, Operator(stand_up=True))
    assert st.mode == Mode.STAND_UP
    # Policy refused until the interpolation is complete.
    half = cfg.stand_up_seconds / 2
    assert (
        update_mode(cfg, st, rs(half, crouch), half, Operator(start_policy=True)).mode
        == Mode.STAND_UP
    )
    targets, measured = [], crouch
    for k in range(int(cfg.stand_up_seconds / DT) + 2):
        t = k * DT
        st, cmd = command(cfg, st, rs(t, measured), t, None)
        targets.append(cmd.q)
        measured = cmd.q  # ideal tracking: the torque window follows the measured pose
        assert np.all(cmd.kp == np.asarray(KP))
    steps = np.abs(np.diff(np.array(targets), axis=0))
    assert steps.max() <= cfg.max_target_step + 1e-12
    np.testing.assert_allclose(targets[0], crouch, atol=1e-12)
    np.testing.assert_allclose(targets[-1], robot_io.default_pose(), atol=1e-12)


@pytest.mark.parametrize("mode", ["passive", "stand_up", "policy"])
def test_estop_from_any_state(cfg, mode):
    if mode == "passive":
        st, t = initial_state(N, 0.0), 0.0
    elif mode == "stand_up":
        st, t = update_mode(cfg, initial_state(N, 0.0), rs(0.0), 0.0, Operator(stand_up=True)), 0.0
    else:
        st, t = in_policy(cfg)
    st = update_mode(cfg, st, rs(t), t, Operator(estop=True))
    st, cmd = command(cfg, st, rs(t), t, policy_out() if st.mode == Mode.POLICY else None)
    assert st.mode == Mode.DAMPING and st.reason == "e-stop"
    assert not cmd.kp.any() and np.all(cmd.kd == np.asarray(KD))
    # Operator requests cannot leave DAMPING except through reset -> PASSIVE.
    for op in (Operator(stand_up=True), Operator(start_policy=True)):
        assert update_mode(cfg, st, rs(t), t, op).mode == Mode.DAMPING
    assert update_mode(cfg, st, rs(t), t, Operator(reset=True)).mode == Mode.PASSIVE


def test_reset_refused_while_joints_move(cfg):
    st = update_mode(cfg, initial_state(N, 0.0), rs(0.0), 0.0, Operator(estop=True))
    moving = rs(0.0, vel=np.full(N, 1.0))
    assert update_mode(cfg, st, moving, 0.0, Operator(reset=True)).mode == Mode.DAMPING


def test_stale_state_damps_within_one_control_period(cfg):
    st, t0 = in_policy(cfg)
    frozen = rs(t0)  # the driver stops delivering: every tick sees this same state
    t = t0
    while st.mode == Mode.POLICY:
        t += DT
        st = update_mode(cfg, st, frozen, t, Operator())
        out = policy_out() if st.mode == Mode.POLICY else None
        st, cmd = command(cfg, st, frozen, t, out)
    assert st.mode == Mode.DAMPING and "stale" in st.reason
    assert not cmd.kp.any()
    became_stale = t0 + cfg.max_state_age
    assert became_stale < t <= became_stale + DT


def test_stale_state_blocks_stand_up(cfg):
    st = update_mode(cfg, initial_state(N, 0.0), rs(0.0), 1.0, Operator(stand_up=True))
    assert st.mode == Mode.PASSIVE


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_damps(cfg, bad):
    st, t = in_policy(cfg)
    q = robot_io.default_pose()
    q[3] = bad
    st, cmd = command(cfg, st, rs(t), t, policy_out(q))
    assert st.mode == Mode.DAMPING and "non-finite" in st.reason
    assert np.all(np.isfinite(cmd.q)) and not cmd.kp.any()


def test_non_finite_gain_damps(cfg):
    st, t = in_policy(cfg)
    out = dataclasses.replace(policy_out(), kd=np.full(N, np.nan))
    st, _ = command(cfg, st, rs(t), t, out)
    assert st.mode == Mode.DAMPING


def test_target_jump_is_limited_per_tick(cfg):
    st, t = in_policy(cfg)
    start = st.last_q.copy()
    jump = np.clip(start + 1.0, cfg.q_min, cfg.q_max)
    state = rs(t)
    for k in range(3):
        st, cmd = command(cfg, st, state, t + k * DT, policy_out(jump))
        assert st.mode == Mode.POLICY
        np.testing.assert_array_less(np.abs(cmd.q - start), (k + 1) * cfg.max_target_step + 1e-9)
    assert np.abs(cmd.q - start).max() == pytest.approx(3 * cfg.max_target_step)


def test_target_clamped_to_joint_range(cfg):
    st, t = in_policy(cfg)
    far = np.asarray(cfg.q_max) + 5.0
    state = rs(t, pos=np.asarray(cfg.q_max) - 0.01)
    st = dataclasses.replace(st, last_q=np.asarray(cfg.q_max) - 0.01)
    out = dataclasses.replace(policy_out(far), kp=np.full(N, 1.0))  # soft: torque window wide
    _, cmd = command(cfg, st, state, t, out)
    np.testing.assert_array_less(cmd.q, np.asarray(cfg.q_max) + 1e-12)


def test_torque_window_bounds_the_pd_torque(cfg):
    st, t = in_policy(cfg)
    state = rs(t)
    st = dataclasses.replace(st, last_q=state.joint_pos + 0.05)  # allow a step
    _, cmd = command(cfg, st, state, t, policy_out(state.joint_pos + 0.1))
    pd = cmd.kp * (cmd.q - state.joint_pos) + cmd.kd * (cmd.dq - state.joint_vel) + cmd.tau
    assert np.all(np.abs(pd) <= np.asarray(cfg.tau_max) + 1e-9)
    assert np.any(np.abs(pd) > 0.9 * np.asarray(cfg.tau_max))  # the clamp was active somewhere


def test_velocity_and_feedforward_clamped(cfg):
    st, t = in_policy(cfg)
    out = dataclasses.replace(policy_out(), dq=np.full(N, 1e3), tau=np.full(N, -1e3))
    _, cmd = command(cfg, st, rs(t), t, out)
    np.testing.assert_allclose(cmd.dq, cfg.dq_max)
    np.testing.assert_allclose(cmd.tau, -np.asarray(cfg.tau_max))


def test_measured_overspeed_damps(cfg):
    st, t = in_policy(cfg)
    vel = np.zeros(N)
    vel[14] = 2.0 * cfg.dq_max[14]
    st = update_mode(cfg, st, rs(t, vel=vel), t, Operator())
    assert st.mode == Mode.DAMPING and "speed" in st.reason


@pytest.mark.parametrize("axis", [1, 2])  # roll about x, pitch about y
def test_tilt_damps(cfg, axis):
    st, t = in_policy(cfg)
    angle = cfg.max_tilt + 0.05
    quat = np.zeros(4)
    quat[0], quat[axis] = np.cos(angle / 2), np.sin(angle / 2)
    assert tilt(quat) == pytest.approx(angle)
    st = update_mode(cfg, st, rs(t, quat=quat), t, Operator())
    assert st.mode == Mode.DAMPING and "tilt" in st.reason
    # Just under the limit is fine.
    st2, t2 = in_policy(cfg)
    ok = np.zeros(4)
    ok[0], ok[axis] = np.cos((cfg.max_tilt - 0.05) / 2), np.sin((cfg.max_tilt - 0.05) / 2)
    assert update_mode(cfg, st2, rs(t2, quat=ok), t2, Operator()).mode == Mode.POLICY


def test_non_finite_state_damps(cfg):
    st, t = in_policy(cfg)
    pos = robot_io.default_pose()
    pos[0] = np.nan
    assert update_mode(cfg, st, rs(t, pos=pos), t, Operator()).mode == Mode.DAMPING


def test_stale_high_level_command_zeroes_twist_and_holds_the_rest(cfg):
    fresh = {"twist": np.array([0.5, 0.0, 0.3]), "ee_pose": np.array([0.5, 0.0, 0.4, 1, 0, 0, 0.0])}
    used, stale = gate_command(
        cfg, fresh, stamp=1.0, now=1.0 + cfg.max_command_age / 2, last_fresh=fresh
    )
    assert not stale and used["twist"][0] == 0.5
    newer = {"twist": np.array([1.0, 1.0, 1.0]), "ee_pose": np.zeros(7)}
    used, stale = gate_command(
        cfg, newer, stamp=1.0, now=1.0 + 2 * cfg.max_command_age, last_fresh=fresh
    )
    assert stale
    np.testing.assert_array_equal(used["twist"], np.zeros(3))
    np.testing.assert_array_equal(used["ee_pose"], fresh["ee_pose"])


def test_config_rejects_mismatched_lengths(cfg):
    with pytest.raises(ValueError, match="stand_kp"):
        dataclasses.replace(cfg, stand_kp=(1.0,))


def test_negative_policy_gain_damps(cfg):
    st, t = in_policy(cfg)
    kp = np.asarray(KP).copy()
    kp[5] = -1.0
    st, cmd = command(cfg, st, rs(t), t, dataclasses.replace(policy_out(), kp=kp))
    assert st.mode == Mode.DAMPING and "negative" in st.reason and not cmd.kp.any()
