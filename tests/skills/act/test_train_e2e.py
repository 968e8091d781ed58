"""End-to-end backbone training (the ACT baseline): a tiny run trains, its backbone changes and is
stored, `load_policy` / export reproduce the training-time inference; BatchNorm calibration and
the optimizer's groups; the frozen-backbone path keeps its checkpoint layout."""

from __future__ import annotations

import dataclasses
import json

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import runtime
from runtime.skill import ArtifactSkill
from skills import export as sx
from skills.act import checkpoint as ckpt_lib
from skills.act.arrays import split_episodes
from skills.act.backbone import load_backbone
from skills.act.config import ACTConfig, ACTSpec
from skills.act.e2e_model import (
    E2EConfig,
    make_e2e_model,
    make_e2e_optimizer,
    make_predict_fn,
    optimizer_labels,
)
from skills.act.features import preprocess_images
from skills.act.frames import calibration_frames, episode_images
from skills.act.model import PolicyInputs, init_act, make_act
from skills.act.policy import SkillObservation, feature_dtype, load_policy
from skills.act.train import TrainConfig
from skills.act.trainable_backbone import (
    FROZEN,
    TRAINED,
    batchnorm_paths,
    calibrate_batchnorm,
    param_labels,
)
from skills.data.dataset import load_dataset
from skills.data.episodes import read_episode
from skills.data.proprio import episode_state
from skills.encoders import EncoderConfig, make_image_encoder, params_fingerprint
from skills.encoders.resnet import FrozenBatchNorm


def _run_dir(cfg, summary):
    return cfg.runs_dir / summary["run_dir"].split("/")[-1]


@pytest.fixture(scope="module")
def e2e_run(tmp_path_factory, train_skill):
    """`train_skill.py --preset smoke --synthetic --backbone resnet18 --no-cross-attention
    --train-backbone` into a temp folder: (cfg, run folder)."""
    root = tmp_path_factory.mktemp("skill_e2e")
    cfg = train_skill.parse_args(
        ["--preset", "smoke", "--synthetic", "--backbone", "resnet18", "--no-cross-attention"]
        + ["--train-backbone", "--e2e.backbone-lr", "5e-4", "--quiet"]
    )
    cfg = dataclasses.replace(cfg, runs_dir=root / "runs", data=root / "data")
    summary = train_skill.main(cfg)
    return cfg, _run_dir(cfg, summary)


def _rows(run_dir):
    return [json.loads(line) for line in open(run_dir / "metrics.jsonl")]


def _start_backbone(cfg):
    """The backbone the run started from: its seeded init, BN calibrated as the run did."""
    backbone = load_backbone(cfg.encoder_config, seed=cfg.backbone_seed)
    ds = load_dataset(cfg.data, images=False)
    images, kept, _ = episode_images(ds.paths, cfg.act_config.cameras, skip_corrupt=True)
    episodes = [ds.episodes[i] for i in kept]
    train_eps, _ = split_episodes(episodes, cfg.train.val_fraction)
    frames = calibration_frames(episodes, images, train_eps, cfg.e2e.calibrate_frames)
    return backbone, calibrate_batchnorm(backbone.encoder, backbone.params, frames)


def test_e2e_run_trains_and_stores_its_backbone(e2e_run):
    cfg, run = e2e_run
    assert not list(run.glob("**/feature_cache"))  # no feature cache on this path
    rows = _rows(run)
    train_loss = [r["train/loss"] for r in rows if "train/loss" in r]
    val = [r["val/l1"] for r in rows if "val/l1" in r]
    assert train_loss[-1] < 0.5 * train_loss[0], train_loss
    assert val[-1] < 0.8 * val[0], val
    assert all(r["train/step_s"] > 0 for r in rows if "train/step_s" in r)
    ckpt = ckpt_lib.load_checkpoint(run)
    assert ckpt.step == cfg.train.steps and ckpt.backbone_params is not None
    assert ckpt.backbone["trained"] is True
    assert ckpt.backbone["fingerprint"] == params_fingerprint(ckpt.backbone_params)
    meta, _ = ckpt_lib.load_meta(run)
    assert meta["e2e"]["calibrated"] is True and meta["e2e"]["backbone_lr"] == 5e-4

    backbone, start = _start_backbone(cfg)
    assert ckpt.backbone["seed"] == cfg.backbone_seed and ckpt.backbone["weights"] is None
    labels = param_labels(backbone.encoder, start)
    trained = jax.tree.leaves(jax.tree.map(lambda a, b, lab: (lab, np.abs(np.asarray(a) - b).max()),
                                           ckpt.backbone_params, start, labels))  # fmt: skip
    pairs = list(zip(trained[::2], trained[1::2], strict=True))
    moved = [d for lab, d in pairs if lab == TRAINED]
    frozen = [d for lab, d in pairs if lab == FROZEN]
    assert len(frozen) == 2 * len(batchnorm_paths(backbone.encoder, start)) > 0
    assert max(frozen) == 0.0  # BN statistics: calibrated, then never updated
    assert min(moved) > 0.0  # every conv / BN affine leaf trained
    # the calibration did set statistics (the init's are 0 / 1)
    assert not np.allclose(start["bn1"]["mean"], backbone.params["bn1"]["mean"])


def test_load_policy_reproduces_training_time_inference(e2e_run):
    cfg, run = e2e_run
    policy = load_policy(run, max_traces=1)
    assert policy.backbone.trained and feature_dtype(policy.backbone) == jnp.float32
    ckpt = ckpt_lib.load_checkpoint(run)
    model = make_e2e_model(ckpt.act, ckpt.spec, policy.backbone.encoder)
    predict = jax.jit(make_predict_fn(model))
    params = {"backbone": ckpt.backbone_params, "policy": ckpt.params}
    stats = ckpt.norm_stats
    ep = read_episode(sorted(cfg.data.glob("episode_*.hdf5"))[1])
    cams = ckpt.act.cameras
    for t in (0, 13, ep.length - 1):
        state = stats["state"].normalize(episode_state(ep.qpos[t : t + 1], ckpt.spec.proprio))
        inputs = PolicyInputs(
            state=jnp.asarray(state, jnp.float32),
            features=jnp.asarray(np.stack([ep.images[c][t] for c in cams])[None]),
        )
        actions, end_logits = predict(params, inputs)
        want_a = stats["action"].denormalize(np.asarray(actions[0]))
        obs = SkillObservation(images={c: ep.images[c][t] for c in cams}, qpos=ep.qpos[t])
        got_a, got_e = policy(obs)
        np.testing.assert_allclose(got_a, want_a, atol=1e-5, rtol=1e-5, err_msg=f"t={t}")
        np.testing.assert_allclose(got_e, jax.nn.sigmoid(end_logits[0]), atol=1e-6)
    # the policy runs the trained backbone, not a re-made init
    _, start = _start_backbone(cfg)
    assert policy.backbone.fingerprint != params_fingerprint(start)


def test_export_runs_the_trained_backbone(e2e_run, tmp_path):
    cfg, run = e2e_run
    policy = load_policy(run)
    path = sorted(cfg.data.glob("episode_*.hdf5"))[0]
    frames = sx.episode_frames(path, policy.cfg.cameras, [0, 9])
    sx.export_skill(policy, tmp_path / "art", frames, name="act-e2e")
    skill = ArtifactSkill(runtime.load(tmp_path / "art"), [])
    ep = read_episode(sorted(cfg.data.glob("episode_*.hdf5"))[2])
    for t in (3, 20):
        obs = {c: ep.images[c][t] for c in policy.cfg.cameras}
        want_a, want_e = policy({"images": obs, "qpos": ep.qpos[t]})
        state = episode_state(ep.qpos[t : t + 1], policy.spec.proprio)[0]
        got_a, got_e = skill.predict(obs, state)
        np.testing.assert_allclose(got_a, want_a, atol=1e-5, rtol=1e-5)
        np.testing.assert_allclose(got_e, want_e, atol=1e-5)


def test_resume_continues_the_e2e_run(e2e_run, train_skill):
    cfg, run = e2e_run
    before = ckpt_lib.load_checkpoint(run)
    more = dataclasses.replace(
        cfg, resume=run, train=dataclasses.replace(cfg.train, steps=cfg.train.steps + 10)
    )
    out = train_skill.main(more)
    assert out["steps"] == cfg.train.steps + 10
    after = ckpt_lib.load_checkpoint(run)
    assert after.step == cfg.train.steps + 10
    assert after.backbone["fingerprint"] != before.backbone["fingerprint"]
    np.testing.assert_array_equal(  # frozen statistics survive the resume
        after.backbone_params["bn1"]["var"], before.backbone_params["bn1"]["var"]
    )


def test_frozen_backbone_run_keeps_its_layout(smoke_run):
    """A frozen-backbone checkpoint stores no backbone and reloads it from its record, as before."""
    cfg, summary = smoke_run
    run = _run_dir(cfg, summary)
    ckpt = ckpt_lib.load_checkpoint(run)
    assert ckpt.backbone_params is None
    assert set(ckpt.backbone) == {"fingerprint", "weights", "seed"}
    meta, _ = ckpt_lib.load_meta(run)
    assert "e2e" not in meta
    policy = load_policy(run)
    assert not policy.backbone.trained and feature_dtype(policy.backbone) == jnp.float16
    assert policy.backbone.info() == ckpt.backbone


def test_batchnorm_calibration_normalises_every_layer():
    encoder = make_image_encoder(EncoderConfig.smoke("resnet18"))
    params = encoder.init(jax.random.key(1))
    images = np.random.default_rng(0).integers(0, 255, (24, 40, 40, 3), dtype=np.uint8)
    calibrated = calibrate_batchnorm(encoder, params, images)
    assert params["bn1"]["mean"].sum() == 0  # the input tree is not modified

    @jax.jit
    def bn_outputs(p, im):  # every BN's output in the frozen forward
        outputs = {}

        def record(next_fun, args, kwargs, context):
            out = next_fun(*args, **kwargs)
            if isinstance(context.module, FrozenBatchNorm):
                outputs[context.module.path] = out
            return out

        with nn.intercept_methods(record):
            encoder(p, preprocess_images(im, encoder.cfg.image_size))
        return outputs

    outputs = bn_outputs(calibrated, jnp.asarray(images))
    assert len(outputs) == len(batchnorm_paths(encoder, params)) == 12
    for path, out in outputs.items():  # scale 1, bias 0 at init: the output is standardised
        np.testing.assert_allclose(out.mean((0, 1, 2)), 0.0, atol=1e-4, err_msg=str(path))
        np.testing.assert_allclose(out.var((0, 1, 2)), 1.0, atol=1e-3, err_msg=str(path))
    # ViTs have no BN: nothing to calibrate, and CLIP's text tower is never trained
    clip = make_image_encoder(EncoderConfig.smoke("clip"))
    clip_params = clip.init(jax.random.key(0))
    assert calibrate_batchnorm(clip, clip_params, images[:2]) is clip_params
    labels = param_labels(clip, clip_params)
    assert set(jax.tree.leaves(labels["text"])) == {FROZEN} and labels["logit_scale"] == FROZEN
    assert set(jax.tree.leaves(labels["visual"])) == {TRAINED}


def test_optimizer_groups_and_backbone_lr():
    """Adam's first step moves every leaf by about its group's lr; frozen leaves do not move."""
    encoder = make_image_encoder(EncoderConfig.smoke("resnet18"))
    act_cfg = ACTConfig.smoke(cross_attention=False)
    spec = ACTSpec(state_dim=4, action_dim=3, feature_dim=encoder.feature_dim, grid=encoder.grid)
    model = make_e2e_model(act_cfg, spec, encoder)
    params = {
        "backbone": encoder.init(jax.random.key(0)),
        "policy": init_act(make_act(act_cfg, spec), jax.random.key(1)),
    }
    train = TrainConfig(lr=1e-3, weight_decay=0.0)
    opt = make_e2e_optimizer(train, E2EConfig(backbone_lr=1e-5), optimizer_labels(model))
    grads = jax.tree.map(jnp.ones_like, params)
    updates = jax.jit(lambda g, p: opt.update(g, opt.init(p), p)[0])(grads, params)
    top = lambda tree: max(float(jnp.abs(x).max()) for x in jax.tree.leaves(tree))  # noqa: E731
    np.testing.assert_allclose(top(updates["policy"]), 1e-3, rtol=1e-3)
    np.testing.assert_allclose(top(updates["backbone"]["conv1"]), 1e-5, rtol=1e-3)
    assert top(updates["backbone"]["bn1"]["mean"]) == 0.0
    assert top(updates["backbone"]["layer1_0"]["bn2"]["var"]) == 0.0
    np.testing.assert_allclose(top(updates["backbone"]["bn1"]["scale"]), 1e-5, rtol=1e-3)
    assert model.frozen and all(p[-1] in ("mean", "var") for p in model.frozen)


def test_cli_flags(train_skill):
    cfg = train_skill.parse_args(
        ["--backbone", "resnet18", "--no-cross-attention", "--train-backbone"]
        + ["--e2e.backbone-lr", "1e-6", "--e2e.calibrate-frames", "64"]
    )
    assert cfg.train_backbone and cfg.e2e == E2EConfig(backbone_lr=1e-6, calibrate_frames=64)
    assert train_skill.TrainSkillConfig.from_json(cfg.to_json()) == cfg
    old = {k: v for k, v in cfg.to_json().items() if k != "e2e"}  # a run from before the field
    assert train_skill.TrainSkillConfig.from_json(old).e2e == E2EConfig()
    with pytest.raises(ValueError, match="no-cross-attention"):
        train_skill.TrainSkillConfig(backbone="clip", train_backbone=True)
    with pytest.raises(ValueError, match="backbone_lr"):
        E2EConfig(backbone_lr=0.0)
    cpu = train_skill.parse_args(["--preset", "cpu-e2e", "--data", "d"])
    assert cpu.train_backbone and cpu.encoder_config.image_size == 64
    assert cpu.encoder_config.variant == "18" and not cpu.cross_attention
