"""End-to-end training of the image backbone with the ACT policy, from raw camera frames.

The paper's "ACT" baseline: a ResNet-18 trained jointly with the policy, no text. The frozen path
(`skills.act.train`) trains on a feature cache; here every step runs the backbone on the batch's
uint8 frames (held in memory as one (N, n_cam, H, W, 3) array, on the accelerator when it fits
`TrainConfig.device_features_max_gb`) and back-propagates into it. The pieces are the frozen
path's: `e2e_model.EndToEndACT` has ACT's call signature, so `train.make_train_step`,
`train.with_gather`, `loss.act_loss` / `act_eval_loss` and the arrays' `gather_batch` run on it
unchanged; its optimizer gives the backbone its own learning rate (LeRobot's
`optimizer_lr_backbone`) and never updates the frozen BatchNorm statistics
(`skills.act.trainable_backbone` says why they stay frozen). This module holds the compiled
steps, the loop (`fit_e2e`, logging as `train.fit`) and a whole run (`train_end_to_end`).

A checkpoint stores the policy params as before plus the trained backbone's ("backbone_params"),
with `meta["backbone"]["trained"]`, so `load_policy`, `SkillPolicy`, closed-loop evaluation and
`skills.export` use the trained backbone without any other change.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from skills.act.arrays import (
    TrainArrays,
    data_spec,
    episode_frames,
    gather_batch,
    make_train_arrays,
    pointing_labels,
    split_episodes,
)
from skills.act.backbone import Backbone
from skills.act.checkpoint import (
    CheckpointError,
    CheckpointWriter,
    load_checkpoint,
    load_meta,
    make_meta,
)
from skills.act.config import ACTConfig, ACTSpec
from skills.act.e2e_model import (
    POLICY,
    E2EConfig,
    EndToEndACT,
    make_e2e_model,
    make_e2e_optimizer,
    optimizer_labels,
)
from skills.act.frames import calibration_frames, episode_images
from skills.act.loss import act_eval_loss
from skills.act.model import init_act, make_act
from skills.act.run_log import RunLogger
from skills.act.sampling import FramePools, imitated_norm_stats, log_failed
from skills.act.train import (
    TrainConfig,
    TrainState,
    _copy_tree,
    _optimizer_key,
    _val_frames,
    make_train_step,
    with_gather,
)
from skills.act.trainable_backbone import calibrate_batchnorm
from skills.data.chunks import flat_chunk_indices
from skills.data.dataset import Dataset, recording_fps
from skills.data.normalize import NormStats
from skills.data.privileged import target_offsets, with_target
from skills.encoders import params_fingerprint
from skills.types import Metrics, Params


@functools.lru_cache(maxsize=8)
def compiled_e2e_steps(
    act_cfg: ACTConfig,
    spec: ACTSpec,
    encoder: Any,
    opt_cfg: TrainConfig,
    e2e: E2EConfig,
    gather: bool,
):
    """Jitted (train_step, eval_step) of the end-to-end model, built once per key; with `gather`
    they take `(x, arrays, frames, idx, is_pad, ...)` (as `train.compiled_steps`)."""
    model = make_e2e_model(act_cfg, spec, encoder)
    opt = make_e2e_optimizer(opt_cfg, e2e, optimizer_labels(model))
    update = make_train_step(model, act_cfg, opt)  # type: ignore[arg-type]

    def evaluate(params, batch):
        return act_eval_loss(params, batch, model=model, cfg=act_cfg)  # type: ignore[arg-type]

    if gather:
        return jax.jit(with_gather(update), donate_argnums=0), jax.jit(with_gather(evaluate))
    return jax.jit(update, donate_argnums=0), jax.jit(evaluate)


def backbone_meta(meta: dict[str, Any], enc_params: Params) -> dict[str, Any]:
    """`meta` whose backbone record carries these (trained) params' fingerprint."""
    backbone = {**meta["backbone"], "fingerprint": params_fingerprint(enc_params), "trained": True}
    return {**meta, "backbone": backbone}


def fit_e2e(
    *,
    model: EndToEndACT,
    cfg: TrainConfig,
    e2e: E2EConfig,
    arrays: TrainArrays,
    lengths: Sequence[int],
    train_eps: Sequence[int],
    val_eps: Sequence[int],
    params: Params,
    run_dir: Path,
    meta: dict[str, Any],
    opt_state: Any = None,
    start_step: int = 0,
    log: Callable[[str], None] = lambda s: None,
) -> tuple[TrainState, list[dict[str, float]]]:
    """Train backbone and policy; writes metrics.jsonl, tensorboard, checkpoints and loss.png.

    Args mirror `train.fit`, with `arrays.features` holding the uint8 frames, `params` =
    {"backbone", "policy"} and `log` for one line per log row.

    Returns:
      (final state, logged rows).
    """
    if cfg.devices != 1:  # its frames and BN calibration run on one device for now
        raise ValueError(
            f"TrainConfig.devices = {cfg.devices}: end-to-end backbone training runs on one "
            "device (data parallel is for training on cached features)"
        )
    opt = make_e2e_optimizer(cfg, e2e, optimizer_labels(model))
    opt_state = opt.init(params) if opt_state is None else opt_state
    device = jax.devices()[0]  # committed up front: see `train.fit`
    state = TrainState(step=jnp.asarray(start_step, jnp.int32), params=params, opt_state=opt_state)
    state = jax.device_put(_copy_tree(state), device)
    on_device = arrays.features.nbytes / 2**30 <= cfg.device_features_max_gb
    opt_key = _optimizer_key(cfg)
    jit_step, jit_eval = compiled_e2e_steps(
        model.cfg, model.spec, model.encoder, opt_key, e2e, on_device
    )
    data = jax.device_put(arrays, device) if on_device else arrays
    if on_device:
        step_fn = lambda st, f, i, p, k: jit_step(st, data, f, i, p, k)  # noqa: E731
        eval_fn = lambda pr, f, i, p: jit_eval(pr, data, f, i, p)  # noqa: E731
    else:
        step_fn = lambda st, f, i, p, k: jit_step(st, gather_batch(data, f, i, p), k)  # noqa: E731
        eval_fn = lambda pr, f, i, p: jit_eval(pr, gather_batch(data, f, i, p))  # noqa: E731
    k = model.cfg.chunk_size
    pools = FramePools.make(
        episode_frames(lengths, train_eps), arrays.imitate, cfg.max_failed_share
    )
    val_frames = _val_frames(lengths, val_eps, cfg.val_frames, cfg.batch_size)
    base_key = jax.random.key(cfg.seed)
    writer = CheckpointWriter(run_dir / "checkpoints", meta, max_to_keep=cfg.keep_checkpoints)
    logger = RunLogger(run_dir)
    rows: list[dict[str, float]] = []

    def validate(params) -> dict[str, float]:
        acc: list[Metrics] = []
        for s in range(0, len(val_frames), cfg.batch_size):
            fr = val_frames[s : s + cfg.batch_size]
            acc.append(eval_fn(params, fr, *flat_chunk_indices(lengths, fr, k)))
        host = jax.device_get(acc)
        return {name: float(np.mean([m[name] for m in host])) for name in host[0]}

    def record(step: int, row: dict[str, float]):
        logger.log(step, row)
        rows.append({"step": step, **row})
        shown = ("train/loss", "val/l1", "train/step_s")
        log(f"step {step}: " + " ".join(f"{n} {row[n]:.4g}" for n in shown if n in row))

    pending: list[Metrics] = []
    t_last, n_last = time.time(), start_step
    deadline = None if cfg.max_minutes is None else t_last + 60.0 * cfg.max_minutes
    try:
        if start_step == 0:  # the untrained policy's validation, the baseline of the curve
            record(0, validate(state.params))
        for step in range(start_step, cfg.steps):
            rng = np.random.default_rng((cfg.seed, step))
            frames = pools.draw(rng, cfg.batch_size)
            idx, pad = flat_chunk_indices(lengths, frames, k)
            state, metrics = step_fn(state, frames, idx, pad, jax.random.fold_in(base_key, step))
            pending.append(metrics)
            done = step + 1
            last = done == cfg.steps or (deadline is not None and time.time() >= deadline)
            row: dict[str, float] = {}
            if done % cfg.log_every == 0 or last:
                host = jax.device_get(pending)
                row = {name: float(np.mean([m[name] for m in host])) for name in host[0]}
                now = time.time()
                row["train/step_s"] = (now - t_last) / (done - n_last)
                row["train/samples_per_s"] = cfg.batch_size / row["train/step_s"]
                t_last, n_last, pending = now, done, []
            if done % cfg.val_every == 0 or last:
                row.update(validate(state.params))
            if row:
                record(done, row)
            if done % cfg.ckpt_every == 0 or last:
                enc = jax.device_get(state.params["backbone"])
                writer.save(
                    done,
                    state.params[POLICY],
                    state.opt_state,
                    backbone_params=enc,
                    meta=backbone_meta(meta, enc),
                )
            if last:
                break
    finally:
        writer.close()
        logger.close()
    return state, rows


def train_end_to_end(
    *,
    dataset: Dataset,
    backbone: Backbone,
    act_cfg: ACTConfig,
    cfg: TrainConfig,
    e2e: E2EConfig,
    run_dir: Path,
    calibrate: bool,
    resume: bool = False,
    skip_corrupt: bool = True,
    log: Callable[[str], None] = lambda s: None,
) -> tuple[list[dict[str, float]], int, list[tuple[str, str]]]:
    """A whole end-to-end run on a dataset (`experiments/train_skill.py --train-backbone`).

    Args:
      dataset: the episodes (`load_dataset(..., images=False)`; frames are read here).
      backbone: the backbone at its start (pretrained or random init).
      act_cfg: policy config (no cross-attention).
      cfg: optimisation config (the policy's lr, batch, steps, logging).
      e2e: the backbone's optimisation.
      run_dir: output folder (resumed from its newest checkpoint with `resume`).
      calibrate: set the BN statistics from training frames (a random init; never on resume).
      resume: continue the run in `run_dir`.
      skip_corrupt: leave unreadable episodes out instead of failing.
      log: progress lines.

    Returns:
      (logged rows, parameter count of backbone + policy, (file, reason) of episodes left out:
      unreadable at loading, as `dataset.skipped`, or where their frames failed).
    """
    if act_cfg.cross_attention:
        raise ValueError(
            "end-to-end training is the ACT baseline without text: the cross-attention map needs "
            "the image tower to stay in CLIP's joint space (use cross_attention=False)"
        )
    images, kept, skipped = episode_images(
        dataset.paths, act_cfg.cameras, skip_corrupt=skip_corrupt
    )
    episodes = [dataset.episodes[i] for i in kept]
    if cfg.privileged_target:
        episodes = with_target(episodes)
    encoder = backbone.encoder
    grid = tuple(encoder.grid)
    spec = data_spec(
        episodes, feature_dim=encoder.feature_dim, grid=grid, text_dim=0,
        privileged=cfg.privileged_target,
        hand=cfg.hand_position,
    )  # fmt: skip
    train_eps, val_eps = split_episodes(episodes, cfg.val_fraction)
    saved = load_meta(run_dir)[0] if resume else None
    if saved is not None:  # the stats the policy was trained on
        norm_stats = {k: NormStats.from_json(v) for k, v in saved["norm_stats"].items()}
    else:
        norm_stats = imitated_norm_stats(
            episodes, train_eps, proprio=spec.proprio, min_std=cfg.min_std
        )
    log_failed(episodes, cfg.max_failed_share, log)
    target = target_offsets(episodes) if act_cfg.target_weight > 0 else None
    point = pointing_labels(episodes, act_cfg, spec)
    arrays = make_train_arrays(
        episodes, images, norm_stats, None, proprio=spec.proprio, target=target, point=point
    )
    model = make_e2e_model(act_cfg, spec, encoder)
    params = {
        "backbone": backbone.params,
        POLICY: init_act(make_act(act_cfg, spec), jax.random.key(cfg.seed)),
    }
    calibrated = calibrate and e2e.calibrate_frames > 0 and saved is None
    if calibrated:
        frames = calibration_frames(episodes, images, train_eps, e2e.calibrate_frames)
        params["backbone"] = calibrate_batchnorm(encoder, backbone.params, frames)
    meta = make_meta(
        act_cfg,
        spec,
        backbone.encoder_json(),
        {**backbone.info(), "trained": True},
        norm_stats,
        fps=recording_fps(episodes),
    )
    meta["e2e"] = {**dataclasses.asdict(e2e), "calibrated": calibrated}
    opt_state, start = None, 0
    if saved is not None:
        target = {
            "params": params[POLICY],
            "opt_state": make_e2e_optimizer(cfg, e2e, optimizer_labels(model)).init(params),
            "step": 0,
            "backbone_params": params["backbone"],
        }
        ckpt = load_checkpoint(run_dir, target=target)
        if not ckpt.backbone.get("trained") or (ckpt.act, ckpt.spec, ckpt.encoder) != (
            act_cfg,
            spec,
            backbone.encoder_json(),
        ):
            raise CheckpointError(
                f"{run_dir}: checkpoint was trained with act={ckpt.act}, spec={ckpt.spec}, "
                f"encoder={ckpt.encoder}, backbone={ckpt.backbone}; this end-to-end run has "
                f"act={act_cfg}, spec={spec}, encoder={backbone.encoder_json()}"
            )
        params = {"backbone": ckpt.backbone_params, POLICY: ckpt.params}
        opt_state, start, meta = ckpt.opt_state, ckpt.step, saved
        log(f"resuming {run_dir} from step {start}")
    n_params = sum(x.size for x in jax.tree.leaves(params))
    log(f"end to end: {n_params / 1e6:.2f} M params (backbone + policy), frames {images.shape}")
    _, rows = fit_e2e(
        model=model,
        cfg=cfg,
        e2e=e2e,
        arrays=arrays,
        lengths=[e.length for e in episodes],
        train_eps=train_eps,
        val_eps=val_eps,
        params=params,
        run_dir=run_dir,
        meta=meta,
        opt_state=opt_state,
        start_step=start,
        log=log,
    )
    return rows, int(n_params), [(str(p), why) for p, why in dataset.skipped] + skipped
