"""wbc.eval.transfer: the reference physics, the paired push draws and the verdict rules.

The closed-loop check itself (a tiny policy on a tiny grid, MJX beside C MuJoCo) runs end to end
in tests/experiments/test_transfer.py."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from envs import robot
from wbc.eval.grid import EvalConfig, make_grid
from wbc.eval.rollout import eval_task
from wbc.eval.stats import ModeResult, Stat
from wbc.eval.transfer import (
    ReferencePhysics,
    compare,
    compare_holds,
    episode_starts,
    push_velocities,
    ratio,
)
from wbc.task.config import TaskConfig
from wbc.task.env import WholeBodyEnv


def test_reference_physics_is_mujocos_default_solver_at_2ms_with_full_collisions():
    task = TaskConfig()
    model = ReferencePhysics().build(task)
    default = mujoco.MjModel.from_xml_string("<mujoco/>").opt
    assert model.opt.timestep == pytest.approx(0.002)
    assert (model.opt.iterations, model.opt.ls_iterations) == (100, 50)
    assert model.opt.iterations == default.iterations and model.opt.solver == default.solver
    assert model.opt.tolerance == pytest.approx(default.tolerance)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # the robot's own
    # Full collisions: more geoms collide than the training model's four feet.
    train = ReferencePhysics.training(task).build(task)
    assert np.count_nonzero(model.geom_contype) > np.count_nonzero(train.geom_contype) == 4
    assert train.opt.timestep == pytest.approx(task.sim_dt)
    assert train.opt.iterations == task.solver.iterations
    # hold_targets.py's default physics: the scenes' model as it loads.
    scenes, loaded = ReferencePhysics.scenes().build(task), robot.load_model("full")
    assert scenes.opt.timestep == loaded.opt.timestep
    assert scenes.opt.iterations == loaded.opt.iterations
    assert scenes.opt.ls_iterations == loaded.opt.ls_iterations
    assert np.count_nonzero(scenes.geom_contype) == np.count_nonzero(loaded.geom_contype)
    # The task's leg gains, not the XML's.
    stiff = ReferencePhysics().build(dataclasses.replace(task, leg_kp=123.0))
    assert 123.0 in stiff.actuator_gainprm[:, 0]


def test_reference_physics_rejects_a_step_that_does_not_divide_the_control_step():
    with pytest.raises(ValueError, match="whole number of physics steps"):
        ReferencePhysics(timestep=0.003).build(TaskConfig())
    with pytest.raises(ValueError, match="timestep"):
        ReferencePhysics(timestep=0.0)
    with pytest.raises(ValueError, match="collisions"):
        ReferencePhysics(collisions="none")  # type: ignore[arg-type]


def test_push_draws_follow_the_env_timer():
    cfg = dataclasses.replace(
        EvalConfig().smoke(), episode_seconds=0.6, measure_seconds=0.2, push_at_seconds=0.2
    )
    env = WholeBodyEnv(eval_task(TaskConfig().smoke(), cfg, "whole_body"))
    grid = make_grid(cfg, env)
    starts = episode_starts(env, grid, cfg, "cpu")
    np.testing.assert_allclose(starts.command.ee_pos, grid.ee_pos, atol=1e-6)
    np.testing.assert_allclose(starts.command.base_twist, grid.twist, atol=1e-6)
    steps = int(round(cfg.episode_seconds / env.cfg.ctrl_dt))
    push = push_velocities(env, starts, steps)  # (N, T, 2)
    kicked = np.any(push != 0, axis=-1)
    assert not kicked[~grid.pushed].any()
    # The timer starts at 0.2 s and counts down 20 ms a step: the kick comes before step 10
    # (float32 countdown: step 10 or 11), once in a 0.6 s episode (push_seconds = 8 s).
    rows = np.flatnonzero(grid.pushed)
    assert rows.size and all(kicked[r].sum() == 1 for r in rows)
    assert set(np.argmax(kicked[rows], axis=1)) <= {10, 11}
    limit = env.cfg.randomization.push_velocity
    assert np.all(np.abs(push) <= limit) and np.abs(push[rows]).max() > 0
    # Different episodes draw different kicks (their own keys).
    assert len({tuple(push[r].sum(axis=0)) for r in rows}) == rows.size


def _mode(ee: float, vx: float, yaw: float, falls: float = 0.0, pushed: float | None = 0.0):
    def s(v):
        return Stat(median=v, p90=2 * v, n=3)

    return ModeResult(
        mode="whole_body", controller="x", episodes=6, ee_pos_err_cm=s(ee),
        ee_ori_err_deg=s(1.0), vx_err=s(vx), yaw_rate_err=s(yaw), fall_rate=falls,
        fall_rate_pushed=pushed, push_velocity=0.5, commanded_z=(), reached_z=(),
        reach_err_cm=(),
    )  # fmt: skip


def test_compare_gates_medians_at_the_tolerance_and_any_fall():
    mjx = _mode(2.0, 0.1, 0.2)
    assert compare(mjx, _mode(2.5, 0.125, 0.25), 1.25)["pass"]  # exactly 1.25x
    bad = compare(mjx, _mode(2.6, 0.1, 0.2), 1.25)
    assert not bad["pass"] and not bad["checks"]["ee_pos_err_cm"]["pass"]
    assert bad["checks"]["ee_pos_err_cm"]["ratio"] == pytest.approx(1.3)
    assert not compare(mjx, _mode(2.0, 0.2, 0.2), 1.25)["checks"]["vx_err"]["pass"]
    assert not compare(mjx, _mode(1.0, 0.05, 0.1, falls=0.1), 1.25)["pass"]
    assert not compare(mjx, _mode(1.0, 0.05, 0.1, pushed=0.05), 1.25)["pass"]
    # An episode that never reached the window leaves a NaN median: a fail, not a pass.
    assert not compare(mjx, _mode(math.nan, 0.1, 0.2), 1.25)["pass"]


def test_ratio_and_hold_comparison():
    assert ratio(3.0, 2.0) == 1.5 and ratio(0.0, 0.0) == 1.0 and ratio(1.0, 0.0) == math.inf

    def summary(ee, falls=0):
        return {"ee_err_cm": {"median": ee, "p90": ee}, "sway_cm": {"median": 1.0, "p90": 1.0},
                "base_drift_cm": {"median": 2.0, "p90": 2.0}, "falls": falls}  # fmt: skip

    assert compare_holds(summary(4.0), summary(5.0), 1.25)["pass"]
    assert not compare_holds(summary(4.0), summary(5.1), 1.25)["pass"]
    assert not compare_holds(summary(4.0), summary(3.0, falls=1), 1.25)["pass"]
