"""skills.export: a CLIP-ACT skill -> artifact -> `runtime.load` -> the same chunks as the
training-time `SkillPolicy` on every frame of a recorded episode, through the deploy path
(`runtime.skill.ArtifactSkill`: camera_input, the artifact's tokenizer and text tower)."""

from __future__ import annotations

import dataclasses
import json
import types

import jax
import numpy as np
import pytest

import runtime
from envs import robot
from runtime.robot_io import RobotState
from runtime.skill import SKILL_FILE, ArtifactSkill
from runtime.tokenizer import VOCAB_FILE
from skills import export as sx
from skills.act.arrays import data_spec
from skills.act.backbone import load_backbone
from skills.act.config import ACTConfig
from skills.act.model import init_act, make_act
from skills.act.policy import SkillPolicy, SkillRunner
from skills.data.episodes import read_episode
from skills.data.normalize import dataset_norm_stats
from skills.data.synthetic import write_synthetic_dataset
from skills.encoders import EncoderConfig

PARITY = 1e-5


def make_policy(episodes, act_cfg: ACTConfig, seed: int = 0) -> SkillPolicy:
    """A random-init CLIP-ACT policy on the smoke CLIP backbone, normalised on `episodes`."""
    backbone = load_backbone(EncoderConfig.smoke("clip"))
    spec = data_spec(
        episodes,
        feature_dim=backbone.encoder.feature_dim,
        grid=backbone.encoder.grid,
        text_dim=backbone.text_encoder.embed_dim,
    )
    params = init_act(make_act(act_cfg, spec), jax.random.key(seed))
    return SkillPolicy(
        act_cfg=act_cfg,
        spec=spec,
        params=params,
        norm_stats=dataset_norm_stats(episodes, proprio=spec.proprio),
        backbone=backbone,
        fps=episodes[0].fps,
    )


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("skill_export")
    paths = write_synthetic_dataset(root / "data", n_episodes=2, length=16)
    episodes = [read_episode(p) for p in paths]
    policy = make_policy(episodes, ACTConfig.smoke(temporal_ensemble_coeff=0.01, n_action_steps=1))
    frames = sx.episode_frames(paths[0], policy.cfg.cameras, [0, 7, 15])
    manifest = sx.export_skill(policy, root / "art", frames, name="reach")
    return policy, episodes, runtime.load(root / "art"), manifest  # one load: one compile


def _obs(ep, t):
    return {c: ep.images[c][t] for c in ep.cameras}


def _state(qpos) -> RobotState:
    """What a driver reports at this recorded qpos (robot_io order: legs, then arm)."""
    z = np.zeros(18)
    return RobotState(
        joint_pos=qpos[7:25], joint_vel=z, joint_tau=z, gripper_pos=float(qpos[25]),
        base_quat=qpos[3:7], base_gyro=np.zeros(3), base_acc=np.zeros(3),
        foot_contact=np.ones(4, bool), stamp=0.0, tick=0, base_pos=qpos[:3],
    )  # fmt: skip


def test_loaded_artifact_matches_skill_policy_on_every_frame(exported):
    policy, episodes, art, _ = exported
    skill = ArtifactSkill(art, ["blue box"])
    ep = episodes[1]  # not the episode of the golden frames
    for t in range(ep.length):
        want_a, want_e = policy({"images": _obs(ep, t), "qpos": ep.qpos[t]}, ["blue box"])
        got_a, got_e = skill.predict(_obs(ep, t), skill.proprio(_state(ep.qpos[t])))
        np.testing.assert_allclose(got_a, want_a, atol=PARITY, rtol=PARITY, err_msg=f"t={t}")
        np.testing.assert_allclose(got_e, want_e, atol=PARITY, rtol=PARITY, err_msg=f"t={t}")


def test_symbolic_batch_equals_per_frame(exported):
    policy, episodes, art, _ = exported
    ep = episodes[1]
    t = np.arange(0, ep.length, 5)
    emb = policy.backbone.text_embeddings(["red ball"])[None]
    out = art(
        {
            **{f"image/{c}": ep.images[c][t].astype(np.float32) / 255.0 for c in ep.cameras},
            "proprio": robot.proprio_from_qpos(ep.qpos[t]).astype(np.float32),
            "text_emb": np.repeat(emb, len(t), 0).astype(np.float32),
        }
    )
    assert out["actions"].shape == (len(t), policy.cfg.chunk_size, policy.spec.action_dim)
    for row, ti in enumerate(t):
        want_a, want_e = policy({"images": _obs(ep, ti), "qpos": ep.qpos[ti]}, ["red ball"])
        np.testing.assert_allclose(out["actions"][row], want_a, atol=PARITY, rtol=PARITY)
        np.testing.assert_allclose(out["end_prob"][row], want_e, atol=PARITY, rtol=PARITY)


def test_deploy_runner_matches_skill_runner(exported):
    """Ensembling and the end rule at deploy give the training-side runner's actions and stops."""
    policy, episodes, art, _ = exported
    ours = ArtifactSkill(art, "red ball")
    theirs = SkillRunner(policy, "red ball")
    ep = episodes[0]
    for t in range(ep.length):
        a, e, s = ours.step(_obs(ep, t), ours.proprio(_state(ep.qpos[t])))
        wa, we, ws = theirs.step({"images": _obs(ep, t), "qpos": ep.qpos[t]})
        np.testing.assert_allclose(a, wa, atol=PARITY, rtol=PARITY)
        assert e == pytest.approx(we, abs=PARITY) and s == ws


def test_text_tower_at_deploy_matches_the_backbone(exported):
    policy, _, art, _ = exported
    skill = ArtifactSkill(art)
    words = ["soda can", "trash bin", "red ball", "the blue box on the shelf", "Plüschtier"]
    np.testing.assert_allclose(
        skill.text_embeddings(words), policy.backbone.text_embeddings(words), atol=1e-5, rtol=1e-5
    )


def test_manifest_describes_the_skill(exported):
    policy, episodes, art, m = exported
    cfg = policy.cfg
    assert m == art.manifest
    assert (m.kind, m.name, m.entry) == ("skill", "reach", "chunk")
    assert m.build.platforms == ("cpu", "cuda") and len(m.build.git_commit) == 40
    h, w = episodes[0].images["head"].shape[1:3]
    assert [(c.name, c.height, c.width, c.mean, c.std) for c in m.cameras] == [
        (name, h, w, (0.0,) * 3, (1.0,) * 3) for name in cfg.cameras
    ]
    c = m.chunking
    assert (c.chunk_size, c.action_steps, c.ensemble_coeff) == (8, 1, 0.01)
    assert (c.end_threshold, c.end_consecutive) == (cfg.end_tau, cfg.end_window)
    ins = {t.name: t.shape for t in m.functions["chunk"].inputs}
    assert ins == {
        "image/head": ("B", h, w, 3),
        "image/wrist": ("B", h, w, 3),
        "proprio": ("B", policy.spec.state_dim),
        "text_emb": ("B", cfg.n_texts, policy.spec.text_dim),
    }
    outs = {t.name: t.shape for t in m.functions["chunk"].outputs}
    assert outs == {"actions": ("B", 8, policy.spec.action_dim), "end_prob": ("B", 8)}
    assert {t.name: t.shape for t in m.functions["text"].inputs} == {"tokens": ("B", 77)}
    assert {VOCAB_FILE, "chunk.safetensors", "text.safetensors", "chunk.golden.npz"} <= set(m.files)
    params = {t.name for t in m.functions["chunk"].params}
    assert "norm/state_mean" in params and any(p.startswith("image/visual/") for p in params)
    assert not any(p.startswith("image/text/") for p in params)  # the text tower is its own fn
    assert policy.spec.proprio == "robot" and policy.spec.state_dim == robot.PROPRIO_SIZE
    info = json.loads((art.directory / SKILL_FILE).read_text())
    assert info == {"proprio": "robot", "qpos_dim": 27, "state_dim": 22, "fps": 25.0}
    assert SKILL_FILE in m.files and ArtifactSkill(art).fps == 25.0
    gold = np.load(art.directory / "chunk.golden.npz")
    np.testing.assert_allclose(
        gold["in/proprio"], robot.proprio_from_qpos(episodes[0].qpos[[0, 7, 15]]), atol=1e-6
    )
    assert gold["in/proprio"].shape == (
        3,
        22,
    ) and m.build.config_hash == runtime.artifact.config_hash(sx.skill_config(policy))


def test_golden_pairs_are_the_training_time_policy(exported):
    """What every load re-checks is `SkillPolicy` on recorded frames, not the exporter's trace."""
    policy, episodes, art, _ = exported
    gold = np.load(art.directory / "chunk.golden.npz")
    ep = episodes[0]
    for row, t in enumerate([0, 7, 15]):
        np.testing.assert_array_equal(
            gold["in/image/head"][row], ep.images["head"][t] / np.float32(255)
        )
        want_a, want_e = policy({"images": _obs(ep, t), "qpos": ep.qpos[t]}, list(ep.task_texts))
        np.testing.assert_array_equal(gold["out/actions"][row], want_a)
        np.testing.assert_array_equal(gold["out/end_prob"][row], want_e)


def test_every_matmul_is_pinned_to_full_precision(exported):
    # Without it an NVIDIA GPU runs float32 dots as TF32 and misses the golden pairs (5e-4 on
    # an H100 for a CLIP B/16 skill), and the artifact does not load there.
    _, _, art, _ = exported
    for name, fn in art.functions.items():
        ops = [ln for ln in fn.exported.mlir_module().splitlines()
               if "stablehlo.dot_general" in ln or "stablehlo.convolution" in ln]  # fmt: skip
        assert ops, name
        assert [op.strip()[:160] for op in ops if "HIGHEST" not in op] == [], name


def test_a_privileged_policy_is_refused(exported, tmp_path):
    policy, _, _, _ = exported
    spec = dataclasses.replace(policy.spec, state_dim=robot.PROPRIO_SIZE + 3, proprio="privileged")
    frames = sx.Frames(images={}, qpos=np.zeros((1, 30), np.float32), texts=())
    with pytest.raises(ValueError, match="cannot deploy"):
        sx.export_skill(types.SimpleNamespace(spec=spec, cfg=policy.cfg), tmp_path / "art", frames)
    assert not (tmp_path / "art").exists()
