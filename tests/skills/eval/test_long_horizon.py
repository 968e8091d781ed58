"""Long-horizon tables: stages, causes and calls from deploy_trials records; bad files named."""

import json

import pytest

from skills.eval.long_horizon import (
    TrialsFormatError,
    call_table,
    cause_table,
    load_results,
    load_trials,
    ordering_lines,
    stage_table,
    stop_cause,
)


def _rec(seed, stages=(), success=False, reason="", stopped_by=None, calls=()):
    st = {s: s in stages for s in ("find", "pick", "carry", "place")}
    return {"seed": seed, "success": success, "stages": st, "reason": reason,
            "stopped_by": stopped_by, "calls": [list(c) for c in calls], "replans": 1}  # fmt: skip


RECORDS = [
    _rec(0, ("find", "pick", "carry", "place"), success=True,
         calls=[("navigate", "success"), ("pick", "success"), ("place", "success")]),
    _rec(1, ("find",), reason="pick(object='soda can') @ hallway/trash failed (end signal with "
         "nothing in the gripper (finger opening 0.1 mm < 4.0 mm)); replanning found no alternative",
         calls=[("navigate", "success"), ("pick", "failure"), ("pick", "failure")]),
    _rec(2, ("find",), reason="navigate ended with the robot in damping: tilt 1.00 rad > 1.00",
         stopped_by="SafetyStop", calls=[("navigate", "failure")]),
    _rec(3, ("find",), reason="every call reported success, but the 'place' detector never saw "
         "the task done", calls=[("pick", "success"), ("place", "success")]),
]  # fmt: skip


def _write(tmp_path, task="trash", records=RECORDS):
    data = {"instruction": "clean the trash in the hallway", "argv": [], "summary": {},
            "records": records}  # fmt: skip
    (tmp_path / f"long_horizon_{task}.json").write_text(json.dumps(data))
    return tmp_path


def test_tables_count_stages_causes_and_calls(tmp_path):
    results = load_results(_write(tmp_path))
    assert list(results) == ["trash"]
    stages = stage_table(results)
    assert "| 4/4 | 1/4 | 1/4 | 1/4 | 1/4 (0.05–0.70) | 7/10 | 0/10 |" in stages
    assert [stop_cause(r) for r in RECORDS] == [
        "task done",
        "learned pick: end signal with an empty hand",
        "safety stop: tilt (a fall)",
        "every call reported success, the task's detector did not",
    ]
    causes = cause_table(results)
    assert "| trash | safety stop: tilt (a fall) | 1 | 2 |" in causes
    calls = call_table(results)
    assert (
        "| trash | navigate | 2 | 1 | 0 | 0 | 4 |" in calls and "| trash | pick | 2 | 2 |" in calls
    )
    (line,) = ordering_lines(results)
    assert line.startswith("trash: 1/4") and "is below the paper's WildLMa 7/10" in line


def test_a_stage_the_task_does_not_have_is_a_dash(tmp_path):
    shelf = [
        {**r, "stages": {k: v for k, v in r["stages"].items() if k != "carry"}} for r in RECORDS
    ]
    results = load_results(_write(tmp_path, "shelf", shelf))
    assert "| 4/4 | 1/4 | – | 1/4 | 1/4 (0.05–0.70) | 3/10 | 0/10 |" in stage_table(results)


def test_a_file_that_is_not_a_trials_file_is_named(tmp_path):
    bad = tmp_path / "long_horizon_trash.json"
    bad.write_text(json.dumps({"instruction": "x", "summary": {}}))
    with pytest.raises(TrialsFormatError, match=r"long_horizon_trash.json: no 'records'"):
        load_trials(bad)
    bad.write_text(json.dumps({"instruction": "x", "summary": {}, "records": [{"seed": 0}]}))
    with pytest.raises(TrialsFormatError, match=r"records\[0\] has no 'success'"):
        load_trials(bad)
    bad.write_text("{")
    with pytest.raises(TrialsFormatError, match="cannot read"):
        load_trials(bad)
