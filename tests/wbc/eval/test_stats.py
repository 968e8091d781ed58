"""Evaluation statistics: the summary of a real arm_only rollout, the sway window by hand."""

import numpy as np
import pytest

from wbc.eval.stats import summarize, window_sway


def test_summary_of_arm_only(cfg, env, rollout):
    grid, trace = rollout
    res = summarize(
        trace,
        grid,
        cfg,
        ctrl_dt=env.cfg.ctrl_dt,
        mode="arm_only",
        controller="IK",
        push_velocity=env.cfg.randomization.push_velocity,
    )
    assert res.vx_err is None and res.yaw_rate_err is None
    assert res.episodes == grid.size and res.fall_rate_pushed is not None
    assert 0.0 <= res.fall_rate <= 1.0
    np.testing.assert_allclose(res.commanded_z, (0.05, 0.6, 1.2), atol=1e-5)
    window = int(round(cfg.measure_seconds / env.cfg.ctrl_dt))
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
