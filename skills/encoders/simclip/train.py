"""The contrastive trainer: config, train state, host-side batches, one jitted step, `fit`.

The step is one pure function `(state, batch) -> (state, metrics)`, jitted once at the boundary
with the batch sharded over the visible devices (`jax.sharding`, a 1-D "data" mesh; params are
replicated), so the same code runs on one CPU and on several GPUs. Batches are drawn on the host
from the in-memory corpus: each image contributes one caption, drawn among its slots, to InfoNCE,
and all of its slot captions to the grounding loss.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from skills.encoders.clip import ClipSpec
from skills.encoders.simclip.loss import grounding_loss, info_nce, patch_coverage
from skills.encoders.simclip.model import encode_text, normalize_images, pooled_and_dense
from skills.types import Params

MAX_LOGIT_SCALE = float(np.log(100.0))  # CLIP's clamp of the learnable temperature


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Optimiser and loss settings.

    Attributes:
      batch_size: images per step (a multiple of the device count).
      steps: optimiser steps.
      lr: peak AdamW learning rate (linear warmup, cosine decay to 5 %).
      warmup: warmup steps.
      weight_decay: AdamW decoupled weight decay.
      grounding_weight: weight of the MaskCLIP grounding term beside InfoNCE.
      grounding_scale: inverse temperature of the grounding patch softmax.
      flip: random horizontal flips (captions carry no left/right words).
      seed: params init and batch order.
    """

    batch_size: int = 64
    steps: int = 2000
    lr: float = 5e-4
    warmup: int = 100
    weight_decay: float = 0.05
    grounding_weight: float = 1.0
    grounding_scale: float = 10.0
    flip: bool = True
    seed: int = 0

    def __post_init__(self):
        if self.batch_size < 2 or self.steps < 1:
            raise ValueError(f"need batch_size >= 2 and steps >= 1, got {self}")


@flax.struct.dataclass
class TrainState:
    params: Params
    opt_state: optax.OptState
    step: jax.Array


@flax.struct.dataclass
class Batch:
    """One batch. images (B, S, S, 3) uint8; labels (B, S, S) uint8; tokens (B, K, L);
    name_id, color_id (B, K) int; named_color (B, K) bool; chosen (B,) the InfoNCE slot."""

    images: jax.Array
    labels: jax.Array
    tokens: jax.Array
    name_id: jax.Array
    color_id: jax.Array
    named_color: jax.Array
    chosen: jax.Array


def make_optimizer(cfg: TrainConfig) -> optax.GradientTransformation:
    schedule = optax.warmup_cosine_decay_schedule(
        0.0, cfg.lr, cfg.warmup, max(cfg.steps, cfg.warmup + 1), end_value=0.05 * cfg.lr
    )
    return optax.chain(
        optax.clip_by_global_norm(1.0), optax.adamw(schedule, weight_decay=cfg.weight_decay)
    )


def init_state(params: Params, optimizer: optax.GradientTransformation) -> TrainState:
    return TrainState(
        params=params, opt_state=optimizer.init(params), step=jnp.zeros((), jnp.int32)
    )


def positives(batch: Batch) -> jax.Array:
    """(B, B) bool: [i, j] when image i holds an object that text j names (name, and colour if
    the caption names one)."""
    b = batch.chosen.shape[0]
    rows = jnp.arange(b)
    name_t = batch.name_id[rows, batch.chosen]  # (B,)
    color_t = jnp.where(
        batch.named_color[rows, batch.chosen], batch.color_id[rows, batch.chosen], -1
    )
    same_name = batch.name_id[:, :, None] == name_t[None, None, :]  # (B_img, K, B_txt)
    same_color = (color_t[None, None, :] < 0) | (
        batch.color_id[:, :, None] == color_t[None, None, :]
    )
    filled = (batch.name_id >= 0)[:, :, None]
    return (same_name & same_color & filled).any(axis=1)


def clip_loss(params: Params, batch: Batch, *, spec: ClipSpec, cfg: TrainConfig):
    """InfoNCE on (image, chosen caption) plus the weighted grounding term; (loss, metrics)."""
    b, k, length = batch.tokens.shape
    pooled, dense = pooled_and_dense(spec, params["visual"], normalize_images(batch.images))
    text = encode_text(spec, params["text"], batch.tokens.reshape(b * k, length)).reshape(b, k, -1)
    chosen_text = text[jnp.arange(b), batch.chosen]
    nce, metrics = info_nce(pooled, chosen_text, params["logit_scale"], positives(batch))
    cover = patch_coverage(batch.labels, k, spec.patch)
    ground, gmetrics = grounding_loss(dense, text, cover, cfg.grounding_scale)
    loss = nce + cfg.grounding_weight * ground
    return loss, {**metrics, **gmetrics, "loss": loss, "loss_nce": nce, "loss_ground": ground}


def make_train_step(spec: ClipSpec, cfg: TrainConfig, optimizer: optax.GradientTransformation):
    """The pure step `(state, batch) -> (state, metrics)` (not jitted: see `jit_train_step`)."""

    def step(state: TrainState, batch: Batch) -> tuple[TrainState, dict[str, jax.Array]]:
        grad_fn = jax.value_and_grad(clip_loss, has_aux=True)
        (_, metrics), grads = grad_fn(state.params, batch, spec=spec, cfg=cfg)
        updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        params = {**params, "logit_scale": jnp.clip(params["logit_scale"], 0.0, MAX_LOGIT_SCALE)}
        metrics["grad_norm"] = optax.global_norm(grads)
        return TrainState(params, opt_state, state.step + 1), metrics

    return step


def data_mesh() -> Mesh:
    """A 1-D mesh over every visible device, axis "data"."""
    return Mesh(np.asarray(jax.devices()), ("data",))


def shardings(mesh: Mesh) -> tuple[NamedSharding, NamedSharding]:
    """(replicated, split over "data") shardings of `mesh`."""
    return NamedSharding(mesh, PartitionSpec()), NamedSharding(mesh, PartitionSpec("data"))


def jit_train_step(step: Callable, mesh: Mesh) -> Callable:
    """`step` jitted with the batch split over `mesh`'s "data" axis and the state replicated.

    Put the state and batches on those shardings first (`jax.device_put`), so every call sees
    the same argument placement and the step compiles once.
    """
    rep, shard = shardings(mesh)
    return jax.jit(step, in_shardings=(rep, shard), out_shardings=(rep, rep), donate_argnums=0)


def sample_batch(
    rng: np.random.Generator, corpus: dict[str, np.ndarray], cfg: TrainConfig
) -> Batch:
    """A host batch: random images, one random filled slot each, optional horizontal flips."""
    idx = rng.choice(corpus["images"].shape[0], size=cfg.batch_size, replace=False)
    name_id = corpus["name_id"][idx]
    filled = name_id >= 0
    chosen = np.array([rng.choice(np.flatnonzero(f)) for f in filled], np.int32)
    images, labels = corpus["images"][idx], corpus["labels"][idx]
    if cfg.flip:
        flip = rng.random(cfg.batch_size) < 0.5
        images = np.where(flip[:, None, None, None], images[:, :, ::-1], images)
        labels = np.where(flip[:, None, None], labels[:, :, ::-1], labels)
    return Batch(
        images=images,
        labels=labels,
        tokens=corpus["tokens"][idx],
        name_id=name_id.astype(np.int32),
        color_id=corpus["color_id"][idx].astype(np.int32),
        named_color=corpus["named_color"][idx],
        chosen=chosen,
    )


def fit(
    params: Params,
    corpus: dict[str, np.ndarray],
    spec: ClipSpec,
    cfg: TrainConfig,
    on_step: Callable[[int, dict[str, float]], Any] | None = None,
    log_every: int = 10,
    on_checkpoint: Callable[[int, Params], Any] | None = None,
    checkpoint_every: int = 0,
) -> Params:
    """Trains `params` on `corpus` for `cfg.steps`.

    `on_step(step, metrics)` runs every `log_every` steps and `on_checkpoint(step, host params)`
    every `checkpoint_every` (0: never), both on the last step too.
    """
    mesh = data_mesh()
    if cfg.batch_size % mesh.size:
        raise ValueError(f"batch_size {cfg.batch_size} must divide over {mesh.size} devices")
    optimizer = make_optimizer(cfg)
    step_fn = jit_train_step(make_train_step(spec, cfg, optimizer), mesh)
    rep, shard = shardings(mesh)
    state = jax.device_put(init_state(params, optimizer), rep)
    rng = np.random.default_rng(cfg.seed)
    for i in range(cfg.steps):
        batch = jax.device_put(sample_batch(rng, corpus, cfg), shard)
        state, metrics = step_fn(state, batch)
        if on_step is not None and ((i + 1) % log_every == 0 or i + 1 == cfg.steps):
            on_step(i + 1, {k: float(v) for k, v in metrics.items()})
        last = i + 1 == cfg.steps
        if (
            on_checkpoint is not None
            and checkpoint_every
            and ((i + 1) % checkpoint_every == 0 or last)
        ):
            on_checkpoint(i + 1, jax.device_get(state.params))
    return jax.device_get(state.params)
