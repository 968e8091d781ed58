"""Training the skill policy on cached backbone features: pure step functions and the outer loop.

`make_train_step(model, cfg, opt)` returns one pure `(state, arrays, frames, idx, is_pad, key) ->
(state, metrics)` that gathers the batch from device-resident arrays and applies one AdamW update
(jit it at the caller, donating the state). The loop `fit` is plain Python: host-side sampling,
logging (rich progress bar, tensorboard, `metrics.jsonl`), validation, orbax checkpoints, plots.
The frozen backbone is not here at all: features come from `skills.act.features`.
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
import optax
from flax import struct

from skills.act.arrays import TrainArrays, episode_frames, gather_batch
from skills.act.checkpoint import CheckpointWriter
from skills.act.config import ACTConfig, ACTSpec
from skills.act.loss import ACTBatch, act_eval_loss, act_loss
from skills.act.model import ACT
from skills.act.placement import Placement
from skills.act.run_log import RunLogger
from skills.act.sampling import FramePools
from skills.data.chunks import flat_chunk_indices
from skills.types import Metrics, Params


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Optimisation and bookkeeping (LeRobot ACT defaults: AdamW 1e-5, wd 1e-4, clip 10, batch 8).

    Attributes:
      steps: optimizer steps.
      batch_size: samples per step.
      lr: AdamW learning rate.
      weight_decay: AdamW weight decay.
      grad_clip: global-norm gradient clip.
      warmup_steps: linear warm-up steps (0: constant lr, as LeRobot).
      seed: PRNG seed (params, dropout, sampling).
      log_every: steps between train-metric logs.
      val_every: steps between validations.
      ckpt_every: steps between checkpoints (one is always written at the end).
      keep_checkpoints: newest checkpoints kept.
      val_frames: validation frames (evenly spread over the validation episodes).
      val_fraction: share of episodes held out when none is marked split="val".
      min_std: floor of the normalisation std.
      device_features_max_gb: keep the feature cache on the accelerator when it is smaller than
        this (sampled batches are then gathered on device); otherwise gather on the host.
      devices: data parallel over the first n devices (`skills.act.placement`: state and
        feature cache replicated, each batch split; `batch_size` must divide by n).
      max_minutes: wall-clock budget of the training loop (None: none). When it runs out, the
        step reached is logged, validated and checkpointed and training stops there, so a run
        under a device call's time limit ends with a usable checkpoint instead of being killed.
      max_failed_share: at most this share of each batch comes from failed episodes (end-head
        negatives, `skills.act.sampling`); below it, they are drawn in proportion to their frames.
      privileged_target: give the policy the target's position (`skills.data.privileged`):
        a simulator-only bound on the grasp precision with perfect perception; not deployable.
      hand_position: the state also reads the EE site's position relative to the trunk, from
        the arm's forward kinematics (`envs.robot.hand_position`; deployable).
    """

    steps: int = 100_000
    batch_size: int = 8
    lr: float = 1e-5
    weight_decay: float = 1e-4
    grad_clip: float = 10.0
    warmup_steps: int = 0
    seed: int = 0
    log_every: int = 100
    val_every: int = 2_000
    ckpt_every: int = 10_000
    keep_checkpoints: int = 3
    val_frames: int = 512
    val_fraction: float = 0.1
    min_std: float = 1e-2
    device_features_max_gb: float = 8.0
    devices: int = 1
    max_minutes: float | None = None
    max_failed_share: float = 0.25
    privileged_target: bool = False
    hand_position: bool = False

    def __post_init__(self):
        for name in (
            "steps",
            "batch_size",
            "log_every",
            "val_every",
            "ckpt_every",
            "keep_checkpoints",
            "val_frames",
            "devices",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.lr <= 0 or self.weight_decay < 0 or self.grad_clip <= 0 or self.warmup_steps < 0:
            raise ValueError(
                "TrainConfig: need lr > 0, weight_decay >= 0, grad_clip > 0, warmup >= 0"
            )
        if self.max_minutes is not None and self.max_minutes <= 0:
            raise ValueError(f"TrainConfig.max_minutes must be > 0, got {self.max_minutes}")
        if not 0.0 <= self.max_failed_share <= 1.0:
            raise ValueError(
                f"TrainConfig.max_failed_share must be in [0, 1], got {self.max_failed_share}"
            )
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"TrainConfig.val_fraction must be in [0, 1), got {self.val_fraction}")

    @classmethod
    def smoke(cls, **overrides: Any) -> TrainConfig:
        base = dict(
            steps=80,
            batch_size=16,
            lr=1e-3,
            log_every=10,
            val_every=40,
            ckpt_every=40,
            val_frames=32,
        )
        base.update(overrides)
        return cls(**base)


@struct.dataclass
class TrainState:
    step: jax.Array
    params: Params
    opt_state: Any


def make_optimizer(cfg: TrainConfig) -> optax.GradientTransformation:
    lr: Any = cfg.lr
    if cfg.warmup_steps:
        lr = optax.linear_schedule(0.0, cfg.lr, cfg.warmup_steps)
    return optax.chain(
        optax.clip_by_global_norm(cfg.grad_clip),
        optax.adamw(lr, weight_decay=cfg.weight_decay),
    )


def make_train_step(
    model: ACT, cfg: ACTConfig, opt: optax.GradientTransformation
) -> Callable[[TrainState, ACTBatch, jax.Array], tuple[TrainState, Metrics]]:
    """One pure AdamW update: `(state, batch, key) -> (state, metrics)`."""

    def step(state: TrainState, batch: ACTBatch, key: jax.Array):
        grad_fn = jax.value_and_grad(act_loss, has_aux=True)
        (_, metrics), grads = grad_fn(state.params, batch, key, model=model, cfg=cfg)
        updates, opt_state = opt.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        metrics["train/grad_norm"] = optax.global_norm(grads)
        return TrainState(step=state.step + 1, params=params, opt_state=opt_state), metrics

    return step


def with_gather(fn: Callable[..., Any]) -> Callable[..., Any]:
    """`fn(x, batch, *rest)` -> `g(x, arrays, frames, idx, is_pad, *rest)`, gathering the batch
    from (device-resident) `TrainArrays` inside the same jitted call."""

    def gathered(x, arrays: TrainArrays, frames, idx, is_pad, *rest):
        return fn(x, gather_batch(arrays, frames, idx, is_pad), *rest)

    return gathered


@jax.jit
def _copy_tree(tree):
    return jax.tree.map(jnp.copy, tree)


def _optimizer_key(cfg: TrainConfig) -> TrainConfig:
    """`cfg` with every field that does not shape the optimizer reset (a cache key)."""
    keep = ("lr", "weight_decay", "grad_clip", "warmup_steps")
    return dataclasses.replace(TrainConfig(), **{k: getattr(cfg, k) for k in keep})


@functools.lru_cache(maxsize=16)
def compiled_steps(act_cfg: ACTConfig, spec: ACTSpec, opt_cfg: TrainConfig, gather: bool):
    """Jitted (train_step, eval_step) for a policy and optimizer, built once per key.

    With `gather`, both take `(x, arrays, frames, idx, is_pad, ...)` and gather the batch on
    device; otherwise they take a ready `ACTBatch`. Repeated `fit` calls (resume, sweeps, tests)
    reuse the compiled code.
    """
    model = ACT(act_cfg, spec)
    update = make_train_step(model, act_cfg, make_optimizer(opt_cfg))

    def evaluate(params, batch):
        return act_eval_loss(params, batch, model=model, cfg=act_cfg)

    if gather:
        return jax.jit(with_gather(update), donate_argnums=0), jax.jit(with_gather(evaluate))
    return jax.jit(update, donate_argnums=0), jax.jit(evaluate)


def _val_frames(lengths: Sequence[int], val_eps: Sequence[int], n: int, batch: int) -> np.ndarray:
    pool = episode_frames(lengths, val_eps)
    n = max(batch, (min(n, len(pool)) // batch) * batch)
    return pool[np.linspace(0, len(pool) - 1, n).round().astype(np.int64)]


def fit(
    *,
    model: ACT,
    act_cfg: ACTConfig,
    cfg: TrainConfig,
    arrays: TrainArrays,
    lengths: Sequence[int],
    train_eps: Sequence[int],
    val_eps: Sequence[int],
    params: Params,
    run_dir: Path,
    meta: dict[str, Any],
    opt_state: Any = None,
    start_step: int = 0,
    quiet: bool = False,
) -> tuple[TrainState, list[dict[str, float]]]:
    """Train the policy; writes metrics, tensorboard, checkpoints and `loss.png` in `run_dir`.

    Args:
      model: the policy.
      act_cfg: its config.
      cfg: optimisation config.
      arrays: host arrays of the whole dataset (`make_train_arrays`).
      lengths: frames per episode (the arrays' episode order).
      train_eps, val_eps: episode indices of each split.
      params: initial (or resumed) params.
      run_dir: output folder.
      meta: checkpoint JSON (`checkpoint.make_meta`).
      opt_state: resumed optimizer state (None: fresh).
      start_step: resumed step.
      quiet: no progress bar.

    Returns:
      (final state, logged rows).
    """
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    opt = make_optimizer(cfg)
    opt_state = opt.init(params) if opt_state is None else opt_state
    # The step donates its state: copy so the caller's params / opt_state stay valid. Everything
    # is committed up front (to one device, or replicated over the data mesh): jit keys on
    # committedness, and a state that becomes committed after the first step would compile the
    # step a second time.
    place = Placement.make(cfg.devices, cfg.batch_size)
    state = TrainState(step=jnp.asarray(start_step, jnp.int32), params=params, opt_state=opt_state)
    state = place.put_replicated(_copy_tree(state))
    k = act_cfg.chunk_size
    gb = arrays.features.size * arrays.features.dtype.itemsize / 2**30
    on_device = gb <= cfg.device_features_max_gb
    jit_step, jit_eval = compiled_steps(model.cfg, model.spec, _optimizer_key(cfg), on_device)
    if on_device:
        dev_arrays = place.put_replicated(arrays)

        def train_step(state, frames, idx, pad, key):
            return jit_step(state, dev_arrays, *place.put_batch((frames, idx, pad)), key)

        def evaluate(params, frames, idx, pad):
            return jit_eval(params, dev_arrays, *place.put_batch((frames, idx, pad)))
    else:  # gather on the host (features may be a memmap larger than device memory)

        def train_step(state, frames, idx, pad, key):
            return jit_step(state, place.put_batch(gather_batch(arrays, frames, idx, pad)), key)

        def evaluate(params, frames, idx, pad):
            return jit_eval(params, place.put_batch(gather_batch(arrays, frames, idx, pad)))

    pools = FramePools.make(
        episode_frames(lengths, train_eps), arrays.imitate, cfg.max_failed_share
    )
    val_frames = _val_frames(lengths, val_eps, cfg.val_frames, cfg.batch_size)
    base_key = jax.random.key(cfg.seed)
    writer = CheckpointWriter(run_dir / "checkpoints", meta, max_to_keep=cfg.keep_checkpoints)
    logger = RunLogger(run_dir)
    rows: list[dict[str, float]] = []

    def validate(params) -> dict[str, float]:
        acc: dict[str, list] = {}
        for s in range(0, len(val_frames), cfg.batch_size):
            fr = val_frames[s : s + cfg.batch_size]
            idx, pad = flat_chunk_indices(lengths, fr, k)
            m = evaluate(params, fr, idx, pad)
            for key_, v in m.items():
                acc.setdefault(key_, []).append(v)
        return {key_: float(np.mean(jax.device_get(v))) for key_, v in acc.items()}

    pending: list[Metrics] = []
    t_last, n_last = time.time(), start_step
    deadline = None if cfg.max_minutes is None else t_last + 60.0 * cfg.max_minutes
    progress = Progress(
        TextColumn("[bold]skill"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TextColumn("{task.fields[info]}"),
        TimeRemainingColumn(),
        disable=quiet,
    )
    try:
        with progress:
            task = progress.add_task("train", total=cfg.steps, completed=start_step, info="")
            if start_step == 0:  # the untrained policy's validation, the baseline of the curve
                row0 = validate(state.params)
                logger.log(0, row0)
                rows.append({"step": 0, **row0})
            for step in range(start_step, cfg.steps):
                rng = np.random.default_rng((cfg.seed, step))
                frames = pools.draw(rng, cfg.batch_size)
                idx, pad = flat_chunk_indices(lengths, frames, k)
                key = jax.random.fold_in(base_key, step)
                state, metrics = train_step(state, frames, idx, pad, key)
                pending.append(metrics)
                done = step + 1
                last = done == cfg.steps or (deadline is not None and time.time() >= deadline)
                row: dict[str, float] = {}
                if done % cfg.log_every == 0 or last:
                    host = jax.device_get(pending)
                    row.update({key_: float(np.mean([m[key_] for m in host])) for key_ in host[0]})
                    now = time.time()
                    row["train/samples_per_s"] = (done - n_last) * cfg.batch_size / (now - t_last)
                    t_last, n_last = now, done
                    pending = []
                if done % cfg.val_every == 0 or last:
                    row.update(validate(state.params))
                if row:
                    logger.log(done, row)
                    rows.append({"step": done, **row})
                    info = f"loss {row.get('train/loss', float('nan')):.4f}"
                    if "val/l1" in row:
                        info += f" val/l1 {row['val/l1']:.4f}"
                    progress.update(task, info=info)
                if done % cfg.ckpt_every == 0 or last:
                    writer.save(done, state.params, state.opt_state)
                progress.update(task, completed=done)
                if last:
                    break
    finally:
        writer.close()
        logger.close()
    return state, rows
