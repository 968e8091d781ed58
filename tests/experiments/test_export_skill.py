"""experiments/export_skill.py: a skill checkpoint folder -> an artifact that loads and runs."""

from __future__ import annotations

import numpy as np
import pytest

import runtime
from envs import robot
from experiments import export_skill
from runtime.skill import ArtifactSkill
from skills.act.policy import load_policy


def test_cli_exports_a_loadable_skill(tmp_path, capsys, smoke_skill_run):
    run, episodes = smoke_skill_run(tmp_path)
    args = export_skill.parse_args(
        [str(run), "--out", str(tmp_path / "art"), "--golden-frames", "3"]
    )
    summary = export_skill.main(args)
    assert summary["functions"] == ["chunk", "text"] and summary["golden_frames"] == [0, 6, 11]
    assert summary["chunking"]["action_steps"] == 2 and summary["cameras"][0] == ("head", 32, 32)
    art = runtime.load(tmp_path / "art")
    assert art.manifest.name == "run"
    policy = load_policy(run)
    ep = episodes[1]
    obs = {c: ep.images[c][4] for c in ep.cameras}
    want, want_end = policy({"images": obs, "qpos": ep.qpos[4]}, ["red ball"])
    skill = ArtifactSkill(art, "red ball")
    assert (skill.proprio_kind, skill.fps, skill.hold_steps(50.0)) == ("robot", 25.0, 2)
    got, got_end = skill.predict(obs, robot.proprio_from_qpos(ep.qpos[4]))
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=1e-5)
    np.testing.assert_allclose(got_end, want_end, atol=1e-5, rtol=1e-5)


def test_cli_errors(tmp_path):
    with pytest.raises(ValueError, match="golden-frames"):
        export_skill.parse_args(
            [str(tmp_path), "--out", str(tmp_path / "o"), "--golden-frames", "0"]
        )
    with pytest.raises(FileNotFoundError, match="give --episode"):
        export_skill.default_episode(tmp_path)
