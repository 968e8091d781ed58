"""Open-loop action errors in the command's physical units."""

import numpy as np
import pytest

from skills.eval.openloop import OpenLoopEpisode, action_errors, markdown, quat_angle, summarize


def _commands(n: int) -> np.ndarray:
    a = np.zeros((n, 11))
    a[:, 3:6] = [0.5, 0.0, 0.2]
    a[:, 6] = 1.0
    return a


def test_identical_actions_have_no_error_and_a_flipped_quaternion_is_the_same_rotation():
    a = _commands(4)
    b = a.copy()
    b[:, 6:10] *= -1.0
    assert all(np.allclose(v, 0.0) for v in action_errors(a.copy(), a).values())
    errs = action_errors(b, a)  # the per-dimension mean sees the sign; the rotation does not
    assert np.allclose(errs["ee_rot_rad"], 0.0, atol=1e-6) and np.allclose(errs["ee_pos_m"], 0.0)


def test_errors_come_in_metres_radians_and_command_units():
    a, b = _commands(2), _commands(2)
    b[:, 3:6] += [0.03, 0.04, 0.0]  # 5 cm
    half = np.pi / 4  # a 90 degree turn about z
    b[:, 6:10] = [np.cos(half), 0.0, 0.0, np.sin(half)]
    b[:, 10] = 1.0
    errs = action_errors(b, a)
    np.testing.assert_allclose(errs["ee_pos_m"], 0.05)
    np.testing.assert_allclose(errs["ee_rot_rad"], np.pi / 2, atol=1e-7)
    np.testing.assert_allclose(errs["gripper"], 1.0)
    np.testing.assert_allclose(quat_angle(a[:, 6:10], a[:, 6:10]), 0.0)


def test_other_action_layouts_get_the_mean_abs_error_only_and_shapes_must_match():
    errs = action_errors(np.ones((3, 7)), np.zeros((3, 7)))
    assert set(errs) == {"abs_mean"} and np.allclose(errs["abs_mean"], 1.0)
    with pytest.raises(ValueError, match="differ"):
        action_errors(np.ones((3, 7)), np.ones((2, 7)))


def _episode(split, success, pos_err):
    stats = {"ee_pos_m": (pos_err, 2 * pos_err, 3 * pos_err), "abs_mean": (0.1, 0.1, 0.1)}
    return OpenLoopEpisode("e", split, success, 10, stats, stats, 0.5)


def test_summary_is_the_median_over_successful_episodes_per_split():
    eps = [_episode("train", True, 0.01), _episode("train", True, 0.03),
           _episode("train", False, 9.0), _episode("val", True, 0.05)]  # fmt: skip
    s = summarize(eps)
    assert s["train"]["episodes"] == 2 and s["val"]["episodes"] == 1
    assert s["train"]["ensembled"]["ee_pos_m"] == {"mean": 0.02, "final": 0.04}
    table = markdown(s, "t")
    assert "| train | 2 | deployed (ensembled) | 0.020 (0.040)" in table
