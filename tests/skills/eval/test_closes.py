"""Where a pick closes: the hand's nearest approach around the first close, and the late /
early / missed reading of it."""

import mujoco
import numpy as np
import pytest

from skills.eval.closes import AFTER_CLOSE_S, REACH_M, CloseRecorder, close_timing


def test_close_timing_reads_the_approach_around_the_close():
    assert close_timing(None, None, None) is None  # never closed
    assert close_timing((0.01, 0.005), (0.01, 0.3), (0.0, 0.2)) == "on_time"  # within reach
    assert close_timing((0.05, 0.03), (0.01, 0.3), (0.06, 0.1)) == "late"  # was there, moved on
    assert close_timing((0.07, 0.0), (0.08, 0.1), (0.01, 0.4)) == "early"  # got there after
    assert close_timing((0.05, 0.0), (0.08, 0.1), (0.05, 0.4)) == "missed"
    assert close_timing((0.05, 0.0), None, None) == "missed"  # closed at its first command
    # 3-D: 2 cm to the side and 2 cm high is out of reach
    assert close_timing((0.02, 0.02), None, None) == "missed"
    assert close_timing((REACH_M, 0.0), (REACH_M, 0.2), (REACH_M, 0.1)) == "missed"  # exclusive


@pytest.fixture(scope="module")
def pick():
    from envs.scenes import make_scene

    scene = make_scene("ground_grasp")
    variant = scene.sample(0, "id")
    model, data = scene.build(variant)
    scene.reset(model, data, variant)
    mujoco.mj_forward(model, data)
    return model, data, variant


def _place(model, data, variant, offset):
    """Put the target body `offset` (3,) [m] from the EE site."""
    jnt = model.body(variant.target).jntadr[0]
    adr = model.jnt_qposadr[jnt]
    ee = data.site_xpos[model.site("ee").id].copy()
    data.qpos[adr : adr + 3] = ee + np.asarray(offset)
    mujoco.mj_forward(model, data)


def test_the_recorder_keeps_the_nearest_approach_before_and_after_the_close(pick):
    model, data, variant = pick
    rec = CloseRecorder(model, variant)
    # open: 10 cm, 1 cm (at 0.2 s), 5 cm; closes at 0.3 s 6 cm away (a late close) ...
    for t, dist, grip in [(0.0, 0.10, 0.0), (0.2, 0.01, 0.0), (0.25, 0.05, 0.0), (0.3, 0.06, 1.0),
                          (0.5, 0.04, 1.0), (0.3 + AFTER_CLOSE_S + 0.1, 0.0, 1.0)]:  # fmt: skip
        _place(model, data, variant, (dist, 0.0, 0.0))
        rec.update(grip, model, data, t)
    assert rec.nearest_before == pytest.approx((0.01, 0.1), abs=1e-6)
    # ... then 4 cm at 0.2 s after; the touch past AFTER_CLOSE_S is not counted
    assert rec.nearest_after == pytest.approx((0.04, 0.2), abs=1e-6)
    assert rec.offset == pytest.approx((0.06, 0.0), abs=1e-6)
    assert close_timing(rec.offset, rec.nearest_before, rec.nearest_after) == "late"
    # A second close after an open does not move the first one's record.
    for t, grip in [(2.0, 0.0), (2.1, 1.0)]:
        _place(model, data, variant, (0.0, 0.0, 0.0))
        rec.update(grip, model, data, t)
    assert rec.offset[0] == pytest.approx(0.06, abs=1e-6)


def test_an_early_close_is_one_the_hand_reaches_after_it(pick):
    model, data, variant = pick
    rec = CloseRecorder(model, variant)
    for t, dist, grip in [(0.0, 0.12, 0.0), (0.1, 0.07, 1.0), (0.5, 0.015, 1.0)]:
        _place(model, data, variant, (0.0, dist, 0.0))
        rec.update(grip, model, data, t)
    assert rec.nearest_before == pytest.approx((0.12, 0.1), abs=1e-6)
    assert rec.nearest_after == pytest.approx((0.015, 0.4), abs=1e-6)
    assert close_timing(rec.offset, rec.nearest_before, rec.nearest_after) == "early"


def test_a_close_within_reach_is_on_time_though_the_hand_comes_nearer_after(pick):
    model, data, variant = pick
    rec = CloseRecorder(model, variant)
    for t, dist, grip in [(0.0, 0.05, 0.0), (0.1, 0.02, 1.0), (0.3, 0.005, 1.0)]:
        _place(model, data, variant, (dist, 0.0, 0.0))
        rec.update(grip, model, data, t)
    assert rec.nearest_after == pytest.approx((0.005, 0.2), abs=1e-6)
    assert close_timing(rec.offset, rec.nearest_before, rec.nearest_after) == "on_time"
