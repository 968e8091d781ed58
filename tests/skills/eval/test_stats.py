"""Success intervals and episode summaries."""

import dataclasses

import numpy as np
import pytest

from skills.eval.rollout import END_SIGNAL, FALL, SOLVED_AT_START, TIMEOUT, ClosedLoopEpisode
from skills.eval.stats import markdown_table, summarize, wilson_interval


def _ep(success, reason, seconds=5.0, first=None):
    return ClosedLoopEpisode(
        seed=0, split="id", success=success, end_reason=reason, seconds=seconds,
        first_success_s=first, decisions=3, end_prob=np.zeros(3, np.float32),
        actions=np.zeros((3, 11), np.float32),
    )  # fmt: skip


def test_wilson_interval_matches_known_values_and_stays_in_unit_range():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(14, 20)
    assert (lo, hi) == pytest.approx((0.4810, 0.8545), abs=1e-4)
    assert wilson_interval(20, 20)[1] == 1.0
    with pytest.raises(ValueError, match="n >= 1"):
        wilson_interval(0, 0)
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(3, 2)


def test_summary_counts_end_reasons_false_stops_and_timeliness():
    eps = [
        _ep(True, END_SIGNAL, seconds=6.0, first=5.5),  # on time
        _ep(True, END_SIGNAL, seconds=8.0, first=5.0),  # 3 s late
        _ep(True, TIMEOUT, seconds=12.0, first=4.0),  # never signalled
        _ep(False, END_SIGNAL, seconds=2.0),  # false early stop
        _ep(False, FALL, seconds=3.0),
    ]
    s = summarize(eps)
    assert (s["episodes"], s["successes"], s["success_rate"]) == (5, 3, 0.6)
    assert s["end_reasons"] == {
        "end_signal": 3, "timeout": 1, "fall": 1, "non_finite": 0, "diverged": 0,
    }  # fmt: skip
    assert s["false_early_stops"] == 1 and s["successes_signalled"] == 2
    assert s["stopped_within_1s"] == 1 and s["stopped_within_1s_rate"] == pytest.approx(1 / 3, 1e-3)
    assert s["completion_s_median"] == 8.0
    table = markdown_table({"id": s}, "t")
    assert "| id | 3/5 (60%)" in table and "| 1 | 1/3 |" in table
    with pytest.raises(ValueError):
        summarize([])


def test_episodes_solved_at_start_are_not_trials():
    eps = [
        _ep(True, END_SIGNAL, first=1.0),
        _ep(False, TIMEOUT),
        _ep(False, SOLVED_AT_START, 0.0, 0.0),
    ]
    s = summarize(eps)
    assert (s["episodes"], s["successes"], s["solved_at_start"]) == (2, 1, 1)
    assert s["success_ci95"] == [round(x, 4) for x in wilson_interval(1, 2)]
    assert SOLVED_AT_START not in s["end_reasons"]
    assert markdown_table({"id": s}, "t").rstrip().endswith("| 1 |")
    with pytest.raises(ValueError, match="every one of the 1 episodes was solved"):
        summarize(eps[2:])


def test_resummarize_marks_old_episodes_solved_at_start(tmp_path):
    import json

    from skills.eval.resummarize import resummarize

    def row(seed, success, reason, first):
        return {"seed": seed, "split": "ood", "success": success, "end_reason": reason,
                "seconds": 3.0, "first_success_s": first, "decisions": 5, "max_end_prob": 0.9}  # fmt: skip

    rows = [
        row(0, True, "end_signal", 0.0),
        row(1, True, "end_signal", 1.2),
        row(2, False, "timeout", None),
    ]
    path = tmp_path / "eval.json"
    path.write_text(json.dumps({"splits": {"ood": {"successes": 2, "episodes": 3}},
                                "episodes": {"ood": rows}}))  # fmt: skip
    (tmp_path / "EVAL.md").write_text("# title\n\nold\n")
    doc = resummarize(path)
    s = doc["splits"]["ood"]
    assert (s["successes"], s["episodes"], s["solved_at_start"]) == (1, 2, 1)
    assert doc["splits_before_resummarize"]["ood"]["successes"] == 2
    back = json.loads(path.read_text())
    assert back["episodes"]["ood"][0]["end_reason"] == SOLVED_AT_START
    assert not back["episodes"]["ood"][0]["success"] and back["episodes"]["ood"][1]["success"]
    assert "| ood | 1/2 (50%)" in (tmp_path / "EVAL.md").read_text()
    assert resummarize(path)["splits"] == doc["splits"]  # idempotent


def test_close_offsets_are_medians_of_successes_and_failures_apart():
    def ep(success, offset, other=None):
        return dataclasses.replace(
            _ep(success, TIMEOUT), close_offset_m=offset, close_other_m=other
        )

    eps = [ep(True, (0.01, -0.02), 0.2), ep(True, (0.03, 0.0)), ep(False, (0.06, 0.01), 0.02),
           ep(False, None)]  # fmt: skip
    o = summarize(eps)["close_offset_m"]
    assert o["closed"] == 3 and o["nearer_a_distractor"] == 1
    assert o["success"] == {"n": 2, "xy": 0.02, "z": -0.01}
    assert o["failure"] == {"n": 1, "xy": 0.06, "z": 0.01}
    table = markdown_table({"id": summarize(eps)}, "t")
    assert (
        "- id: 3 closed (1 nearer a distractor than the target); successes 0.020 / -0.010 "
        "(n 2); failures 0.060 / +0.010 (n 1)"
    ) in table
    assert summarize([ep(True, None)])["close_offset_m"] is None


def test_failed_closes_are_counted_by_their_timing():
    def ep(before, after, offset=(0.05, 0.0)):
        return dataclasses.replace(
            _ep(False, TIMEOUT), close_offset_m=offset, close_nearest_before=before,
            close_nearest_after=after,
        )  # fmt: skip

    eps = [ep((0.01, 0.4), (0.05, 0.1)), ep((0.01, 0.2), None), ep((0.1, 0.1), (0.08, 0.2)),
           ep((0.03, 0.1), None, offset=(0.01, 0.0)), ep(None, None)]  # fmt: skip
    o = summarize(eps)["close_offset_m"]["failure"]
    assert o["timing"] == {"on_time": 1, "late": 2, "missed": 1}
    assert "failed closes 1 on_time, 2 late, 1 missed" in markdown_table(
        {"id": summarize(eps)}, "t"
    )


def test_the_hand_offset_is_read_from_the_target_body_of_a_pick_scene():
    import mujoco

    from envs.scenes import make_scene
    from skills.eval.closes import hand_offset, other_bodies, target_ahead, target_body

    scene = make_scene("ground_grasp")
    variant = scene.sample(0, "id")
    model, data = scene.build(variant)
    scene.reset(model, data, variant)
    mujoco.mj_forward(model, data)
    body = target_body(model, variant)
    assert body is not None and model.body(body).name == variant.target
    xy, z = hand_offset(model, data, body)
    ee = data.site_xpos[model.site("ee").id]
    assert xy == pytest.approx(float(np.linalg.norm((ee - data.xpos[body])[:2])))
    assert z == pytest.approx(float(ee[2] - data.xpos[body][2]))
    # In the trunk's yaw frame: facing world +x, forward is +x; turned to face +y, it is +y.
    d = data.xpos[body] - ee
    assert target_ahead(model, data, body) == pytest.approx((d[0], d[1]), abs=2e-3)
    root = model.jnt_qposadr[model.joint("root").id]
    data.qpos[root : root + 3] = data.xpos[body] - (0.0, 0.8, 0.0)
    data.qpos[root + 2] = 0.5
    data.qpos[root + 3 : root + 7] = (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))
    mujoco.mj_forward(model, data)
    ee = data.site_xpos[model.site("ee").id]
    fwd, lat = target_ahead(model, data, body)
    d = data.xpos[body] - ee
    assert (fwd, lat) == pytest.approx((d[1], -d[0]), abs=2e-3)
    assert np.hypot(fwd, lat) == pytest.approx(hand_offset(model, data, body)[0])
    assert target_body(model, dataclasses.replace(variant, target="no_such_body")) is None
    others = other_bodies(model, variant)
    assert len(others) == len(variant.objects) - 1 and body not in others
    door = make_scene("door_open")  # a fixture's body origin (the hinge side) is no grasp point
    door_variant = door.sample(0, "id")
    assert target_body(door.build(door_variant)[0], door_variant) is None
