"""A tiny collection run writes readable episodes with correct `end` labels; a truncated episode
file is rejected with a clear error; the contact sheet and summary exist."""

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from envs.scenes import make_scene  # noqa: E402
from experiments.cli import ControllerArgs  # noqa: E402
from experiments.collect_demos import CollectConfig, collect, main  # noqa: E402
from skills.data.episodes import END_FRAMES, EpisodeFormatError, read_episode  # noqa: E402
from skills.data.texts import skill_request  # noqa: E402
from skills.registry import PICK  # noqa: E402
from wbc.command import COMMAND_SIZE  # noqa: E402


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    out = tmp_path_factory.mktemp("demos")
    # The decoupled baseline: the file layout is the point here, not the learned policy (the WBC
    # is the default; its forward pass runs in tests/wbc/test_controller.py).
    cfg = CollectConfig(task="tabletop_grasp", episodes=2, split="id", out=out, image_size=32,
                        record_hz=10.0, sheet_episodes=2, progress=False,
                        control=ControllerArgs(controller="decoupled"))  # fmt: skip
    return out, collect(cfg)


def test_tiny_collection_writes_readable_episodes(collected):
    out, summary = collected
    assert summary["episodes_written"] == 2 and summary["frames"] > 0
    assert 0.0 <= summary["expert_success_rate"] <= 1.0
    assert json.loads((out / "summary.json").read_text()) == summary
    assert (out / "contact_sheet.png").stat().st_size > 0
    for i in range(2):
        ep = read_episode(out / f"episode_{i}.hdf5")
        T = ep.length
        assert ep.task == "tabletop_grasp" and ep.split == "id" and ep.seed == i
        assert ep.qpos.shape == (T, 27) and ep.qvel.shape == (T, 26)
        assert ep.action.shape == (T, COMMAND_SIZE) and np.array_equal(ep.command, ep.action)
        assert set(ep.images) == {"head", "wrist"} and ep.images["head"].shape == (T, 32, 32, 3)
        expected_end = np.zeros(T, np.uint8)
        expected_end[-END_FRAMES:] = 1
        np.testing.assert_array_equal(ep.end, expected_end)
        # the planner's words for pick(object=...), as the deploy request passes them
        scene = make_scene("tabletop_grasp")
        v = scene.sample(i, "id")
        assert (
            ep.task_texts
            == skill_request("tabletop_grasp", v).texts(PICK)
            == (v.obj(v.target).label,)
        )
        # The commanded gripper closes at some point (the expert grasps).
        assert ep.action[:, -1].max() == 1.0


def test_truncated_episode_is_rejected(collected, tmp_path):
    out, _ = collected
    data = (out / "episode_0.hdf5").read_bytes()
    bad = tmp_path / "episode_0.hdf5"
    bad.write_bytes(data[: len(data) // 3])
    with pytest.raises(EpisodeFormatError, match="episode_0.hdf5"):
        read_episode(bad)


def test_cli_flags_build_the_config(monkeypatch, tmp_path):
    """The flags are `CollectConfig`'s fields and `ControllerArgs`'; the run gets that config."""
    seen = []
    summary = dict(episodes_written=0, episodes_run=3, expert_success_rate=0.0, frames=0,
                   disk_mb=0.0, wall_s=0.0, out=str(tmp_path))  # fmt: skip
    monkeypatch.setattr(
        "experiments.collect_demos.collect", lambda cfg: seen.append(cfg) or summary
    )
    argv = ["--task", "door_open", "--split", "ood", "--episodes", "3", "--out", str(tmp_path)]
    argv += ["--controller", "decoupled", "--no-progress", "--only-success"]
    assert main(argv) == summary
    (cfg,) = seen
    assert (cfg.task, cfg.split, cfg.episodes, cfg.out) == ("door_open", "ood", 3, tmp_path)
    assert cfg.control == ControllerArgs(controller="decoupled")
    assert not cfg.progress and cfg.only_success
    with pytest.raises(ValueError, match="unknown task"):
        main(["--task", "no_such_scene"])


def test_wall_budget_stops_starting_episodes(tmp_path):
    """`--max-minutes`: no episode starts after the budget; the summary counts those that ran."""
    cfg = CollectConfig(task="tabletop_grasp", episodes=5, split="id", out=tmp_path, image_size=32,
                        record_hz=10.0, sheet_episodes=1, progress=False, max_minutes=1e-6,
                        control=ControllerArgs(controller="decoupled"))  # fmt: skip
    summary = collect(cfg)
    assert summary["episodes_run"] <= 1 and summary["episodes_run"] < cfg.episodes
    assert (
        json.loads((tmp_path / "summary.json").read_text())["episodes_run"]
        == summary["episodes_run"]
    )
    with pytest.raises(ValueError, match="max_minutes must be > 0"):
        CollectConfig(max_minutes=0.0)
