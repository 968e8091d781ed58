"""Training: the smoke preset end to end, overfitting, feature cache, checkpoints, resume."""

from __future__ import annotations

import dataclasses
import json
import shutil

import jax
import numpy as np
import pytest

from skills.act import checkpoint as ckpt_lib
from skills.act.arrays import data_spec, episode_texts, make_train_arrays, split_episodes
from skills.act.backbone import load_backbone
from skills.act.config import ACTConfig, ACTSpec
from skills.act.features import build_feature_cache, cache_key
from skills.act.model import init_act, make_act
from skills.act.train import TrainConfig, _optimizer_key, compiled_steps, fit, make_optimizer
from skills.data.dataset import load_dataset
from skills.data.normalize import dataset_norm_stats
from skills.data.synthetic import write_synthetic_dataset
from skills.encoders import EncoderConfig


def _rows(run_dir):
    return [json.loads(line) for line in open(run_dir / "metrics.jsonl")]


def test_smoke_preset_end_to_end(smoke_run):
    cfg, summary = smoke_run
    run = cfg.runs_dir / summary["run_dir"].split("/")[-1]
    assert run.is_dir()
    for name in ("config.json", "metrics.jsonl", "loss.png"):
        assert (run / name).stat().st_size > 0, name
    assert list((run / "tb").glob("events.out.tfevents.*"))
    assert (run / "loss.png").read_bytes()[:4] == b"\x89PNG"
    assert ckpt_lib.latest_step(run) == cfg.train.steps
    rows = _rows(run)
    val = [r["val/l1"] for r in rows if "val/l1" in r]
    assert rows[0]["step"] == 0 and len(val) >= 3
    assert val[-1] < 0.8 * val[0], val
    train_loss = [r["train/loss"] for r in rows if "train/loss" in r]
    assert train_loss[-1] < 0.5 * train_loss[0]
    assert all(np.isfinite(r["train/loss"]) for r in rows if "train/loss" in r)


def test_feature_cache_key_and_reuse(smoke_run):
    cfg, _ = smoke_run
    ds = load_dataset(cfg.data, images=False)
    backbone = load_backbone(cfg.encoder_config, seed=cfg.backbone_seed)
    kw = dict(
        encoder=backbone.encoder,
        enc_params=backbone.params,
        encoder_cfg=backbone.encoder_json(),
        fingerprint=backbone.fingerprint,
        cameras=("head", "wrist"),
        cache_root=cfg.cache_dir,
    )
    cache, built = build_feature_cache(ds.paths, **kw)
    assert not built and cache.features.shape == (sum(e.length for e in ds.episodes), 2, 4, 4, 32)
    assert cache.features.dtype == np.float16
    base, _ = cache_key(backbone.encoder_json(), backbone.fingerprint, "d", ("head", "wrist"))
    enc = backbone.encoder_json()
    for other in (
        cache_key(enc, "other-weights", "d", ("head", "wrist")),
        cache_key({**enc, "image_size": 32}, backbone.fingerprint, "d", ("head", "wrist")),
        cache_key(enc, backbone.fingerprint, "other-data", ("head", "wrist")),
        cache_key(enc, backbone.fingerprint, "d", ("head",)),
    ):
        assert other[0] != base
    # The cached map of a frame equals the backbone on that frame.
    from skills.act.features import jitted_feature_fn
    from skills.data.episodes import read_episode

    ep = read_episode(ds.paths[1])
    frame = np.asarray(
        jitted_feature_fn(backbone.encoder)(backbone.params, ep.images["wrist"][3:4])
    )
    row = ds.episodes[0].length + 3
    np.testing.assert_allclose(cache.features[row, 1], frame[0], rtol=2e-3, atol=2e-3)


def test_overfit_and_checkpoint_round_trip(smoke_run, tmp_path):
    """A tiny ACT overfits 2 short synthetic demos (deployed-policy L1 drops > 10x)."""
    cfg, _ = smoke_run
    data_dir = tmp_path / "tiny"
    write_synthetic_dataset(data_dir, n_episodes=2, length=12, seed=5)
    ds = load_dataset(data_dir, images=False)
    episodes = list(ds.episodes)
    backbone = load_backbone(cfg.encoder_config, seed=cfg.backbone_seed)
    cache, _ = backbone.feature_cache(
        ds.paths, cameras=("head", "wrist"), cache_root=tmp_path / "cache"
    )
    act_cfg = cfg.act_config  # the smoke policy: its train step is already compiled
    spec = ACTSpec(
        state_dim=22, action_dim=11, feature_dim=32, grid=(4, 4), text_dim=32, proprio="robot"
    )
    assert data_spec(episodes, feature_dim=32, grid=(4, 4), text_dim=32) == spec
    stats = dataset_norm_stats(episodes, proprio="robot")
    text = np.stack([backbone.text_embeddings(t) for t in episode_texts(episodes, 1)])
    arrays = make_train_arrays(episodes, cache.features, stats, text, proprio="robot")
    model = make_act(act_cfg, spec)
    params = init_act(model, jax.random.key(0))
    train_cfg = dataclasses.replace(
        TrainConfig.smoke(), steps=500, log_every=50, val_every=250, ckpt_every=250
    )
    meta = ckpt_lib.make_meta(
        act_cfg, spec, backbone.encoder_json(), backbone.info(), stats, fps=ds.fps
    )
    run = tmp_path / "run"
    run.mkdir()
    state, rows = fit(
        model=model,
        act_cfg=act_cfg,
        cfg=train_cfg,
        arrays=arrays,
        lengths=[12, 12],
        train_eps=[0, 1],
        val_eps=[0, 1],
        params=params,
        run_dir=run,
        meta=meta,
        quiet=True,
    )
    val = [r["val/l1"] for r in rows if "val/l1" in r]
    assert val[-1] < val[0] / 10, val
    train = [r["train/loss"] for r in rows if "train/loss" in r]
    assert train[-1] < train[0] / 10, train

    # Round trip: params, configs, stats and optimizer state come back exactly.
    back = ckpt_lib.load_checkpoint(run)
    assert back.step == 500 and back.act == act_cfg and back.spec == spec and back.fps == 25.0
    assert back.backbone == backbone.info() and back.encoder == backbone.encoder_json()
    for k in ("state", "action"):
        np.testing.assert_array_equal(back.norm_stats[k].std, stats[k].std)
    jax.tree.map(np.testing.assert_array_equal, back.params, state.params)
    target = {"params": params, "opt_state": make_optimizer(train_cfg).init(params), "step": 0}
    resumed = ckpt_lib.load_checkpoint(run, target=target)
    jax.tree.map(np.testing.assert_array_equal, resumed.opt_state, state.opt_state)
    assert ckpt_lib.latest_step(run) == 500 and ckpt_lib.load_meta(run, 250)[1] == 250

    # Clear errors for missing / mismatched checkpoints.
    with pytest.raises(ckpt_lib.CheckpointError, match="no checkpoint folder"):
        ckpt_lib.load_checkpoint(tmp_path / "nowhere")
    with pytest.raises(ckpt_lib.CheckpointError, match="step 7.*250, 500"):
        ckpt_lib.load_checkpoint(run, step=7)
    other = make_act(dataclasses.replace(act_cfg, d_model=16), spec)
    other_params = jax.eval_shape(lambda k: init_act(other, k), jax.random.key(0))
    with pytest.raises(ckpt_lib.CheckpointError, match="img_proj.*\\(32, 32\\) != expected"):
        ckpt_lib.check_params_match(back.params, other_params, "test")
    bad_target = {**target, "params": jax.tree.map(lambda x: np.zeros(x.shape), other_params)}
    with pytest.raises(ckpt_lib.CheckpointError, match="cannot restore"):
        ckpt_lib.load_checkpoint(run, target=bad_target)
    w = ckpt_lib.CheckpointWriter(tmp_path / "foreign", {"format": "something-else"})
    w.save(1, params, None)
    w.close()
    with pytest.raises(ckpt_lib.CheckpointError, match="not a wildlma-skill-act checkpoint"):
        ckpt_lib.load_checkpoint(tmp_path / "foreign")


def test_resume(smoke_run, tmp_path, train_skill):
    cfg, summary = smoke_run
    src = cfg.runs_dir / summary["run_dir"].split("/")[-1]
    run = tmp_path / src.name
    shutil.copytree(src, run)
    more = dataclasses.replace(
        cfg, resume=run, train=dataclasses.replace(cfg.train, steps=cfg.train.steps + 20)
    )
    spec = ACTSpec(
        state_dim=22, action_dim=11, feature_dim=32, grid=(4, 4), text_dim=32, proprio="robot"
    )
    step, evaluate = compiled_steps(cfg.act_config, spec, _optimizer_key(cfg.train), True)
    compiled = step._cache_size(), evaluate._cache_size()
    out = train_skill.main(more)
    # Resuming reused the smoke run's compiled train / eval steps (restored state included).
    assert (step._cache_size(), evaluate._cache_size()) == compiled
    assert out["run_dir"] == str(run)
    assert ckpt_lib.latest_step(run) == cfg.train.steps + 20
    steps = [r["step"] for r in _rows(run)]
    assert steps.count(0) == 1 and max(steps) == cfg.train.steps + 20  # appended, not restarted
    with pytest.raises(ckpt_lib.CheckpointError, match="no config.json"):
        train_skill.main(dataclasses.replace(cfg, resume=tmp_path / "empty"))


def test_wall_budget_stops_with_a_checkpoint(smoke_run, tmp_path, train_skill):
    """`--train.max-minutes`: the step reached when the budget runs out is validated and
    checkpointed, and the summary says how far it got."""
    cfg, summary = smoke_run
    run = tmp_path / "budget"
    shutil.copytree(cfg.runs_dir / summary["run_dir"].split("/")[-1], run)
    budget = dataclasses.replace(cfg.train, steps=cfg.train.steps + 100_000, max_minutes=1e-4)
    out = train_skill.main(dataclasses.replace(cfg, resume=run, train=budget))
    done = out["steps_done"]
    assert cfg.train.steps < done < cfg.train.steps + 100_000
    assert ckpt_lib.latest_step(run) == done
    last = _rows(run)[-1]
    assert last["step"] == done and "val/l1" in last and "train/loss" in last
    with pytest.raises(ValueError, match="max_minutes must be > 0"):
        TrainConfig(max_minutes=0.0)


def test_split_and_texts():
    from skills.data.synthetic import make_synthetic_episode

    eps = [make_synthetic_episode(i, length=12, image_hw=(8, 8)) for i in range(5)]
    assert split_episodes(eps, 0.2) == ([0, 1, 2, 3], [4])
    eps[1] = dataclasses.replace(eps[1], split="val")
    assert split_episodes(eps, 0.2) == ([0, 2, 3, 4], [1])
    assert split_episodes(eps[:1], 0.2) == ([0], [0])
    two = dataclasses.replace(eps[0], task_texts=("a", "b", "c"))
    assert episode_texts([two, eps[2]], 2) == [("a", "b"), (eps[2].task_texts[0],) * 2]
    with pytest.raises(ValueError, match="no task_texts"):
        episode_texts([dataclasses.replace(eps[0], task_texts=())], 1)


def test_cli_config(train_skill):
    cfg = train_skill.parse_args(
        ["--data", "/x", "--backbone", "resnet18", "--no-cross-attention", "--cameras", "wrist"]
    )
    assert cfg.act_config.cameras == ("wrist",) and not cfg.act_config.cross_attention
    assert cfg.encoder_config == EncoderConfig(backbone="resnet18", variant="18", image_size=224)
    smoke = train_skill.parse_args(["--preset", "smoke", "--train.steps", "5"])
    assert smoke.train.steps == 5 and smoke.act == ACTConfig.smoke() and smoke.synthetic
    assert smoke.encoder_config.variant == "tiny"
    with pytest.raises(ValueError, match="needs --backbone clip"):
        train_skill.TrainSkillConfig(backbone="dinov2")
    back = train_skill.TrainSkillConfig.from_json(cfg.to_json())
    assert back == cfg
