"""Grid rollouts: the command override holds on a real arm_only rollout, chunks reassemble in
order, and grid episodes carry no hand force."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wbc.eval.grid import EvalConfig
from wbc.eval.rollout import eval_task, fix_command, run_grid
from wbc.task.config import RandomizationConfig, TaskConfig
from wbc.task.env import WholeBodyEnv


def test_arm_only_rollout_keeps_the_grid_command(cfg, env, rollout):
    grid, trace = rollout
    steps = int(round(cfg.episode_seconds / env.cfg.ctrl_dt))
    assert trace["cmd_ee_pos"].shape == (steps, grid.size, 3)
    # The command scored at every step is the grid target, not the env's sampled trajectory.
    np.testing.assert_allclose(
        trace["cmd_ee_pos"], np.broadcast_to(grid.ee_pos, (steps, grid.size, 3))
    )
    np.testing.assert_array_equal(trace["cmd_twist"], 0.0)
    # The IK arm moves towards every fixed target.
    assert np.all(trace["ee_pos_err"][-1] < trace["ee_pos_err"][0])
    assert np.all(np.isfinite(trace["ee_world_z"]))


def test_chunked_rollout_keeps_rows_in_grid_order(cfg, env, rollout):
    """Chunks smaller than the grid (the CPU path), with a padded last chunk, reassemble in order."""
    grid, whole = rollout
    # The largest chunk that does not divide the grid: two calls, the last one padded.
    chunk = next(c for c in range(grid.size - 1, 1, -1) if grid.size % c)
    trace = run_grid(env, None, grid, dataclasses.replace(cfg, max_envs_per_call=chunk))
    assert {k: v.shape for k, v in trace.items()} == {k: v.shape for k, v in whole.items()}
    steps = trace["cmd_ee_pos"].shape[0]
    np.testing.assert_allclose(
        trace["cmd_ee_pos"], np.broadcast_to(grid.ee_pos, (steps, grid.size, 3))
    )
    assert np.all(trace["ee_pos_err"][-1] < trace["ee_pos_err"][0])
    with pytest.raises(ValueError, match="max_envs_per_call"):
        EvalConfig(max_envs_per_call=0)


def test_grid_episodes_carry_no_hand_force(cfg):
    """A policy trained with hand forces (`ee_force_max`) is evaluated without them."""
    task = dataclasses.replace(
        TaskConfig().smoke(),
        randomization=RandomizationConfig(ee_force_max=20.0, ee_force_prob=1.0),
    )
    env = WholeBodyEnv(eval_task(task, cfg, "arm_only"))
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert float(jnp.linalg.norm(state.info.ee_force)) > 0  # training draws a force
    fixed = fix_command(
        env,
        state,
        jnp.zeros(3),
        state.info.command.ee_pos,
        state.info.command.ee_quat,
        jnp.array(1e9),
    )
    np.testing.assert_array_equal(np.asarray(fixed.info.ee_force), 0.0)
