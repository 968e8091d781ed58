"""A whole training run on a frozen backbone's cached features (the WildLMa / CLIP-ACT path).

`experiments/train_skill.py` picks this or `skills.act.train_e2e.train_end_to_end` (the ACT
baseline, backbone trained from raw frames); both take the same dataset, backbone, policy and
optimisation configs and return the same triple, so the script only chooses between them. Here
the backbone runs once over every frame (`skills.act.features`, cached on disk and keyed by the
backbone's weights, image size, cameras and dataset), and the steps touch only the policy
(`skills.act.train.fit`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from skills.act.arrays import (
    data_spec,
    episode_texts,
    make_train_arrays,
    pointing_labels,
    split_episodes,
)
from skills.act.backbone import Backbone
from skills.act.checkpoint import (
    CheckpointError,
    check_params_match,
    load_checkpoint,
    load_meta,
    make_meta,
)
from skills.act.config import ACTConfig
from skills.act.features import build_feature_cache, cached_episodes
from skills.act.model import init_act, make_act
from skills.act.sampling import imitated_norm_stats, log_failed
from skills.act.train import TrainConfig, fit, make_optimizer
from skills.data.dataset import Dataset, recording_fps
from skills.data.normalize import NormStats
from skills.data.privileged import target_offsets, with_target


def train_on_features(
    *,
    dataset: Dataset,
    backbone: Backbone,
    act_cfg: ACTConfig,
    cfg: TrainConfig,
    run_dir: Path,
    cache_dir: Path,
    resume: bool = False,
    skip_corrupt: bool = True,
    quiet: bool = False,
    log: Callable[[str], None] = lambda s: None,
) -> tuple[list[dict[str, float]], int, list[tuple[str, str]]]:
    """Cache the frozen backbone's features of `dataset`, then train the policy on them.

    Args:
      dataset: the episodes (`load_dataset(..., images=False)`; frames are read for the cache).
      backbone: the frozen backbone (pretrained or random init).
      act_cfg: policy config.
      cfg: optimisation config.
      run_dir: output folder (resumed from its newest checkpoint with `resume`).
      cache_dir: feature-cache root.
      resume: continue the run in `run_dir` (its checkpoint's normalisation stats are kept).
      skip_corrupt: leave unreadable episodes out instead of failing.
      quiet: no progress bars.
      log: progress lines.

    Returns:
      (logged rows, policy parameter count, (file, reason) of episodes left out: unreadable at
      loading, as `dataset.skipped`, or where their images failed for the cache).
    """
    t0 = time.time()
    cache = _feature_cache(dataset, backbone, act_cfg, cache_dir, skip_corrupt, quiet, log)
    # Corrupt episodes are left out (each named): at reading, or where their images failed.
    data_dir = dataset.paths[0].parent if dataset.paths else Path(".")
    skipped = [(str(p), why) for p, why in dataset.skipped]
    skipped += [(str(data_dir / name), why) for name, why in cache.skipped]
    for path, why in skipped:
        log(f"skipped corrupt episode {path}: {why}")
    episodes = cached_episodes(dataset, cache)
    if cfg.privileged_target:
        episodes = with_target(episodes)

    spec = data_spec(
        episodes,
        feature_dim=backbone.encoder.feature_dim,
        grid=tuple(backbone.encoder.grid),
        text_dim=backbone.text_encoder.embed_dim if act_cfg.cross_attention else 0,
        privileged=cfg.privileged_target,
        hand=cfg.hand_position,
    )
    train_eps, val_eps = split_episodes(episodes, cfg.val_fraction)
    if set(train_eps) == set(val_eps):
        log("warning: validation reuses the training episodes (too few episodes to hold out)")
    if resume:  # the checkpoint's stats: the policy was trained on them
        meta_saved, _ = load_meta(run_dir)
        norm_stats = {k: NormStats.from_json(v) for k, v in meta_saved["norm_stats"].items()}
    else:
        norm_stats = imitated_norm_stats(
            episodes, train_eps, proprio=spec.proprio, min_std=cfg.min_std
        )
    log_failed(episodes, cfg.max_failed_share, log)
    text_emb = None
    if act_cfg.cross_attention:
        texts = episode_texts(episodes, act_cfg.n_texts)
        text_emb = np.stack([backbone.text_embeddings(t) for t in texts])  # (E, n_texts, D)
    target = target_offsets(episodes) if act_cfg.target_weight > 0 else None
    point = pointing_labels(episodes, act_cfg, spec)
    if point is not None:
        log(f"pointing labels: {np.mean(point >= 0, axis=0).round(2)} of the frames per camera")
    arrays = make_train_arrays(
        episodes, cache.features, norm_stats, text_emb, proprio=spec.proprio, target=target,
        point=point,
    )  # fmt: skip

    model = make_act(act_cfg, spec)
    params = init_act(model, jax.random.key(cfg.seed))
    meta = make_meta(
        act_cfg, spec, backbone.encoder_json(), backbone.info(), norm_stats,
        fps=recording_fps(episodes),
    )  # fmt: skip
    opt_state, start = None, 0
    if resume:
        params, opt_state, start = _resumed_state(run_dir, cfg, act_cfg, spec, backbone, params)
        log(f"resuming {run_dir} from step {start}")
    n_params = sum(x.size for x in jax.tree.leaves(params))
    log(f"policy: {n_params / 1e6:.2f} M params, {spec}, ready after {time.time() - t0:.1f} s")
    log(f"run folder: {run_dir}")
    _, rows = fit(
        model=model,
        act_cfg=act_cfg,
        cfg=cfg,
        arrays=arrays,
        lengths=[e.length for e in episodes],
        train_eps=train_eps,
        val_eps=val_eps,
        params=params,
        run_dir=run_dir,
        meta=meta,
        opt_state=opt_state,
        start_step=start,
        quiet=quiet,
    )
    return rows, n_params, skipped


def _feature_cache(dataset, backbone, act_cfg, cache_dir, skip_corrupt, quiet, log):
    from rich.progress import Progress

    t0 = time.time()
    with Progress(disable=quiet, transient=True) as progress:
        task = progress.add_task("backbone features", total=None)
        cache, built = build_feature_cache(
            dataset.paths,
            encoder=backbone.encoder,
            enc_params=backbone.params,
            encoder_cfg=backbone.encoder_json(),
            fingerprint=backbone.fingerprint,
            cameras=act_cfg.cameras,
            cache_root=cache_dir,
            progress=lambda done, total: progress.update(task, completed=done, total=total),
            skip_corrupt=skip_corrupt,
        )
    log(
        f"feature cache {'built' if built else 'reused'} in {time.time() - t0:.1f} s: "
        f"{cache.path} {cache.features.shape}"
    )
    return cache


def _resumed_state(run_dir, cfg, act_cfg, spec, backbone, params):
    """(params, optimiser state, step) of `run_dir`'s newest checkpoint, which must have been
    trained with this policy, data spec and backbone."""
    target = {"params": params, "opt_state": make_optimizer(cfg).init(params), "step": 0}
    ckpt = load_checkpoint(run_dir, target=target)
    if (ckpt.act, ckpt.spec) != (act_cfg, spec) or ckpt.backbone != backbone.info():
        raise CheckpointError(
            f"{run_dir}: checkpoint was trained with act={ckpt.act}, spec={ckpt.spec}, "
            f"backbone={ckpt.backbone}; this run has act={act_cfg}, spec={spec}, "
            f"backbone={backbone.info()}"
        )
    check_params_match(ckpt.params, params, f"{run_dir} step {ckpt.step}")
    return ckpt.params, ckpt.opt_state, ckpt.step
