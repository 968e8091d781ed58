"""The whole-body env contract: pure reset/step, vmapped, declared shapes, no NaNs, modes, errors."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import math as rot
from envs import randomize
from wbc.command import CommandLimits
from wbc.task import (
    CommandConfig,
    EETrajectory,
    RandomizationConfig,
    RewardScales,
    TaskConfig,
    WholeBodyEnv,
    make_randomization_fn,
    reward_term_names,
)


@pytest.fixture(scope="module")
def env():
    return WholeBodyEnv(TaskConfig())


@pytest.fixture(scope="module")
def options_env():
    """The training options on: every low goal top-down, half the trajectories closed, half with
    a hand force of up to 20 N."""
    return WholeBodyEnv(
        TaskConfig(
            command=CommandConfig(top_down_prob=1.0, gripper_close_prob=0.5),
            randomization=RandomizationConfig(ee_force_max=20.0, ee_force_prob=0.5),
        )
    )


def test_vmapped_random_rollout_matches_spec_and_stays_finite(options_env):
    # With the sampling options on, so their reset/step code runs here too.
    env = options_env
    hand = env.idx.link06_body
    n, steps = 4, 200
    rand_fn = make_randomization_fn(env)
    models, axes = rand_fn(jax.random.PRNGKey(0), n)
    reset = jax.vmap(env.reset_with_model, in_axes=(axes, 0))
    step = jax.vmap(env.step_with_model, in_axes=(axes, 0, 0))

    @jax.jit
    def rollout(key):
        k0, k1 = jax.random.split(key)
        state = reset(models, jax.random.split(k0, n))

        def body(s, k):
            a = jax.random.uniform(k, (n, env.action_size), minval=-1.0, maxval=1.0)
            s = step(models, s, a)
            out = (s.reward, s.done, s.obs.actor, s.metrics["track/ee_pos_err"])
            hand_force = (s.info.ee_force, s.data.xfrc_applied[:, hand, :3])
            return s, (*out, s.info.command.gripper, hand_force)

        return jax.lax.scan(body, state, jax.random.split(k1, steps))

    state, (reward, done, actor, ee_err, gripper, hand_force) = rollout(jax.random.PRNGKey(1))
    spec = env.observation_spec
    assert state.obs.actor.shape == (n, spec.actor)
    assert state.obs.critic.shape == (n, spec.critic)
    assert actor.shape == (steps, n, spec.actor)
    for leaf in jax.tree_util.tree_leaves((state.obs, reward, done, ee_err)):
        assert np.all(np.isfinite(np.asarray(leaf)))
    assert set(f"reward/{k}" for k in reward_term_names()) <= set(state.metrics)
    # Full-scale random actions at 50 Hz knock robots over within 4 s: terminations do fire, and
    # the auto-reset keeps the batch finite afterwards (checked above).
    assert float(done.sum()) > 0
    # gripper_close_prob 0.5: open and closed trajectories both occur.
    assert set(np.unique(np.asarray(gripper))) == {0.0, 1.0}
    # ee_force: drawn per trajectory (zero or up to 20 N) and applied to the hand in the next step.
    force, applied = (np.asarray(x) for x in hand_force)
    norm = np.linalg.norm(force, axis=-1)
    assert norm.max() <= 20.0 + 1e-4 and (norm == 0).any() and (norm > 1.0).any()
    live = np.asarray(done[:-1]) == 0  # a terminated env's data is sanitised to zeros
    np.testing.assert_allclose(applied[1:][live], force[:-1][live], atol=1e-5)


@pytest.mark.parametrize("mode", ["arm_only", "whole_body"])
def test_ik_arm_reaches_a_reachable_target(mode):
    """arm_only, and whole_body's IK prior with zero policy actions, track a reachable goal."""
    cfg = TaskConfig(
        mode=mode,
        randomization=RandomizationConfig(enabled=False),
        obs_noise=0.0,
        command=CommandConfig(
            ee_radius=(0.7, 0.7),
            ee_pitch=(0.0, 0.0),
            ee_yaw=(0.3, 0.3),
            ee_ori_delta=0.0,
            ee_traj_seconds=(1.0, 1.0),
            ee_hold_seconds=(5.0, 5.0),
        ),
    )
    env = WholeBodyEnv(cfg)
    assert env.action_size == {"arm_only": 0, "whole_body": 18}[mode]

    @jax.jit
    def run(key):
        s = env.reset(key)

        def body(s, _):
            s = env.step(s, jnp.zeros(env.action_size))
            return s, s.metrics["track/ee_pos_err"]

        return jax.lax.scan(body, s, None, length=100)

    state, err = run(jax.random.PRNGKey(0))
    traj = state.info.ee_traj
    # The goal is far from where the EE started, the command has reached the goal (1 s ramp, 2 s run)
    # and DLS IK put the EE on it.
    assert float(jnp.linalg.norm(traj.goal_pos - traj.start_pos)) > 0.05
    np.testing.assert_allclose(
        np.asarray(state.info.command.ee_pos), np.asarray(traj.goal_pos), atol=1e-5
    )
    assert float(err[-1]) < 0.01
    assert float(err.max()) < 0.1  # lag while the goal ramps over 1 s
    if mode == "arm_only":  # the base stands still in arm_only mode
        np.testing.assert_allclose(np.asarray(state.info.command.base_twist), 0.0)


def test_whole_body_arm_prior_none_is_pure_rl_and_residual_is_bounded(env):
    """Without the IK prior, zero actions hold the default arm; with it, a residual of one unit
    moves each arm target by exactly `arm_residual_scale` from the IK state."""
    from envs import robot

    pure = WholeBodyEnv(TaskConfig(arm_prior="none"))
    # Jitted: MJX run op by op is slow (this test took 148 s eagerly on the 2-core CPU).
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    kin = jax.jit(env._kinematics)(env.mjx_model, state.data)
    arm_ik = state.info.arm_ik
    zero, one = jnp.zeros(18), jnp.zeros(18).at[12:].set(1.0)
    targets, pure_targets = jax.jit(env.joint_targets), jax.jit(pure.joint_targets)
    t_pure, _ = pure_targets(pure.mjx_model, state.data, kin, state.info.command, arm_ik, zero)
    np.testing.assert_allclose(np.asarray(t_pure[12:]), robot.DEFAULT_ARM_POS, atol=1e-6)
    t0, ik0 = targets(env.mjx_model, state.data, kin, state.info.command, arm_ik, zero)
    t1, ik1 = targets(env.mjx_model, state.data, kin, state.info.command, arm_ik, one)
    np.testing.assert_allclose(np.asarray(ik0), np.asarray(ik1))  # residual never winds up the IK
    np.testing.assert_allclose(np.asarray(t0[12:]), np.asarray(ik0), atol=1e-6)
    lo, hi = env._joint_lo[12:], env._joint_hi[12:]
    expected = jnp.clip(ik0 + env.cfg.arm_residual_scale, lo, hi)
    np.testing.assert_allclose(np.asarray(t1[12:]), np.asarray(expected), atol=1e-6)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: TaskConfig(mode="legs_only"), "mode"),
        (lambda: TaskConfig(ctrl_dt=0.013, sim_dt=0.005), "multiple"),
        (lambda: TaskConfig(obs_history=0), "obs_history"),
        (lambda: TaskConfig(arm_prior="learned"), "arm_prior"),
        (lambda: TaskConfig(arm_residual_scale=-0.1), "arm_residual_scale"),
        (lambda: CommandConfig(ee_radius=(0.9, 0.3)), "ee_radius"),
        (lambda: CommandConfig(zero_twist_prob=1.5), "zero_twist_prob"),
        (lambda: CommandConfig(top_down_prob=-0.1), "top_down_prob"),
        (lambda: CommandConfig(gripper_close_prob=2.0), "gripper_close_prob"),
        (lambda: RandomizationConfig(ee_force_max=-1.0), "ee_force_max"),
        (lambda: RandomizationConfig(ee_force_prob=1.5), "ee_force_prob"),
        (lambda: CommandLimits(vx=(0.2, 0.8)), "contain 0"),
    ],
)
def test_invalid_configs_raise_clear_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_top_down_goals_point_the_gripper_down_and_default_sampling_is_unchanged(env, options_env):
    from envs.math import quat_to_mat

    keys = jax.random.split(jax.random.PRNGKey(3), 256)
    pos, quat = jax.vmap(env.sample_ee_goal)(keys)
    # top_down_prob 0 (the default): exactly the pointing pose with the goal key's 4th split.
    k_o = jax.vmap(lambda k: jax.random.split(k, 4)[3])(keys)
    np.testing.assert_array_equal(quat, jax.vmap(env.pointing_quat)(pos, k_o))

    cmd = options_env.cfg.command
    pos, quat = jax.vmap(options_env.sample_ee_goal)(keys)
    approach = np.asarray(jax.vmap(quat_to_mat)(quat))[:, :, 0]  # EE x: the approach axis
    low = np.asarray(pos[:, 2]) < cmd.top_down_max_z
    assert 20 < low.sum() < len(low)
    down_angle = np.arccos(np.clip(-approach[:, 2], -1, 1))  # 0 = straight down
    max_tilt = np.pi / 2 - cmd.top_down_pitch[0] + 1e-3  # roll turns about the approach axis
    assert np.all(down_angle[low] <= max_tilt)
    np.testing.assert_array_equal(  # goals above top_down_max_z keep the pointing pose
        quat[~low], jax.vmap(env.pointing_quat)(pos[~low], k_o[~low])
    )


def test_gripper_commands_follow_gripper_close_prob(env, options_env):
    keys = jax.random.split(jax.random.PRNGKey(5), 512)
    assert not np.any(jax.vmap(env._sample_gripper)(keys))  # default 0: always open, as before
    closed = np.asarray(jax.vmap(options_env._sample_gripper)(keys))
    assert set(np.unique(closed)) == {0.0, 1.0} and 0.4 < closed.mean() < 0.6
    # Reset and step put it into the command: checked in the vmapped rollout test.


def test_creep_twists_are_slow_and_default_sampling_is_unchanged(env):
    keys = jax.random.split(jax.random.PRNGKey(7), 512)
    twists = np.asarray(jax.vmap(env._sample_twist)(keys))
    # creep_twist_prob 0 (the default): the uniform draw of the key's first split, or zero.
    lim = env.cfg.command.limits
    lo = jnp.array([lim.vx[0], lim.vy[0], lim.yaw_rate[0]])
    hi = jnp.array([lim.vx[1], lim.vy[1], lim.yaw_rate[1]])
    draw = jax.vmap(
        lambda k: jax.random.uniform(jax.random.split(k)[0], (3,), minval=lo, maxval=hi)
    )
    uniform = np.asarray(draw(keys))
    moving = np.linalg.norm(twists, axis=1) > 0
    assert 0.6 < moving.mean() < 0.9  # zero_twist_prob 0.25
    np.testing.assert_array_equal(twists[moving], uniform[moving])

    cmd = dataclasses.replace(env.cfg.command, creep_twist_prob=0.5)
    creeper = WholeBodyEnv(dataclasses.replace(env.cfg, command=cmd))
    slow = np.asarray(jax.vmap(creeper._sample_twist)(keys))
    norm = np.linalg.norm(slow, axis=1)
    np.testing.assert_array_equal(norm > 0, moving)  # the zero-twist draws are the same
    changed = moving & np.any(slow != uniform, axis=1)
    assert 0.4 < changed.sum() / moving.sum() < 0.6
    assert np.all(
        (norm[changed] >= cmd.creep_speed[0] - 1e-6) & (norm[changed] <= cmd.creep_speed[1] + 1e-6)
    )
    # A creep twist keeps the direction of the uniform draw it replaces.
    u = uniform[changed]
    np.testing.assert_allclose(
        slow[changed] / norm[changed, None], u / np.linalg.norm(u, axis=1, keepdims=True), atol=1e-5
    )


def _random_action_rollout(env, key, *, n: int, steps: int, scale: float, record):
    """`n` envs from reset, `steps` vmapped steps of uniform actions in [-scale, scale];
    `record(state_before, state_after)` per step, stacked (steps, n, ...) as numpy arrays."""

    @jax.jit
    def rollout(key):
        k0, k1 = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(k0, n))

        def body(s, k):
            a = jax.random.uniform(k, (n, env.action_size), minval=-scale, maxval=scale)
            s2 = jax.vmap(env.step)(s, a)
            return s2, record(s, s2)

        return jax.lax.scan(body, state, jax.random.split(k1, steps))[1]

    return tuple(np.asarray(x) for x in rollout(key))


def test_ee_still_charges_the_hand_speed_in_the_world_during_held_goals_only():
    """The term is |EE displacement / ctrl_dt|^2 over the step, gated on a held goal (its
    trajectory done) and a zero twist; here half the twists are zero and goals hold 1-2 s."""
    cfg = TaskConfig(
        randomization=RandomizationConfig(enabled=False),
        command=CommandConfig(
            zero_twist_prob=0.5, ee_traj_seconds=(0.4, 0.4), ee_hold_seconds=(1.0, 2.0)
        ),
    )
    env = WholeBodyEnv(cfg)
    site = env.idx.ee_site

    def record(s, s2):
        held = s.info.ee_traj.t >= s.info.ee_traj.duration
        still = jnp.linalg.norm(s.info.command.base_twist, axis=-1) <= 0.1
        moved = s2.data.site_xpos[:, site] - s.data.site_xpos[:, site]
        return s2.metrics["reward/ee_still"], held & still, moved, s2.done

    term, gate, moved, done = _random_action_rollout(
        env, jax.random.PRNGKey(3), n=4, steps=120, scale=0.3, record=record
    )
    live = done == 0  # a reset step compares against the new episode's pose
    expected = np.sum(np.square(moved / cfg.ctrl_dt), axis=-1) * gate
    np.testing.assert_allclose(term[live], expected[live], rtol=1e-4, atol=1e-6)
    assert gate.any() and (~gate).any()  # both cases occurred
    assert (term[live & gate] > 0).any() and not term[~gate].any()
    assert RewardScales().ee_still == 0.0  # off by default: earlier training runs unchanged


def test_world_fixed_goals_stay_put_in_the_world_while_the_trunk_moves():
    """world_goal_prob 0.5 with zero twists: a world-fixed goal, re-expressed in the moving command
    frame every step, is one world pose through its hold; a frame-fixed one (the default) rides
    with the trunk."""
    n, steps = 8, 40
    cfg = TaskConfig(
        randomization=RandomizationConfig(enabled=False),
        command=CommandConfig(
            zero_twist_prob=1.0,
            world_goal_prob=0.5,
            ee_traj_seconds=(0.2, 0.2),
            ee_hold_seconds=(5.0, 5.0),
        ),
    )
    env = WholeBodyEnv(cfg)

    def record(_, s):
        kin = jax.vmap(lambda d: env._kinematics(env.mjx_model, d))(s.data)
        cmd = s.info.command
        world = kin.frame_origin + jnp.einsum("nij,nj->ni", kin.frame_rot, cmd.ee_pos)
        world_rot = kin.frame_rot @ jax.vmap(rot.quat_to_mat)(cmd.ee_quat)
        held = s.info.ee_traj.t >= s.info.ee_traj.duration
        return world, world_rot, kin.frame_origin, held, s.info.ee_traj.world, s.done

    world, world_rot, origin, held, flag, done = _random_action_rollout(
        env, jax.random.PRNGKey(5), n=n, steps=steps, scale=1.0, record=record
    )
    late = slice(steps // 2, None)  # every goal is held by then (0.2 s ramp)
    assert not done.any() and held[late].all()
    fixed = flag[0]
    assert (flag == fixed).all() and fixed.any() and (~fixed).any()
    moved = np.linalg.norm(origin[-1] - origin[steps // 2], axis=-1)
    assert moved.min() > 0.01  # random actions shuffle every trunk
    w, r = world[late][:, fixed], world_rot[late][:, fixed]
    np.testing.assert_allclose(w, np.broadcast_to(w[-1], w.shape), atol=1e-5)
    np.testing.assert_allclose(r, np.broadcast_to(r[-1], r.shape), atol=1e-5)
    drift = np.linalg.norm(world[-1] - world[steps // 2], axis=-1)
    assert drift[~fixed].min() > 0.005  # the frame-fixed goals moved with their trunks


def test_a_world_fixed_goal_rebased_on_a_walk_command_does_not_jump():
    """`EETrajectory.rebased`: the same command in the frame it is rebased on, frame-fixed after."""
    q = rot.rpy_to_quat(jnp.array([0.1, 1.2, -0.4]))
    traj = EETrajectory(
        start_pos=jnp.array([0.4, 0.1, -0.2]),
        start_quat=q,
        goal_pos=jnp.array([0.6, -0.2, -0.4]),
        goal_quat=rot.rpy_to_quat(jnp.array([0.0, 1.5, 0.3])),
        duration=jnp.asarray(1.0),
        hold=jnp.asarray(1.0),
        t=jnp.asarray(0.4),
        anchor_origin=jnp.array([1.0, 2.0, 0.55]),
        anchor_yaw=jnp.asarray(0.7),
        world=jnp.asarray(True),
    )
    origin, yaw = jnp.array([1.1, 1.9, 0.55]), jnp.asarray(0.5)
    before = traj.in_frame(origin, yaw)
    moved = traj.rebased(origin, yaw)
    assert not bool(moved.world)
    for a, b in zip(before, moved.in_frame(origin, yaw), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-6)
    # Later (and anywhere) the rebased path is its own frame-fixed interpolation.
    later = moved.replace(t=jnp.asarray(0.9))
    for a, b in zip(later.in_frame(jnp.zeros(3), jnp.asarray(2.0)), later.current(), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-6)
    # The path it was on, seen in the world, is the same one after the rebase.
    world = traj.replace(t=jnp.asarray(0.9)).in_frame(origin, yaw)
    for a, b in zip(world, later.current(), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-5)


def test_unknown_reward_term_is_a_type_error():
    with pytest.raises(TypeError):
        RewardScales(tracking_velocity=1.0)  # type: ignore[call-arg]


def test_randomization_stays_within_ranges(env):
    r = RandomizationConfig()
    fn = make_randomization_fn(env)
    models, axes = fn(jax.random.PRNGKey(3), 256)
    targets = randomize.targets_from_index(env.idx)
    got = randomize.ranges_within(models, env.mjx_model, r, targets)
    lo, hi = r.added_base_mass
    assert lo - 1e-4 <= got["added_mass"][0] < got["added_mass"][1] <= hi + 1e-4
    assert r.friction[0] <= got["friction"][0] < got["friction"][1] <= r.friction[1]
    kp_lo = r.motor_strength[0] * r.kp_factor[0]
    kp_hi = r.motor_strength[1] * r.kp_factor[1]
    assert kp_lo - 1e-5 <= got["kp_scale"][0] < got["kp_scale"][1] <= kp_hi + 1e-5
    # Something actually changed, and unrandomised fields are shared (no batch axis).
    assert got["added_mass"][1] - got["added_mass"][0] > 1.0
    assert models.geom_size.shape == env.mjx_model.geom_size.shape
    com = np.asarray(
        models.body_ipos[:, targets.trunk_body] - env.mjx_model.body_ipos[targets.trunk_body]
    )
    assert np.abs(com).max() <= r.base_com_shift + 1e-6


def test_smoke_config_is_short():
    cfg = TaskConfig().smoke()
    assert cfg.episode_length == 100
    assert dataclasses.replace(cfg, mode="decoupled").mode == "decoupled"


def test_thigh_clearance_check_agrees_with_mujoco_self_contacts(env):
    """The kinematic trunk-thigh check (training model: no self-contacts) flags the poses where
    C MuJoCo's full model has trunk-thigh contacts, and only those legs."""
    import mujoco
    from mujoco import mjx

    from envs import robot

    full = robot.load_model("full")
    full_data = mujoco.MjData(full)
    idx = env.idx
    fk = jax.jit(mjx.kinematics)
    for hip in (0.0, 0.4, 0.5, 0.6):
        q = np.array(robot.DEFAULT_LEG_POS)
        q[0], q[3] = -hip, hip  # FR and FL abducted, rear legs at the default
        qpos = robot.default_qpos(env.mj_model)
        qpos[idx.leg_qpos] = q
        qpos[idx.root_qpos + 2] = 1.0  # in the air: only self-contacts
        full_data.qpos[:] = qpos
        mujoco.mj_forward(full, full_data)
        touching = set()
        for c in full_data.contact[: full_data.ncon]:
            names = {full.geom(c.geom1).name, full.geom(c.geom2).name}
            if "trunk_collision" in names:
                touching |= {leg for leg in robot.LEGS if f"{leg}_thigh_collision" in names}
        d = fk(env._mjx_model, mjx.make_data(env._mjx_model).replace(qpos=jnp.asarray(qpos)))
        flagged = {
            leg
            for leg, pen in zip(
                robot.LEGS,
                np.asarray(env._kinematics(env._mjx_model, d).thigh_penetration),
                strict=True,
            )
            if pen > 0
        }
        assert flagged == touching, (hip, flagged, touching)
        assert touching == (set() if hip < 0.45 else {"FR", "FL"})


def test_arm_residual_gain_scales_the_residual_and_names_bad_values():
    cfg = TaskConfig()
    assert cfg.with_arm_residual_gain(1.0) is cfg
    assert cfg.with_arm_residual_gain(0.5).arm_residual_scale == pytest.approx(
        0.5 * cfg.arm_residual_scale
    )
    assert cfg.with_arm_residual_gain(0.0).arm_residual_scale == 0.0
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="arm_residual_gain must be >= 0"):
            cfg.with_arm_residual_gain(bad)
    pure_rl = dataclasses.replace(cfg, arm_prior="none")
    assert pure_rl.with_arm_residual_gain(1.0) is pure_rl
    with pytest.raises(ValueError, match="needs an IK arm prior"):
        pure_rl.with_arm_residual_gain(0.0)
