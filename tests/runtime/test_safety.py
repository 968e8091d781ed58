"""Every safety rule under an injected fault, on hand-made states (no physics)."""

import dataclasses

import numpy as np
import pytest

from runtime import robot_io
from runtime.manifest import SCHEMA_VERSION, ArtifactError, BuildInfo, Manifest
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


@pytest.fixture(scope="module")
def cfg(robot_spec):
    return SafetyConfig.for_robot(robot_spec)


def rs(stamp, pos=None, vel=None, quat=(1.0, 0, 0, 0), base_pos=(0.0, 0.0, 0.46)):
    return robot_io.RobotState(
        joint_pos=robot_io.default_pose() if pos is None else np.asarray(pos, float),
        joint_vel=np.zeros(N) if vel is None else np.asarray(vel, float),
        joint_tau=np.zeros(N), gripper_pos=0.04, base_quat=np.asarray(quat, float),
        base_gyro=np.zeros(3), base_acc=np.array([0, 0, 9.81]), foot_contact=np.ones(4, bool),
        stamp=stamp, tick=int(stamp * 500),
        base_pos=None if base_pos is None else np.asarray(base_pos, float),
    )  # fmt: skip


def policy_out(cfg, q=None):
    """The default pose (or `q`) at the trained gains (`cfg`'s stand-up gains are those)."""
    return PolicyOutput(
        q=robot_io.default_pose() if q is None else np.asarray(q, float),
        kp=np.asarray(cfg.stand_kp),
        kd=np.asarray(cfg.stand_kd),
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
    st, _ = command(cfg, st, rs(t), t, policy_out(cfg))
    return st, t


def test_passive_sends_zero_torque(cfg):
    st, cmd = command(cfg, initial_state(N, 0.0), rs(0.0), 0.0, None)
    assert st.mode == Mode.PASSIVE
    assert not cmd.kp.any() and not cmd.kd.any() and not cmd.tau.any()


def test_stand_up_interpolates_to_default_pose(cfg, gains):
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
    for k in range(int(cfg.stand_up_seconds / cfg.control_dt) + 2):
        t = k * cfg.control_dt
        st, cmd = command(cfg, st, rs(t, measured), t, None)
        targets.append(cmd.q)
        measured = cmd.q  # ideal tracking: the torque window follows the measured pose
        assert np.all(cmd.kp == np.asarray(gains.kp))  # the trained gains
    steps = np.abs(np.diff(np.array(targets), axis=0))
    assert steps.max() <= cfg.max_target_step + 1e-12
    np.testing.assert_allclose(targets[0], crouch, atol=1e-12)
    np.testing.assert_allclose(targets[-1], robot_io.default_pose(), atol=1e-12)


@pytest.mark.parametrize("mode", ["passive", "stand_up", "policy"])
def test_estop_from_any_state(cfg, gains, mode):
    if mode == "passive":
        st, t = initial_state(N, 0.0), 0.0
    elif mode == "stand_up":
        st, t = update_mode(cfg, initial_state(N, 0.0), rs(0.0), 0.0, Operator(stand_up=True)), 0.0
    else:
        st, t = in_policy(cfg)
    st = update_mode(cfg, st, rs(t), t, Operator(estop=True))
    st, cmd = command(cfg, st, rs(t), t, policy_out(cfg) if st.mode == Mode.POLICY else None)
    assert st.mode == Mode.DAMPING and st.reason == "e-stop"
    assert not cmd.kp.any() and np.all(cmd.kd == np.asarray(gains.kd))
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
        t += cfg.control_dt
        st = update_mode(cfg, st, frozen, t, Operator())
        out = policy_out(cfg) if st.mode == Mode.POLICY else None
        st, cmd = command(cfg, st, frozen, t, out)
    assert st.mode == Mode.DAMPING and "stale" in st.reason
    assert not cmd.kp.any()
    became_stale = t0 + cfg.max_state_age
    assert became_stale < t <= became_stale + cfg.control_dt


def test_stale_state_blocks_stand_up(cfg):
    st = update_mode(cfg, initial_state(N, 0.0), rs(0.0), 1.0, Operator(stand_up=True))
    assert st.mode == Mode.PASSIVE


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_damps(cfg, bad):
    st, t = in_policy(cfg)
    q = robot_io.default_pose()
    q[3] = bad
    st, cmd = command(cfg, st, rs(t), t, policy_out(cfg, q))
    assert st.mode == Mode.DAMPING and "non-finite" in st.reason
    assert np.all(np.isfinite(cmd.q)) and not cmd.kp.any()


def test_non_finite_gain_damps(cfg):
    st, t = in_policy(cfg)
    out = dataclasses.replace(policy_out(cfg), kd=np.full(N, np.nan))
    st, _ = command(cfg, st, rs(t), t, out)
    assert st.mode == Mode.DAMPING


def test_target_jump_is_limited_per_tick(cfg):
    st, t = in_policy(cfg)
    start = st.last_q.copy()
    jump = np.clip(start + 1.0, cfg.q_min, cfg.q_max)
    state = rs(t)
    for k in range(3):
        st, cmd = command(cfg, st, state, t + k * cfg.control_dt, policy_out(cfg, jump))
        assert st.mode == Mode.POLICY
        np.testing.assert_array_less(np.abs(cmd.q - start), (k + 1) * cfg.max_target_step + 1e-9)
    assert np.abs(cmd.q - start).max() == pytest.approx(3 * cfg.max_target_step)


def test_target_clamped_to_joint_range(cfg):
    st, t = in_policy(cfg)
    far = np.asarray(cfg.q_max) + 5.0
    state = rs(t, pos=np.asarray(cfg.q_max) - 0.01)
    st = dataclasses.replace(st, last_q=np.asarray(cfg.q_max) - 0.01)
    out = dataclasses.replace(policy_out(cfg, far), kp=np.full(N, 1.0))  # soft: torque window wide
    _, cmd = command(cfg, st, state, t, out)
    np.testing.assert_array_less(cmd.q, np.asarray(cfg.q_max) + 1e-12)


def test_torque_window_bounds_the_pd_torque(cfg):
    st, t = in_policy(cfg)
    state = rs(t)
    st = dataclasses.replace(st, last_q=state.joint_pos + 0.05)  # allow a step
    _, cmd = command(cfg, st, state, t, policy_out(cfg, state.joint_pos + 0.1))
    pd = cmd.kp * (cmd.q - state.joint_pos) + cmd.kd * (cmd.dq - state.joint_vel) + cmd.tau
    assert np.all(np.abs(pd) <= np.asarray(cfg.tau_max) + 1e-9)
    assert np.any(np.abs(pd) > 0.9 * np.asarray(cfg.tau_max))  # the clamp was active somewhere


def test_velocity_and_feedforward_clamped(cfg):
    st, t = in_policy(cfg)
    out = dataclasses.replace(policy_out(cfg), dq=np.full(N, 1e3), tau=np.full(N, -1e3))
    _, cmd = command(cfg, st, rs(t), t, out)
    np.testing.assert_allclose(cmd.dq, cfg.dq_max)
    np.testing.assert_allclose(cmd.tau, -np.asarray(cfg.tau_max))


def test_measured_overspeed_damps(cfg):
    st, t = in_policy(cfg)
    vel = np.zeros(N)
    vel[14] = 2.0 * cfg.dq_max[14]  # over overspeed_hard: at once
    st = update_mode(cfg, st, rs(t, vel=vel), t, Operator())
    assert st.mode == Mode.DAMPING and "speed" in st.reason


def test_sustained_overspeed_damps_and_a_one_sample_spike_does_not(cfg):
    """Over `overspeed` x the limit: a touchdown spike (one sample) is let through, a joint that
    stays fast damps on the `overspeed_ticks`-th sample, and a slow sample resets the count."""
    assert cfg.overspeed_ticks == 2 and cfg.overspeed < 1.5 < cfg.overspeed_hard
    st, t = in_policy(cfg)
    fast, slow = np.zeros(N), np.zeros(N)
    fast[5] = -1.5 * cfg.dq_max[5]
    for vel in (fast, slow, fast, slow):  # isolated spikes
        t += cfg.control_dt
        st = update_mode(cfg, st, rs(t, vel=vel), t, Operator())
        assert st.mode == Mode.POLICY
    for i in range(cfg.overspeed_ticks):
        t += cfg.control_dt
        st = update_mode(cfg, st, rs(t, vel=fast), t, Operator())
        assert st.mode == (Mode.DAMPING if i == cfg.overspeed_ticks - 1 else Mode.POLICY)
    assert "joint 5 over speed" in st.reason and "2 sample(s)" in st.reason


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
    kp = np.asarray(cfg.stand_kp).copy()
    kp[5] = -1.0
    st, cmd = command(cfg, st, rs(t), t, dataclasses.replace(policy_out(cfg), kp=kp))
    assert st.mode == Mode.DAMPING and "negative" in st.reason and not cmd.kp.any()


def _manifest(robot_spec, safety):
    build = BuildInfo("0" * 40, "0" * 64, "0", "0", ("0", "1"), 0, 0, ("cpu",))
    return Manifest(SCHEMA_VERSION, "wbc", "t", "step", build, {}, {}, robot_spec, safety)


@pytest.fixture(scope="module")
def tight(robot_spec):
    """A manifest safety section tighter than the runtime's defaults everywhere: half the speed
    and torque limits, 0.03 rad per tick, a 0.5 rad tilt stop, a 0.3 m fall height."""
    own = robot_io.safety_spec(0.03, 0.5, 0.3)
    half = lambda v: tuple(0.5 * x for x in v)  # noqa: E731
    spec = dataclasses.replace(own, dq_max=half(own.dq_max), tau_max=half(own.tau_max))
    return SafetyConfig.from_manifest(_manifest(robot_spec, spec), "art/manifest.json")


def test_manifest_limits_replace_the_defaults(tight, robot_spec):
    own = robot_io.safety_spec(0.03, 0.5, 0.3)
    np.testing.assert_allclose(tight.dq_max, 0.5 * np.asarray(own.dq_max))
    np.testing.assert_allclose(tight.q_max, own.q_max)
    assert (tight.max_target_step, tight.max_tilt, tight.min_base_height) == (0.03, 0.5, 0.3)
    np.testing.assert_allclose(tight.stand_kp, robot_spec.kp)  # gains still from the robot


def test_per_joint_target_steps_clip_the_legs_and_the_arm_apart(robot_spec):
    """A manifest may give each joint its own step (the gait's legs move far more per tick than
    the arm may): a jump is clipped per joint, in the runtime's order; a single-number override
    tightens every joint, and one above any joint's step is refused."""
    legs = len(robot_io.B1_JOINTS)
    steps = tuple([0.2] * legs + [0.04] * (N - legs))  # POLICY_JOINTS: legs, then the arm
    spec = robot_io.safety_spec(steps, 1.0, 0.2)
    assert spec.max_target_step == steps
    cfg = SafetyConfig.from_manifest(_manifest(robot_spec, spec), "art/manifest.json")
    st, t = in_policy(cfg)
    start = st.last_q.copy()
    _, cmd = command(cfg, st, rs(t), t, policy_out(cfg, np.clip(start + 1.0, -3, 3)))
    moved = np.abs(cmd.q - start)
    np.testing.assert_allclose(moved[:legs], 0.2, atol=1e-9)
    np.testing.assert_allclose(moved[legs:], 0.04, atol=1e-9)
    tighter = SafetyConfig.from_manifest(_manifest(robot_spec, spec), max_target_step=0.03)
    assert tighter.max_target_step == 0.03
    with pytest.raises(ValueError, match="max_target_step=0.1 loosens"):
        SafetyConfig.from_manifest(_manifest(robot_spec, spec), max_target_step=0.1)
    with pytest.raises(ValueError, match="max_target_step needs 1 or"):
        dataclasses.replace(cfg, max_target_step=(0.1, 0.1))


def test_target_jump_clipped_at_the_manifest_step(tight):
    st, t = in_policy(tight)
    start = st.last_q.copy()
    _, cmd = command(tight, st, rs(t), t, policy_out(tight, np.clip(start + 1.0, -3, 3)))
    assert np.abs(cmd.q - start).max() == pytest.approx(0.03)  # not the default 0.1


def test_speed_and_torque_clipped_at_the_manifest_limits(tight):
    st, t = in_policy(tight)
    out = dataclasses.replace(policy_out(tight), dq=np.full(N, 1e3), tau=np.full(N, 1e3))
    _, cmd = command(tight, st, rs(t), t, out)
    np.testing.assert_allclose(cmd.dq, tight.dq_max)
    np.testing.assert_allclose(cmd.tau, tight.tau_max)
    state = rs(t)
    st = dataclasses.replace(st, last_q=state.joint_pos + 0.03)
    _, cmd = command(tight, st, state, t, policy_out(tight, state.joint_pos + 0.03))
    pd = cmd.kp * (cmd.q - state.joint_pos) + cmd.kd * (cmd.dq - state.joint_vel) + cmd.tau
    assert np.all(np.abs(pd) <= np.asarray(tight.tau_max) + 1e-9)


def test_measured_speed_over_the_manifest_limit_damps(tight):
    st, t = in_policy(tight)
    vel = np.zeros(N)
    vel[13] = 1.3 * tight.dq_max[13]  # under the robot's own limit x overspeed, over the manifest's
    assert abs(vel[13]) < tight.overspeed * robot_io.joint_limits().dq_max[13]
    for _ in range(tight.overspeed_ticks):  # sustained
        st = update_mode(tight, st, rs(t, vel=vel), t, Operator())
    assert st.mode == Mode.DAMPING and "speed" in st.reason


def test_tilt_over_the_manifest_limit_damps(tight):
    st, t = in_policy(tight)
    angle = 0.6  # under the default 1.0 rad, over the manifest's 0.5
    quat = np.array([np.cos(angle / 2), np.sin(angle / 2), 0.0, 0.0])
    st = update_mode(tight, st, rs(t, quat=quat), t, Operator())
    assert st.mode == Mode.DAMPING and "tilt" in st.reason


@pytest.mark.parametrize("z", [0.25, np.nan])
def test_fall_below_the_manifest_height_damps_under_the_policy(tight, z):
    st, t = in_policy(tight)
    low = rs(t, base_pos=(0.0, 0.0, z))
    st2 = update_mode(tight, st, low, t, Operator())
    assert st2.mode == Mode.DAMPING and "trunk height" in st2.reason
    _, cmd = command(tight, st2, low, t, None)
    assert not cmd.kp.any()
    assert update_mode(tight, st, rs(t, base_pos=(0.0, 0.0, 0.35)), t, Operator()).mode == (
        Mode.POLICY
    )


def test_low_trunk_may_stand_up(tight):
    """A robot lying lower than the fall height can still stand up: the rule is the policy's."""
    lying = rs(0.0, base_pos=(0.0, 0.0, 0.12))
    st = update_mode(tight, initial_state(N, 0.0), lying, 0.0, Operator(stand_up=True))
    assert st.mode == Mode.STAND_UP
    assert update_mode(tight, st, rs(0.5, base_pos=(0, 0, 0.12)), 0.5, Operator()).mode == (
        Mode.STAND_UP
    )


def test_height_rule_without_an_estimate_damps(tight):
    st, t = in_policy(tight)
    st = update_mode(tight, st, rs(t, base_pos=None), t, Operator())
    assert st.mode == Mode.DAMPING and "base_pos" in st.reason


def test_overrides_may_tighten_never_loosen(robot_spec):
    m = _manifest(robot_spec, robot_io.safety_spec(0.04, 1.0, 0.2))
    cfg = SafetyConfig.from_manifest(m, stand_up_seconds=0.5, max_target_step=0.02)
    assert cfg.max_target_step == 0.02 and cfg.stand_up_seconds == 0.5
    for loose in ({"max_target_step": 0.1}, {"max_tilt": 1.2}, {"min_base_height": None},
                  {"min_base_height": 0.1}, {"q_min": tuple(np.asarray(cfg.q_min) - 0.1)},
                  {"dq_max": tuple(2 * np.asarray(cfg.dq_max))}):  # fmt: skip
        with pytest.raises(ValueError, match=f"{next(iter(loose))}.*loosens"):
            SafetyConfig.from_manifest(m, "art/manifest.json", **loose)


def test_no_safety_section_is_named(robot_spec):
    with pytest.raises(ArtifactError, match="art/manifest.json: safety: missing"):
        SafetyConfig.from_manifest(_manifest(robot_spec, None), "art/manifest.json")
