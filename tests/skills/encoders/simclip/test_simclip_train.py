"""The trainer: one trace per step, the shared vision pass, positives, batch sampling."""

import chex
import jax
import jax.numpy as jnp
import numpy as np

from skills.encoders.clip import ClipVision
from skills.encoders.simclip import model, train
from skills.encoders.simclip.shards import TEXT_LENGTH
from skills.encoders.tokenizer import default_tokenizer


def _corpus(n=12, size=64, k=3):
    rng = np.random.default_rng(0)
    tok = default_tokenizer(TEXT_LENGTH)
    names = ["red cube", "blue ball", "green block", "soda can"]
    name_id = rng.integers(0, len(names), (n, k)).astype(np.int16)
    name_id[:, 2] = -1
    tokens = np.zeros((n, k, TEXT_LENGTH), np.int32)
    for i in range(n):
        for j in range(2):
            tokens[i, j] = tok([names[name_id[i, j]]])[0]
    labels = np.zeros((n, size, size), np.uint8)
    labels[:, 8:24, 8:24], labels[:, 40:56, 30:50] = 1, 2
    return {
        "images": rng.integers(0, 255, (n, size, size, 3), dtype=np.uint8),
        "labels": labels,
        "name_id": name_id,
        "color_id": np.zeros((n, k), np.int16),
        "named_color": np.zeros((n, k), bool),
        "tokens": tokens,
    }


def test_train_step_traces_once():
    cfg = train.TrainConfig(batch_size=4, steps=3, warmup=1)
    enc = model.encoder_config("tiny", 64)
    optimizer = train.make_optimizer(cfg)
    step = chex.assert_max_traces(train.make_train_step(enc.spec, cfg, optimizer), n=1)
    mesh = train.data_mesh()
    rep, shard = train.shardings(mesh)
    jitted = train.jit_train_step(step, mesh)
    state = jax.device_put(
        train.init_state(model.init_params(jax.random.key(0), enc), optimizer), rep
    )
    corpus, rng = _corpus(), np.random.default_rng(0)
    for _ in range(3):
        state, metrics = jitted(state, jax.device_put(train.sample_batch(rng, corpus, cfg), shard))
    assert int(state.step) == 3
    assert np.isfinite(float(metrics["loss"]))
    chex.clear_trace_counter()


def test_pooled_and_dense_match_the_clip_vision_paths():
    enc = model.encoder_config("tiny", 64)
    params = model.init_params(jax.random.key(1), enc)
    x = jax.random.normal(jax.random.key(2), (2, 64, 64, 3))
    pooled, dense = model.pooled_and_dense(enc.spec, params["visual"], x)
    vision = ClipVision(enc.spec)
    np.testing.assert_allclose(pooled, vision.apply({"params": params["visual"]}, x), atol=1e-5)
    want = vision.apply({"params": params["visual"]}, x, method=ClipVision.dense)
    np.testing.assert_allclose(dense, want, atol=1e-5)


def test_positives_match_name_and_named_colour():
    # image 0: red cube (colour named), image 1: blue cube (colour not named), image 2: ball
    batch = train.Batch(
        images=None,
        labels=None,
        tokens=None,
        name_id=jnp.asarray([[0, -1], [0, -1], [1, 0]]),
        color_id=jnp.asarray([[0, -1], [2, -1], [0, 1]]),
        named_color=jnp.asarray([[True, False], [False, False], [False, True]]),
        chosen=jnp.asarray([0, 0, 0]),
    )
    # texts: "red cube", "cube", "ball"; image 2 also holds a cube of colour 1 (not red)
    want = np.array([[1, 1, 0], [0, 1, 0], [0, 1, 1]], bool)
    np.testing.assert_array_equal(np.asarray(train.positives(batch)), want)


def test_sample_batch_picks_filled_slots_and_flips_masks_with_images():
    corpus = _corpus()
    cfg = train.TrainConfig(batch_size=8, flip=True)
    b = train.sample_batch(np.random.default_rng(3), corpus, cfg)
    assert (b.name_id[np.arange(8), b.chosen] >= 0).all()
    # label maps move with their images: flipped rows have slot 1 at columns 40:56
    flipped = b.labels[:, 8:24, 40:56].all(axis=(1, 2))
    plain = b.labels[:, 8:24, 8:24].all(axis=(1, 2))
    assert (flipped ^ plain).all()
