"""experiments/export_skill.py: a skill checkpoint folder -> an artifact that loads and runs."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

import runtime
from envs import robot
from experiments import export_skill
from runtime.skill import ArtifactSkill
from skills.act.arrays import data_spec
from skills.act.backbone import load_backbone
from skills.act.checkpoint import CheckpointWriter, make_meta
from skills.act.config import ACTConfig
from skills.act.model import init_act, make_act
from skills.act.policy import load_policy
from skills.data.episodes import read_episode
from skills.data.normalize import dataset_norm_stats
from skills.data.synthetic import write_synthetic_dataset
from skills.encoders import EncoderConfig


def _run_folder(root):
    """A run folder as train_skill.py leaves it (config.json naming the data, a checkpoint),
    with random-init params: the CLI's plumbing is under test, not training."""
    paths = write_synthetic_dataset(root / "data", n_episodes=2, length=12)
    episodes = [read_episode(p) for p in paths]
    enc_cfg = EncoderConfig.smoke("clip")
    backbone = load_backbone(enc_cfg)
    act = ACTConfig.smoke(chunk_size=4, n_action_steps=2)
    spec = data_spec(
        episodes,
        feature_dim=backbone.encoder.feature_dim,
        grid=backbone.encoder.grid,
        text_dim=backbone.text_encoder.embed_dim,
    )
    assert spec.proprio == "robot"
    params = init_act(make_act(act, spec), jax.random.key(0))
    run = root / "run"
    stats = dataset_norm_stats(episodes, proprio=spec.proprio)
    meta = make_meta(act, spec, backbone.encoder_json(), backbone.info(), stats, fps=25.0)
    writer = CheckpointWriter(run / "checkpoints", meta)
    writer.save(5, params, {})
    writer.close()
    (run / "config.json").write_text(json.dumps({"data": str(root / "data")}))
    return run, episodes


def test_cli_exports_a_loadable_skill(tmp_path, capsys):
    run, episodes = _run_folder(tmp_path)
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
