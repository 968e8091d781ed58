"""experiments/deploy_trials.py: N deploy runs on consecutive house seeds, summarised per stage."""

import json

import pytest

from experiments import deploy_trials
from experiments.cli import REPO_ROOT
from experiments.deploy_trials import summarize, table

HALLWAY = "clean the trash in the hallway"


def _record(seed, stages, success=False, stopped_by=None, calls=()):
    return {"seed": seed, "success": success, "stages": stages, "stopped_by": stopped_by,
            "reason": "", "calls": list(calls), "replans": 1, "sim_seconds": 1.0, "run_dir": ""}  # fmt: skip


def test_summary_counts_stages_successes_and_endings():
    st = lambda *on: {s: s in on for s in ("find", "pick", "carry", "place")}  # noqa: E731
    records = [
        _record(0, st("find", "pick", "carry", "place"), success=True,
                calls=[("navigate", "success"), ("pick", "success"), ("place", "success")]),
        _record(1, st("find"), stopped_by="MissingSkillArtifact", calls=[("navigate", "success")]),
        _record(2, st("find", "pick"), calls=[("pick", "failure")]),
        # Every call said success but the detectors saw no pick: not a task success.
        {**_record(3, st("find"), calls=[("pick", "success"), ("place", "success")]),
         "plan_completed": True},
    ]  # fmt: skip
    s = summarize(records)
    assert s["trials"] == 4 and s["task_success"] == 1 and s["replans"] == 4
    assert {k: v["reached"] for k, v in s["stages"].items()} == {
        "find": 4,
        "pick": 2,
        "carry": 1,
        "place": 1,
    }
    assert s["ended"] == {
        "success": 1, "MissingSkillArtifact": 1, "call failed": 1, "plan done, task not": 1
    }  # fmt: skip
    assert s["calls"]["navigate:success"] == 2 and s["calls"]["pick:failure"] == 1
    lo, hi = s["stages"]["find"]["ci95"]
    assert 0.4 < lo < 1.0 and hi == pytest.approx(1.0)
    assert "| pick | 2/4 |" in table(HALLWAY, s) and "| task | 1/4 |" in table(HALLWAY, s)
    with pytest.raises(ValueError, match="no trials"):
        summarize([])


def test_one_trial_in_the_house_writes_its_summary(tmp_path):
    artifacts = tmp_path / "artifacts"
    artifacts.mkdir()
    (artifacts / "wbc").symlink_to(REPO_ROOT / "checkpoints" / "wbc", target_is_directory=True)
    res = deploy_trials.main([HALLWAY, "--trials", "1", "--first-seed", "3", "--out", str(tmp_path / "t"),
                              "--artifacts", str(artifacts), "--video-fps", "0", "--nav-timeout-s", "8"])  # fmt: skip
    (rec,) = res["records"]
    assert rec["seed"] == 3 and not rec["success"] and rec["stopped_by"] == "MissingSkillArtifact"
    assert json.loads((tmp_path / "t" / "trials.json").read_text())["summary"]["trials"] == 1
    assert "| task | 0/1 |" in (tmp_path / "t" / "TRIALS.md").read_text()
    # notebooks/long_horizon.ipynb reads such a trials file (headless, against this one trial).
    import nbformat
    from nbclient import NotebookClient

    results = tmp_path / "results"
    results.mkdir()
    (results / "long_horizon_trash.json").write_text((tmp_path / "t" / "trials.json").read_text())
    nb = nbformat.read(REPO_ROOT / "notebooks" / "long_horizon.ipynb", as_version=4)
    import os

    os.environ["LONG_HORIZON_RESULTS"] = str(results)
    try:
        NotebookClient(nb, timeout=300, kernel_name="python3",
                       resources={"metadata": {"path": str(REPO_ROOT)}}).execute()  # fmt: skip
    finally:
        del os.environ["LONG_HORIZON_RESULTS"]
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    tables = [o["data"]["text/markdown"] for o in outputs if "text/markdown" in o.get("data", {})]
    assert len(tables) == 3 and "| trash | clean the trash in the hallway | " in tables[0]
    assert "a skill has no artifact" in tables[1]
