"""`experiments/expert_success.py`: expert success rates, with where the attempts went wrong."""

import json

import pytest

from experiments.expert_success import main


def test_counts_successes_and_sums_the_expert_event_log(tmp_path):
    # The standing IK arm (no policy to load), two I.D. tabletop episodes.
    (row,) = main(
        ["--tasks", "tabletop_grasp", "--splits", "id", "--episodes", "2", "--out", str(tmp_path)]
    )
    assert json.loads((tmp_path / "expert_success.json").read_text()) == [row]
    assert (row["task"], row["split"], row["controller"]) == ("tabletop_grasp", "id", "decoupled")
    assert row["episodes"] == 2 and 0 <= row["success"] <= 2
    assert len(row["failed_seeds"]) == 2 - row["success"]
    # One phase-end place per failed episode; each retry is a failed check.
    assert sum(row["failed_in_phase"].values()) == 2 - row["success"]
    assert sum(row["failed_checks"].values()) >= row["retries"]
    phases = {"above", "down", "close", "lift", "hold", "done"}
    assert set(row["failed_in_phase"]) <= phases
    assert set(row["phase_timeouts"]) <= phases - {"done"}
    assert row["arm_residual_gain"] is None  # the decoupled arm has no residual
    # The expert closes at its grasp point, which knows the object's pose: a few cm at most
    # horizontally from the object's centre (the learned skills close 10 cm away).
    xy = row["close_offset_xy_m"]
    assert set(xy) == {"success", "failure"}
    closes = [v for v in xy.values() if v is not None]
    assert closes and all(v < 0.05 for v in closes), xy
    # ... and closes with the hand at the object: on time (or late, having been there).
    timing = row["close_timing"]
    assert sum(sum(t.values()) for t in timing.values()) >= 1
    assert set(timing["success"]) | set(timing["failure"]) <= {"on_time", "late"}, timing
    assert row["pause_before_close"] == 0.0


def test_first_seed_moves_the_episodes(tmp_path):
    (row,) = main(["--tasks", "tabletop_grasp", "--splits", "id", "--episodes", "1",
                   "--seed", "100000", "--out", str(tmp_path)])  # fmt: skip
    assert row["failed_seeds"] in ([], [100000])


def test_names_an_arm_residual_gain_given_to_the_decoupled_arm():
    with pytest.raises(ValueError, match="--arm-residual-gain applies to --controller wbc only"):
        main(["--controller", "decoupled", "--arm-residual-gain", "0.5", "--episodes", "1"])
    with pytest.raises(ValueError, match="--episodes must be >= 1"):
        main(["--episodes", "0"])
