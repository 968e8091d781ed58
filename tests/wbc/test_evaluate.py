"""WBC evaluation: the grid, the command override on a real arm_only rollout, report functions.

One arm_only env and one jitted rollout (module fixture) serve the grid and rollout checks; the
table, plot and JSON checks run on hand-made results.
"""

import dataclasses
import importlib
import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib.image
import numpy as np
import pytest

from envs import math as rot
from wbc.evaluate import (
    EvalConfig,
    EvalResult,
    ModeResult,
    Stat,
    eval_task,
    load_result,
    make_grid,
    markdown_table,
    result_from_dict,
    result_to_dict,
    run_grid,
    summarize,
    window_sway,
    workspace_plot,
    write_report,
)
from wbc.task import TaskConfig, WholeBodyEnv

CFG = dataclasses.replace(
    EvalConfig().smoke(), episode_seconds=0.6, measure_seconds=0.2, push_at_seconds=0.2
)


@pytest.fixture(scope="module")
def env():
    return WholeBodyEnv(eval_task(TaskConfig().smoke(), CFG, "arm_only"))


@pytest.fixture(scope="module")
def rollout(env):
    grid = make_grid(CFG, env, walk=False)
    return grid, run_grid(env, None, grid, CFG)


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


def test_arm_only_rollout_keeps_the_grid_command(env, rollout):
    grid, trace = rollout
    steps = int(round(CFG.episode_seconds / env.cfg.ctrl_dt))
    assert trace["cmd_ee_pos"].shape == (steps, grid.size, 3)
    # The command scored at every step is the grid target, not the env's sampled trajectory.
    np.testing.assert_allclose(
        trace["cmd_ee_pos"], np.broadcast_to(grid.ee_pos, (steps, grid.size, 3))
    )
    np.testing.assert_array_equal(trace["cmd_twist"], 0.0)
    # The IK arm moves towards every fixed target.
    assert np.all(trace["ee_pos_err"][-1] < trace["ee_pos_err"][0])
    assert np.all(np.isfinite(trace["ee_world_z"]))


def test_chunked_rollout_keeps_rows_in_grid_order(env, rollout):
    """Chunks smaller than the grid (the CPU path), with a padded last chunk, reassemble in order."""
    grid, whole = rollout
    # The largest chunk that does not divide the grid: two calls, the last one padded.
    chunk = next(c for c in range(grid.size - 1, 1, -1) if grid.size % c)
    trace = run_grid(env, None, grid, dataclasses.replace(CFG, max_envs_per_call=chunk))
    assert {k: v.shape for k, v in trace.items()} == {k: v.shape for k, v in whole.items()}
    steps = trace["cmd_ee_pos"].shape[0]
    np.testing.assert_allclose(
        trace["cmd_ee_pos"], np.broadcast_to(grid.ee_pos, (steps, grid.size, 3))
    )
    assert np.all(trace["ee_pos_err"][-1] < trace["ee_pos_err"][0])
    with pytest.raises(ValueError, match="max_envs_per_call"):
        EvalConfig(max_envs_per_call=0)


def test_summary_of_arm_only(env, rollout):
    grid, trace = rollout
    res = summarize(
        trace,
        grid,
        CFG,
        ctrl_dt=env.cfg.ctrl_dt,
        mode="arm_only",
        controller="IK",
        push_velocity=env.cfg.randomization.push_velocity,
    )
    assert res.vx_err is None and res.yaw_rate_err is None
    assert res.episodes == grid.size and res.fall_rate_pushed is not None
    assert 0.0 <= res.fall_rate <= 1.0
    np.testing.assert_allclose(res.commanded_z, (0.05, 0.6, 1.2), atol=1e-5)
    window = int(round(CFG.measure_seconds / env.cfg.ctrl_dt))
    unpushed = np.flatnonzero(grid.reach & ~grid.pushed)
    expected = trace["ee_pos_err"][-window:, unpushed].mean(axis=0) * 100
    np.testing.assert_allclose(res.reach_err_cm, expected, rtol=1e-5)
    assert res.ee_pos_err_cm.median == pytest.approx(np.median(expected), rel=1e-5)
    pos = trace["ee_world_pos"][-window:, unpushed]
    sway = np.sqrt(np.square(pos - pos.mean(axis=0)).sum(axis=-1).mean(axis=0)) * 100
    assert res.ee_sway_cm.median == pytest.approx(np.median(sway), rel=1e-4)
    # With the legs standing, the gripper cannot get down to a target at the floor.
    assert res.reached_z[0] > 0.2


def test_window_sway_is_rms_distance_from_the_mean_over_alive_steps():
    # Episode 0 alternates +-1 cm in x: RMS 1 cm. Episode 1 sits still, then jumps after it died.
    pos = np.zeros((4, 2, 3))
    pos[:, 0, 0] = [0.01, -0.01, 0.01, -0.01]
    pos[3, 1] = [5.0, 5.0, 5.0]
    alive = np.array([[1, 1], [1, 1], [1, 1], [1, 0]], float)
    np.testing.assert_allclose(window_sway(pos, alive, 4), [0.01, 0.0], atol=1e-12)
    assert np.isnan(window_sway(pos, np.zeros((4, 2)), 4)).all()


def _hand_made() -> EvalResult:
    z = (0.05, 0.05, 0.6, 0.6, 1.2, 1.2)

    def mode(name, reached, err, vx):
        return ModeResult(
            mode=name,
            controller=f"{name} controller",
            episodes=12,
            ee_pos_err_cm=Stat.of(np.asarray(err)),
            ee_ori_err_deg=Stat(median=10.0, p90=20.0, n=6),
            vx_err=None if vx is None else Stat(median=vx, p90=2 * vx, n=3),
            yaw_rate_err=None if vx is None else Stat(median=0.2, p90=0.3, n=3),
            fall_rate=0.0,
            fall_rate_pushed=0.25,
            push_velocity=0.5,
            commanded_z=z,
            reached_z=reached,
            reach_err_cm=err,
            ee_sway_cm=None if vx is None else Stat(median=1.5, p90=3.0, n=6),
        )

    modes = (
        mode(
            "whole_body", (0.07, 0.07, 0.6, 0.61, 1.18, 1.19), (2.0, 3.0, 1.0, 1.0, 2.0, 2.0), 0.05
        ),
        mode(
            "arm_only",
            (0.45, math.nan, 0.6, 0.6, 1.19, 1.2),
            (40.0, math.nan, 1.0, 1.0, 1.0, 1.0),
            None,
        ),
    )
    return EvalResult(config=EvalConfig().smoke(), modes=modes, run_dir="runs/x", step=7)


def test_markdown_table():
    md = markdown_table(_hand_made())
    lines = md.splitlines()
    wb = next(line for line in lines if line.startswith("| whole_body |"))
    arm = next(line for line in lines if line.startswith("| arm_only |"))
    assert "| 2.0 / 2.5 |" in wb  # median / p90 of (2, 3, 1, 1, 2, 2)
    assert "| 0.050 / 0.100 |" in wb and "25.0 %" in wb
    assert "| 1.5 / 3.0 |" in wb  # EE world sway
    assert arm.count("n/a") == 3  # no walk set (vx, yaw-rate); sway left out
    ground = next(line for line in lines if line.startswith("| 0.05 |"))
    assert "2.5 / 0.07" in ground and "40.0 / 0.45" in ground  # the NaN episode is left out
    assert "iteration 7" in md and "pushes ≤ 0.50 m/s" in md


def test_plot_and_json_roundtrip(tmp_path):
    result = _hand_made()
    png = workspace_plot(result, tmp_path / "ws.png")
    img = matplotlib.image.imread(png)
    assert img.shape[0] > 300 and img.shape[1] > 800
    assert img[..., :3].std() > 0.05  # not blank
    paths = write_report(result, tmp_path / "eval")
    assert all(p.exists() for p in paths.values())
    json.loads(paths["json"].read_text())  # strict JSON: NaN written as null
    assert "NaN" not in paths["json"].read_text()
    back = load_result(paths["json"])
    assert result_to_dict(back) == result_to_dict(result)
    assert math.isnan(back.mode("arm_only").reached_z[1])
    assert back.config == result.config
    assert result_from_dict(result_to_dict(result)).mode("whole_body").vx_err.median == 0.05
    with pytest.raises(FileNotFoundError, match="eval_wbc"):
        load_result(tmp_path / "missing.json")


def _eval_script():
    return importlib.import_module("experiments.eval_wbc")


def test_cli_rejects_bad_run_dirs(tmp_path, capsys):
    script = _eval_script()
    assert script.main([str(tmp_path / "missing")]) == 2
    assert "is not a directory" in capsys.readouterr().err
    assert script.main([str(tmp_path)]) == 2
    assert "not a train_wbc run directory" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        script.parse_args([str(tmp_path), "--ee-heights", "0.3,high"])
    assert "not comma-separated numbers" in capsys.readouterr().err
    a = script.parse_args([str(tmp_path), "--orientation", "top_down", "--ee-heights", "0.3,0.6"])
    assert a.orientation == "top_down" and a.ee_heights == (0.3, 0.6)


def test_grid_episodes_carry_no_hand_force():
    """A policy trained with hand forces (`ee_force_max`) is evaluated without them."""
    from wbc.evaluate import fix_command
    from wbc.task import RandomizationConfig

    task = dataclasses.replace(
        TaskConfig().smoke(),
        randomization=RandomizationConfig(ee_force_max=20.0, ee_force_prob=1.0),
    )
    env = WholeBodyEnv(eval_task(task, CFG, "arm_only"))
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


def test_cli_rejects_a_negative_arm_residual_gain(capsys):
    """The shipped checkpoint folder is a run directory; a negative gain is named, not run."""
    shipped = Path(__file__).resolve().parents[2] / "checkpoints" / "wbc"
    assert _eval_script().main([str(shipped), "--arm-residual-gain", "-1"]) == 2
    assert "arm_residual_gain must be >= 0" in capsys.readouterr().err
