"""The whole-body env contract: pure reset/step, vmapped, declared shapes, no NaNs, modes."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import math as rot
from envs import randomize, robot
from wbc.task.actions import joint_targets
from wbc.task.config import (
    CommandConfig,
    RandomizationConfig,
    RewardScales,
    TaskConfig,
    reward_term_names,
)
from wbc.task.env import WholeBodyEnv, make_randomization_fn
from wbc.task.kinematics import kinematics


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
    pure_cfg = dataclasses.replace(env.cfg, arm_prior="none")
    # Jitted: MJX run op by op is slow (this test took minutes eagerly on a 2-core CPU).
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    kin = jax.jit(kinematics, static_argnums=(0, 1))(env.spec, env.cfg.command, state.data)
    arm_ik = state.info.arm_ik
    zero, one = jnp.zeros(18), jnp.zeros(18).at[12:].set(1.0)
    targets = jax.jit(env.joint_targets)
    pure_targets = jax.jit(functools.partial(joint_targets, env.spec, pure_cfg))
    t_pure, _ = pure_targets(env.mjx_model, state.data, kin, state.info.command, arm_ik, zero)
    np.testing.assert_allclose(np.asarray(t_pure[12:]), robot.DEFAULT_ARM_POS, atol=1e-6)
    t0, ik0 = targets(env.mjx_model, state.data, kin, state.info.command, arm_ik, zero)
    t1, ik1 = targets(env.mjx_model, state.data, kin, state.info.command, arm_ik, one)
    np.testing.assert_allclose(np.asarray(ik0), np.asarray(ik1))  # residual never winds up the IK
    np.testing.assert_allclose(np.asarray(t0[12:]), np.asarray(ik0), atol=1e-6)
    lo, hi = env.spec.joint_lo[12:], env.spec.joint_hi[12:]
    expected = jnp.clip(ik0 + env.cfg.arm_residual_scale, lo, hi)
    np.testing.assert_allclose(np.asarray(t1[12:]), np.asarray(expected), atol=1e-6)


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
        kin = jax.vmap(lambda d: kinematics(env.spec, env.cfg.command, d))(s.data)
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
