"""Timed training steps of the CLIP-ACT policy on random data, for bench_skill.py.

Two steps: on cached backbone features (what `train_skill.py` runs) and end to end (the frozen
backbone's forward inside the step). Each keeps its train state in a holder because the jitted
step donates it.
"""

from __future__ import annotations

import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from skills.act.arrays import TrainArrays
from skills.act.config import ACTConfig, ACTSpec
from skills.act.features import make_feature_fn
from skills.act.loss import ACTBatch
from skills.act.model import PolicyInputs, make_act
from skills.act.train import (
    TrainConfig,
    TrainState,
    compiled_steps,
    make_optimizer,
    make_train_step,
)


def train_cached(
    act_cfg: ACTConfig, spec: ACTSpec, params: Any, batch: int, iters: int, warmup: int
) -> dict[str, float]:
    """`train_skill.py`'s step: the policy update on cached backbone features (random, float16,
    1024 frames of two cameras), `warmup` untimed then `iters` timed steps of `batch` samples."""
    n = 1024
    h, w = spec.grid
    key = jax.random.key(1)
    k1, k2, k3 = jax.random.split(key, 3)
    arrays = TrainArrays(
        features=jax.random.normal(k1, (n, 2, h, w, spec.feature_dim), jnp.float16),
        state=jax.random.normal(k2, (n, spec.state_dim)),
        action=jax.random.normal(k3, (n, spec.action_dim)),
        end=jnp.zeros((n,)),
        episode=jnp.zeros((n,), jnp.int32),
        text_emb=jnp.ones((1, act_cfg.n_texts, spec.text_dim)),
    )
    train_cfg = TrainConfig(batch_size=batch)
    step, _ = compiled_steps(act_cfg, spec, train_cfg, True)
    state = TrainState(
        step=jnp.zeros((), jnp.int32),
        params=params,
        opt_state=make_optimizer(train_cfg).init(params),
    )
    state = jax.tree.map(jnp.copy, state)  # donated below: keep the caller's params alive
    rng = np.random.default_rng(0)
    k = act_cfg.chunk_size
    frames = [jnp.asarray(rng.integers(0, n - k, batch)) for _ in range(4)]
    idx = [f[:, None] + jnp.arange(k)[None] for f in frames]
    pad = jnp.zeros((batch, k), bool)
    holder = {"state": state}

    def one(i):
        holder["state"], m = step(
            holder["state"], arrays, frames[i % 4], idx[i % 4], pad, jax.random.key(i)
        )
        return m["train/loss"]

    return _throughput(one, batch, iters, warmup)


def train_end_to_end(
    act_cfg: ACTConfig,
    spec: ACTSpec,
    params: Any,
    backbone: Any,
    batch: int,
    size: int,
    iters: int,
    warmup: int,
) -> dict[str, float]:
    """The frozen backbone's forward on raw `size`^2 images (two cameras) inside the step, then
    the policy update; timed as `train_cached`."""
    model = make_act(act_cfg, spec)
    train_cfg = TrainConfig(batch_size=batch)
    opt = make_optimizer(train_cfg)
    update = make_train_step(model, act_cfg, opt)
    feature_fn = make_feature_fn(backbone.encoder)
    h, w = spec.grid

    def step(state, enc_params, images, batch_rest, key):
        flat = images.reshape(-1, *images.shape[2:])  # (B * n_cam, H, W, 3)
        feats = jax.lax.stop_gradient(feature_fn(enc_params, flat))
        feats = feats.reshape(images.shape[0], 2, h, w, -1)
        b = batch_rest.replace(inputs=batch_rest.inputs.replace(features=feats))
        return update(state, b, key)

    jstep = jax.jit(step, donate_argnums=0)
    rng = np.random.default_rng(0)
    images = jnp.asarray(rng.integers(0, 255, (batch, 2, size, size, 3), dtype=np.uint8))
    k = act_cfg.chunk_size
    rest = ACTBatch(
        inputs=PolicyInputs(
            state=jnp.zeros((batch, spec.state_dim)),
            features=jnp.zeros((1,)),
            text_emb=jnp.ones((batch, act_cfg.n_texts, spec.text_dim)),
        ),
        actions=jnp.zeros((batch, k, spec.action_dim)),
        is_pad=jnp.zeros((batch, k), bool),
        end=jnp.zeros((batch, k)),
    )
    state = jax.tree.map(
        jnp.copy,
        TrainState(step=jnp.zeros((), jnp.int32), params=params, opt_state=opt.init(params)),
    )
    holder = {"state": state}

    def one(i):
        holder["state"], m = jstep(
            holder["state"], backbone.params, images, rest, jax.random.key(i)
        )
        return m["train/loss"]

    return _throughput(one, batch, iters, warmup)


def _throughput(one, batch: int, iters: int, warmup: int) -> dict[str, float]:
    """Step time and samples/s of `one(i)` (a step returning its loss), dispatched back to back
    and synchronised once at the end, as a training loop runs."""
    for i in range(warmup):
        jax.block_until_ready(one(i))
    t = time.perf_counter()
    for i in range(iters):
        last = one(i)
    jax.block_until_ready(last)
    dt = (time.perf_counter() - t) / iters
    return {"step_ms": dt * 1e3, "samples_per_s": batch / dt}
