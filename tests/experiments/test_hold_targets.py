"""`experiments/hold_targets.py`: world targets held through a controller in C MuJoCo."""

import json

import numpy as np
import pytest

from experiments.hold_targets import main


def test_holds_a_world_target_and_writes_the_summary(tmp_path):
    # The standing IK arm (no policy to load): one top-down target 0.45 m ahead of the arm base
    # at table height, held 1.5 s.
    argv = [
        "--controller",
        "decoupled",
        "--ee-heights",
        "0.45",
        "--ee-distances",
        "0.45",
        "--ee-yaws",
        "0",
        "--episode-seconds",
        "1.5",
        "--measure-seconds",
        "0.5",
        "--out",
        str(tmp_path),
    ]
    out = main(argv)
    assert json.loads((tmp_path / "hold.json").read_text()) == json.loads(json.dumps(out))
    assert out["targets"] == 1 and out["falls"] == 0 and out["orientation"] == "top_down"
    (row,) = out["per_target"]
    # Fixed in the world at the start: the arm base (0.3 m ahead of the trunk) + 0.45 m, 0.45 m up.
    np.testing.assert_allclose(row["target"][1:], [0.0, 0.45], atol=1e-3)
    assert 0.7 < row["target"][0] < 0.8
    assert 0.0 < row["ee_err"] < 0.05  # reached within 5 cm
    assert out["ee_err_cm"]["median"] == pytest.approx(100 * row["ee_err"], abs=0.01)


def test_bad_timing_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="measure_seconds"):
        main(
            [
                "--controller",
                "decoupled",
                "--episode-seconds",
                "1",
                "--measure-seconds",
                "2",
                "--out",
                str(tmp_path),
            ]
        )
