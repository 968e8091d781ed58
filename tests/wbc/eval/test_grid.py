"""The evaluation grid: its targets, orientations, pushes and validation."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import math as rot
from wbc.eval.grid import EvalConfig, make_grid


def test_default_grid_spans_ground_to_shelf(env):
    cfg = EvalConfig()
    grid = make_grid(cfg, env)
    reach = grid.reach & ~grid.pushed
    assert math.isclose(grid.commanded_z[reach].min(), 0.05, abs_tol=1e-5)
    assert math.isclose(grid.commanded_z[reach].max(), 1.2, abs_tol=1e-5)
    n_targets = len(cfg.ee_heights) * len(cfg.ee_distances) * len(cfg.ee_yaws)
    assert reach.sum() == n_targets * cfg.envs_per_point
    # Command-frame z is world height minus the frame origin height.
    frame_h = env.cfg.command.frame_height
    np.testing.assert_allclose(grid.ee_pos[:, 2] + frame_h, grid.commanded_z, atol=1e-6)
    # Reach rows stand still; walk rows move, within the limits, with the walk EE target.
    assert np.all(grid.twist[grid.reach] == 0)
    walk = ~grid.reach
    assert np.all(np.abs(grid.twist[walk]).max(axis=1) > 0)
    lim = env.cfg.command.limits
    assert grid.twist[:, 0].min() >= lim.vx[0] and grid.twist[:, 0].max() <= lim.vx[1]
    np.testing.assert_allclose(grid.ee_pos[walk], np.broadcast_to(cfg.walk_ee_pos, (walk.sum(), 3)))
    # Every point once unpushed, once pushed; only pushed rows have a push timer that expires.
    assert grid.pushed.sum() == grid.size // 2
    assert np.all(grid.push_timer[grid.pushed] == cfg.push_at_seconds)
    assert np.all(grid.push_timer[~grid.pushed] > 1e6)
    # Pointing orientation: the gripper's x axis points from the arm base at the target.
    x_axis = np.asarray(jax.vmap(rot.quat_to_mat)(jnp.asarray(grid.ee_quat))[:, :, 0])
    direction = grid.ee_pos / np.linalg.norm(grid.ee_pos, axis=1, keepdims=True)
    assert np.all(np.sum(x_axis * direction, axis=1) > 0.9)
    assert make_grid(cfg, env, walk=False).reach.all()


def test_top_down_reach_set_points_the_gripper_down_across_the_target_direction(env):
    cfg = dataclasses.replace(EvalConfig(), reach_orientation="top_down")
    grid = make_grid(cfg, env)
    mats = np.asarray(jax.vmap(rot.quat_to_mat)(jnp.asarray(grid.ee_quat)))
    reach, walk = grid.reach, ~grid.reach
    np.testing.assert_allclose(
        mats[reach][:, :, 0], np.broadcast_to([0, 0, -1], (reach.sum(), 3)), atol=1e-6
    )
    # The gripper's z axis (its "up" before the pitch) points along the target direction.
    yaw = np.arctan2(grid.ee_pos[reach, 1], grid.ee_pos[reach, 0])
    np.testing.assert_allclose(mats[reach][:, 0, 2], np.cos(yaw), atol=1e-6)
    np.testing.assert_allclose(mats[reach][:, 1, 2], np.sin(yaw), atol=1e-6)
    # The walk set keeps the pointing orientation, and positions do not change.
    pointing = make_grid(EvalConfig(), env)
    np.testing.assert_array_equal(grid.ee_quat[walk], pointing.ee_quat[walk])
    np.testing.assert_array_equal(grid.ee_pos, pointing.ee_pos)


def test_config_and_grid_validation(env):
    with pytest.raises(ValueError, match="measure_seconds"):
        EvalConfig(measure_seconds=10.0, episode_seconds=6.0)
    with pytest.raises(ValueError, match="ee_heights"):
        EvalConfig(ee_heights=())
    with pytest.raises(ValueError, match="modes"):
        EvalConfig(modes=("whole_body", "flying"))
    with pytest.raises(ValueError, match="reach_orientation"):
        EvalConfig(reach_orientation="sideways")
    with pytest.raises(ValueError, match="outside the task's CommandLimits"):
        make_grid(EvalConfig(vx=(2.0,)), env)
