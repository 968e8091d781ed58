"""wbc.task.commands: EE goal, gripper and twist sampling (pure, no env), and the rebase of a
world-fixed EE trajectory."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from envs import math as rot
from wbc.task.commands import (
    EETrajectory,
    pointing_quat,
    sample_ee_goal,
    sample_gripper,
    sample_twist,
)
from wbc.task.config import CommandConfig

DEFAULT = CommandConfig()
# The training options on: every low goal top-down, half the trajectories closed.
OPTIONS = CommandConfig(top_down_prob=1.0, gripper_close_prob=0.5)


def test_top_down_goals_point_the_gripper_down_and_default_sampling_is_unchanged():
    from envs.math import quat_to_mat

    keys = jax.random.split(jax.random.PRNGKey(3), 256)
    pos, quat = jax.vmap(lambda k: sample_ee_goal(DEFAULT, k))(keys)
    # top_down_prob 0 (the default): exactly the pointing pose with the goal key's 4th split.
    k_o = jax.vmap(lambda k: jax.random.split(k, 4)[3])(keys)
    pointing = jax.vmap(lambda p, k: pointing_quat(DEFAULT, p, k))
    np.testing.assert_array_equal(quat, pointing(pos, k_o))

    cmd = OPTIONS
    pos, quat = jax.vmap(lambda k: sample_ee_goal(OPTIONS, k))(keys)
    approach = np.asarray(jax.vmap(quat_to_mat)(quat))[:, :, 0]  # EE x: the approach axis
    low = np.asarray(pos[:, 2]) < cmd.top_down_max_z
    assert 20 < low.sum() < len(low)
    down_angle = np.arccos(np.clip(-approach[:, 2], -1, 1))  # 0 = straight down
    max_tilt = np.pi / 2 - cmd.top_down_pitch[0] + 1e-3  # roll turns about the approach axis
    assert np.all(down_angle[low] <= max_tilt)
    np.testing.assert_array_equal(  # goals above top_down_max_z keep the pointing pose
        quat[~low], pointing(pos[~low], k_o[~low])
    )


def test_gripper_commands_follow_gripper_close_prob():
    keys = jax.random.split(jax.random.PRNGKey(5), 512)
    assert not np.any(
        jax.vmap(lambda k: sample_gripper(DEFAULT, k))(keys)
    )  # default 0: always open, as before
    closed = np.asarray(jax.vmap(lambda k: sample_gripper(OPTIONS, k))(keys))
    assert set(np.unique(closed)) == {0.0, 1.0} and 0.4 < closed.mean() < 0.6


def test_creep_twists_are_slow_and_default_sampling_is_unchanged():
    keys = jax.random.split(jax.random.PRNGKey(7), 512)
    twists = np.asarray(jax.vmap(lambda k: sample_twist(DEFAULT, k))(keys))
    # creep_twist_prob 0 (the default): the uniform draw of the key's first split, or zero.
    lim = DEFAULT.limits
    lo = jnp.array([lim.vx[0], lim.vy[0], lim.yaw_rate[0]])
    hi = jnp.array([lim.vx[1], lim.vy[1], lim.yaw_rate[1]])
    draw = jax.vmap(
        lambda k: jax.random.uniform(jax.random.split(k)[0], (3,), minval=lo, maxval=hi)
    )
    uniform = np.asarray(draw(keys))
    moving = np.linalg.norm(twists, axis=1) > 0
    assert 0.6 < moving.mean() < 0.9  # zero_twist_prob 0.25
    np.testing.assert_array_equal(twists[moving], uniform[moving])

    cmd = dataclasses.replace(DEFAULT, creep_twist_prob=0.5)
    slow = np.asarray(jax.vmap(lambda k: sample_twist(cmd, k))(keys))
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


def test_a_standing_robot_is_always_given_a_zero_twist():
    """arm_only mode: the base stands, whatever the twist draw."""
    keys = jax.random.split(jax.random.PRNGKey(9), 64)
    twists = np.asarray(jax.vmap(lambda k: sample_twist(DEFAULT, k, standing=True))(keys))
    np.testing.assert_array_equal(twists, 0.0)
    assert np.any(jax.vmap(lambda k: sample_twist(DEFAULT, k))(keys))
