"""experiments/deploy.py: the CLI, and short deploy runs in the house on CPU (WBC in the loop)."""

import json

import pytest

from experiments import deploy
from experiments.cli import REPO_ROOT

HALLWAY = "clean the trash in the hallway"


def test_cli_defaults_and_checks():
    cfg = deploy.parse_args([HALLWAY, "--scene", "house", "--driver", "stub"])
    assert (cfg.world.driver, cfg.house.task, cfg.world.wbc) == ("stub", "trash", "auto")
    assert deploy.parse_args(["put the book on the top shelf"]).house.task == "shelf"
    assert deploy.parse_args([HALLWAY, "--task", "shelf"]).house.task == "shelf"
    # "-": each house seed's own task sentence, which needs the task named.
    assert deploy.parse_args(["-", "--task", "shelf"]).house.task == "shelf"
    with pytest.raises(ValueError, match="needs --task"):
        deploy.parse_args(["-"])
    assert (cfg.world.artifacts / "wbc").is_dir()  # the shipped checkpoints, from any folder
    for bad in (["--driver", "udp"], ["--scene", "kitchen"], ["--wbc", "x"], ["--task", "door"]):
        with pytest.raises(ValueError):
            deploy.parse_args([HALLWAY, *bad])


def run(tmp_path, *flags):
    # The shipped WBC artifact and no skills/: the exported WBC walks, every learned skill is missing.
    artifacts = tmp_path / "artifacts"
    artifacts.mkdir()
    (artifacts / "wbc").symlink_to(REPO_ROOT / "checkpoints" / "wbc", target_is_directory=True)
    argv = [HALLWAY, "--artifacts", str(artifacts), "--out-dir", str(tmp_path / "runs"),
            "--video-fps", "0", "--nav-timeout-s", "8", *flags]  # fmt: skip
    out = deploy.run(deploy.parse_args(argv))
    saved = json.loads(
        (tmp_path / "runs" / out["run_dir"].split("/")[-1] / "outcome.json").read_text()
    )
    assert saved["calls"] == out["calls"] and saved["wbc"] == {
        "path": "artifact",
        "source": str(artifacts / "wbc" / "artifact"),
    }
    return out, artifacts


def detector_lines(out):
    from pathlib import Path

    lines = (Path(out["run_dir"]) / "detectors.jsonl").read_text().splitlines()
    return [json.loads(x) for x in lines]


def test_the_run_stops_at_the_learned_skill_without_artifact(tmp_path):
    """Over the Unitree stub: B1/Z1 packets on loopback UDP to the fake robot in the house."""
    out, artifacts = run(tmp_path, "--start", "hallway/trash", "--driver", "stub")
    assert out["driver"] == "stub"
    (call,) = out["calls"]
    assert (call["skill"], call["status"], call["waypoint"]) == ("pick", "missing", "hallway/trash")
    assert call["args"] == {"object": "soda can"}
    path = artifacts / "skills" / "pick" / "manifest.json"
    assert out["reason"] == f"no artifact for skill 'pick': looked for {path}"
    assert out["stopped_by"] == "MissingSkillArtifact" and not out["success"]
    assert out["exit_code"] == 1 and out["safety_mode"] == "POLICY"
    lines = detector_lines(out)
    assert lines[0]["mode"] == "STAND_UP" and lines[-1]["mode"] == "POLICY"
    assert out["detectors"]["latched"] == {
        "find": True,
        "pick": False,
        "carry": False,
        "place": False,
    }


def test_the_run_navigates_through_the_wbc_first_and_never_fakes_success(tmp_path):
    out, _ = run(tmp_path)
    first = out["calls"][0]
    assert (first["skill"], first["waypoint"]) == ("navigate", "hallway/trash")
    assert first["status"] in ("success", "failure", "timeout") and first["duration_s"] > 0.5
    assert out["plan"]["calls"][0]["target"] == "hallway/trash"
    assert not out["success"] and out["exit_code"] == 1
    if first["status"] == "success":  # the WBC reached the trash: the pick stops the run
        assert out["calls"][-1]["status"] == "missing" and "pick" in out["reason"]
    elif out["stopped_by"] == "SafetyStop":  # safety damped the robot: stop, no retries
        assert len(out["calls"]) == 1 and out["safety_mode"] == "DAMPING"
        assert "safety: " in first["reason"] and "in damping" in out["reason"]
    else:  # navigation failed on its own: retried, then replanned, as the executor does
        assert "navigate() @ hallway/trash failed" in out["reason"] and out["replans"]
    lines = detector_lines(out)
    moved = [line["base"][0] for line in lines]
    assert max(moved) - min(moved) > 0.0 and lines[-1]["t"] == pytest.approx(
        out["sim_seconds"], abs=0.1
    )
