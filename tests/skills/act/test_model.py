"""ACT model, cross-attention map and loss: shapes, masks, numpy references."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from skills.act.config import ACTConfig, ACTSpec
from skills.act.cross_attention import cross_attention_map
from skills.act.layers import sinusoidal_2d
from skills.act.loss import ACTBatch, act_eval_loss, act_loss
from skills.act.model import PolicyInputs, dummy_inputs, init_act, make_act

SPEC = ACTSpec(state_dim=5, action_dim=3, feature_dim=16, grid=(2, 3), text_dim=16)


def test_config_validation():
    ACTConfig()
    ACTConfig.smoke()
    with pytest.raises(ValueError, match="divisible by n_heads"):
        ACTConfig(d_model=30, n_heads=4)
    with pytest.raises(ValueError, match="n_action_steps"):
        ACTConfig(chunk_size=10, n_action_steps=11)
    with pytest.raises(ValueError, match="n_action_steps=1"):
        ACTConfig(n_action_steps=5)  # ensembling is the default: it queries every step
    assert ACTConfig(n_action_steps=5, temporal_ensemble_coeff=None).chunk_spec().action_steps == 5
    with pytest.raises(ValueError, match="duplicate cameras"):
        ACTConfig(cameras=("head", "head"))
    with pytest.raises(ValueError, match="end_tau"):
        ACTConfig(end_tau=1.0)
    cfg = ACTConfig(temporal_ensemble_coeff=0.01, n_action_steps=1, cameras=("wrist",))
    assert ACTConfig.from_json(cfg.to_json()) == cfg
    with pytest.raises(ValueError, match="unknown fields"):
        ACTConfig.from_json({**cfg.to_json(), "d_modle": 3})
    with pytest.raises(ValueError, match="joint space|text embedding space"):
        make_act(ACTConfig.smoke(), dataclasses.replace(SPEC, text_dim=8))


def test_cross_attention_map_numpy_reference():
    rng = np.random.default_rng(0)
    feats = rng.normal(size=(2, 2, 3, 4, 8)).astype(np.float32) * 5
    text = rng.normal(size=(2, 3, 8)).astype(np.float32)
    feats[0, 0, 0, 0] = 2.5 * text[0, 1]  # parallel -> cos 1
    feats[0, 0, 0, 1] = -0.1 * text[0, 2]  # antiparallel -> cos -1
    got = np.asarray(cross_attention_map(jnp.asarray(feats), jnp.asarray(text)))
    f = feats / np.linalg.norm(feats, axis=-1, keepdims=True)
    t = text / np.linalg.norm(text, axis=-1, keepdims=True)
    ref = np.einsum("bchwd,bnd->bchwn", f.astype(np.float64), t.astype(np.float64))
    assert got.shape == (2, 2, 3, 4, 3)
    np.testing.assert_allclose(got, ref, atol=1e-5)
    assert got.min() >= -1.0 and got.max() <= 1.0
    assert got[0, 0, 0, 0, 1] == pytest.approx(1.0, abs=1e-6)
    assert got[0, 0, 0, 1, 2] == pytest.approx(-1.0, abs=1e-6)
    with pytest.raises(ValueError, match="joint space"):
        cross_attention_map(jnp.asarray(feats), jnp.asarray(text[..., :4]))


def test_sinusoidal_2d():
    pos = sinusoidal_2d(3, 4, 16)
    assert pos.shape == (3, 4, 16) and np.abs(pos).max() <= 1.0
    # first half varies with y only, second half with x only
    assert np.allclose(pos[:, 0, :8], pos[:, 3, :8]) and not np.allclose(
        pos[0, :, :8], pos[2, :, :8]
    )
    assert np.allclose(pos[0, :, 8:], pos[2, :, 8:])


@pytest.fixture(scope="module")
def tiny():
    cfg = ACTConfig.smoke(chunk_size=4, n_action_steps=4, cameras=("head", "wrist"), n_texts=2)
    model = make_act(cfg, SPEC)
    return cfg, model, init_act(model, jax.random.key(0))


def _batch(cfg, rng, b=3):
    h, w = SPEC.grid
    inputs = PolicyInputs(
        state=jnp.asarray(rng.normal(size=(b, SPEC.state_dim)), jnp.float32),
        features=jnp.asarray(rng.normal(size=(b, 2, h, w, SPEC.feature_dim)), jnp.float16),
        text_emb=jnp.asarray(rng.normal(size=(b, 2, SPEC.text_dim)), jnp.float32),
    )
    is_pad = jnp.asarray([[False] * 4, [False, False, True, True], [False, True, True, True]])
    return ACTBatch(
        inputs=inputs,
        actions=jnp.asarray(rng.normal(size=(b, cfg.chunk_size, SPEC.action_dim)), jnp.float32),
        is_pad=is_pad,
        end=jnp.asarray(rng.integers(0, 2, (b, cfg.chunk_size)), jnp.float32),
    )


def test_forward_shapes_and_map(tiny):
    cfg, model, params = tiny
    batch = _batch(cfg, np.random.default_rng(0))
    apply = jax.jit(lambda p, x: model.apply({"params": p}, x, train=False))
    out, aux = apply(params, batch.inputs)
    assert out.actions.shape == (3, 4, 3) and out.end_logits.shape == (3, 4)
    assert aux["mu"] is None
    ref = cross_attention_map(batch.inputs.features, batch.inputs.text_emb)
    np.testing.assert_allclose(aux["map"], ref)
    # The map is an input: changing the text changes the prediction.
    other = batch.inputs.replace(text_emb=-batch.inputs.text_emb)
    out2, _ = apply(params, other)
    assert not np.allclose(out.actions, out2.actions)
    with pytest.raises(ValueError, match="text embeddings"):
        model.apply({"params": params}, batch.inputs.replace(text_emb=None), train=False)
    with pytest.raises(ValueError, match="features have shape"):
        bad = batch.inputs.replace(features=batch.inputs.features[:, :1])
        model.apply({"params": params}, bad, train=False)


def test_vae_ignores_padded_actions_and_loss_masks(tiny):
    cfg, model, params = tiny
    batch = _batch(cfg, np.random.default_rng(1))
    key = jax.random.key(3)
    changed = batch.replace(actions=jnp.where(batch.is_pad[..., None], 100.0, batch.actions))

    def vae_aux(b):
        args = (b.inputs, b.actions, b.is_pad)
        return model.apply({"params": params}, *args, train=True, rngs={"latent": key})[1]

    aux1, aux2 = vae_aux(batch), vae_aux(changed)
    np.testing.assert_allclose(aux1["mu"], aux2["mu"], atol=1e-5)
    # ...and the eval loss does not see targets past the episode end.
    evaluate = jax.jit(lambda p, b: act_eval_loss(p, b, model=model, cfg=cfg))
    m1 = evaluate(params, batch)
    changed = changed.replace(end=jnp.where(batch.is_pad, 1 - batch.end, batch.end))
    m2 = evaluate(params, changed)
    for k in ("val/l1", "val/end_bce"):
        np.testing.assert_allclose(m1[k], m2[k], rtol=1e-5)
    assert not np.allclose(  # whereas the same change on real steps would
        m1["val/l1"],
        act_eval_loss(params, batch.replace(actions=batch.actions + 1.0), model=model, cfg=cfg)[
            "val/l1"
        ],
    )
    loss, metrics = jax.jit(lambda p, b: act_loss(p, b, key, model=model, cfg=cfg))(params, batch)
    assert np.isfinite(loss)
    expected = metrics["train/l1"] + cfg.kl_weight * metrics["train/kl"] + metrics["train/end_bce"]
    np.testing.assert_allclose(loss, expected, rtol=1e-5)
    assert metrics["train/kl"] > 0


def test_variants_build_and_run():
    """Ablation / option variants init and give finite losses."""
    rng = np.random.default_rng(2)
    # The ablation (no cross-attention, one camera) with every non-default option at once.
    variants = [
        ACTConfig.smoke(
            chunk_size=4,
            n_action_steps=4,
            cross_attention=False,
            cameras=("head",),
            pre_norm=True,
            use_vae=False,
            image_pos_embedding="learned",
            camera_embedding=False,
            feedforward_activation="gelu",
        ),
    ]
    for cfg in variants:
        spec = SPEC if cfg.cross_attention else dataclasses.replace(SPEC, text_dim=0)
        model = make_act(cfg, spec)
        params = init_act(model, jax.random.key(1))
        inputs = dummy_inputs(cfg, spec, batch=2)
        inputs = inputs.replace(
            features=jnp.asarray(rng.normal(size=inputs.features.shape), jnp.float32)
        )
        batch = ACTBatch(inputs, jnp.ones((2, 4, 3)), jnp.zeros((2, 4), bool), jnp.zeros((2, 4)))
        loss, _ = jax.jit(
            lambda p, b, model=model, cfg=cfg: act_loss(
                p, b, jax.random.key(0), model=model, cfg=cfg
            )
        )(params, batch)
        assert np.isfinite(loss), cfg
        assert ("img_pos" in params) == (cfg.image_pos_embedding == "learned")
        assert ("map_proj" in params) == cfg.cross_attention
        assert "vae_cls" not in params and "encoder_norm" in params


def test_failed_episodes_train_the_end_head_only(tiny):
    """A sample of a failed episode (imitate 0) adds nothing to the action L1, whatever its
    actions; its end BCE still counts. `make_train_arrays` zeroes a failed episode's end labels."""
    from skills.act.arrays import make_train_arrays
    from skills.data.normalize import dataset_norm_stats
    from skills.data.synthetic import make_synthetic_episode

    cfg, _, params = tiny
    batch = _batch(cfg, np.random.default_rng(0))
    model = make_act(cfg, SPEC)
    weights = jnp.asarray([1.0, 1.0, 0.0])
    base = act_eval_loss(params, dataclasses.replace(batch, imitate=weights), model=model, cfg=cfg)
    wild = dataclasses.replace(batch, actions=batch.actions.at[2].add(100.0), imitate=weights)
    moved = act_eval_loss(params, wild, model=model, cfg=cfg)
    assert float(moved["val/l1"]) == pytest.approx(float(base["val/l1"]))
    assert float(moved["val/end_bce"]) == pytest.approx(float(base["val/end_bce"]))
    plain = act_eval_loss(params, dataclasses.replace(wild, imitate=None), model=model, cfg=cfg)
    assert float(plain["val/l1"]) > float(base["val/l1"]) + 10

    eps = [make_synthetic_episode(i, length=12, image_hw=(8, 8)) for i in range(2)]
    eps[1] = dataclasses.replace(eps[1], success=False)
    stats = dataset_norm_stats(eps, proprio="robot")
    feats = np.zeros((24, 2, 1, 1, 4), np.float16)
    arrays = make_train_arrays(eps, feats, stats, None, proprio="robot")
    assert arrays.end[:12].sum() == eps[0].end.sum() > 0 and arrays.end[12:].sum() == 0
    np.testing.assert_array_equal(arrays.imitate, [1.0] * 12 + [0.0] * 12)


def test_the_localisation_head_trains_and_leaves_the_actions_alone(tiny):
    """`target_weight` adds a head on the encoder's state token: its L1 joins the training loss
    (not val/loss, which stays comparable), a batch without targets is an error, and the
    actions come from the same network, so the deployed chunk does not depend on the head."""
    import optax

    cfg, _, _ = tiny
    head_cfg = dataclasses.replace(cfg, target_weight=2.0, dropout=0.0, use_vae=False)
    model = make_act(head_cfg, SPEC)
    params = init_act(model, jax.random.key(0))
    assert params["target_head"]["kernel"].shape[-1] == 3
    rng = np.random.default_rng(1)
    batch = _batch(cfg, rng)
    target = batch.inputs.state[:, :3] * 0.5  # learnable from the state token
    batch = dataclasses.replace(batch, target=target)
    key = jax.random.key(1)
    loss, m = act_loss(params, batch, key, model=model, cfg=head_cfg)
    rest = m["train/l1"] + head_cfg.kl_weight * m["train/kl"] + m["train/end_bce"]
    assert float(loss) == pytest.approx(float(rest + 2.0 * m["train/target_l1"]), rel=1e-5)
    v = act_eval_loss(params, batch, model=model, cfg=head_cfg)
    assert float(v["val/loss"]) == pytest.approx(float(v["val/l1"] + v["val/end_bce"]), rel=1e-5)
    with pytest.raises(ValueError, match="needs the batch's target"):
        act_loss(params, dataclasses.replace(batch, target=None), key, model=model, cfg=head_cfg)

    # Gradient steps on the head's loss alone lower it; the action head's weights get none.
    opt = optax.adam(1e-2)
    state = opt.init(params)

    def head_loss(p):
        _, aux = model.apply({"params": p}, batch.inputs, train=False)
        return jnp.mean(jnp.abs(aux["target"] - target))

    first = float(head_loss(params))
    p = params
    for _ in range(60):
        g = jax.grad(head_loss)(p)
        assert not np.any(np.asarray(g["action_head"]["kernel"]))
        upd, state = opt.update(g, state, p)
        p = optax.apply_updates(p, upd)
    assert float(head_loss(p)) < 0.5 * first


def test_the_pointing_head_learns_which_token_shows_the_target(tiny):
    """`point_weight` adds a per-token head on the image tokens: its cross-entropy over each
    camera's tokens joins the training loss (not val/loss), unlabelled (-1) pairs count for
    nothing, a batch without labels is an error, and training it lowers the loss."""
    import optax

    cfg, _, _ = tiny
    head_cfg = dataclasses.replace(cfg, point_weight=0.5, dropout=0.0, use_vae=False)
    model = make_act(head_cfg, SPEC)
    params = init_act(model, jax.random.key(0))
    rng = np.random.default_rng(2)
    batch = _batch(cfg, rng, b=3)
    n_tok = SPEC.grid[0] * SPEC.grid[1]
    # The token whose first feature is largest, per camera: learnable from the tokens alone.
    feats = np.asarray(batch.inputs.features, np.float32).reshape(3, 2, n_tok, -1)
    label = np.argmax(feats[..., 0], axis=-1).astype(np.int32)  # (B, n_cam)
    label[0, 1] = -1  # the target out of the wrist camera's view in frame 0
    batch = dataclasses.replace(batch, point=jnp.asarray(label))
    key = jax.random.key(1)
    _, aux = model.apply({"params": params}, batch.inputs, train=False)
    assert aux["point"].shape == (3, 2, n_tok)
    loss, m = act_loss(params, batch, key, model=model, cfg=head_cfg)
    rest = m["train/l1"] + head_cfg.kl_weight * m["train/kl"] + m["train/end_bce"]
    assert float(loss) == pytest.approx(float(rest + 0.5 * m["train/point_ce"]), rel=1e-5)
    logits = np.asarray(aux["point"], np.float64)
    logp = logits - np.log(np.exp(logits).sum(-1, keepdims=True))
    known = [(i, j) for i in range(3) for j in range(2) if label[i, j] >= 0]
    ce = -np.mean([logp[i, j, label[i, j]] for i, j in known])  # 5 labelled pairs, not 6
    v = act_eval_loss(params, batch, model=model, cfg=head_cfg)
    assert float(v["val/point_ce"]) == pytest.approx(ce, rel=1e-4)
    assert float(v["val/loss"]) == pytest.approx(float(v["val/l1"] + v["val/end_bce"]), rel=1e-5)
    with pytest.raises(ValueError, match="needs the batch's target tokens"):
        act_loss(params, dataclasses.replace(batch, point=None), key, model=model, cfg=head_cfg)

    opt = optax.adam(1e-2)
    state = opt.init(params)

    def point_ce(p):
        return act_eval_loss(p, batch, model=model, cfg=head_cfg)["val/point_ce"]

    p = params
    for _ in range(60):
        upd, state = opt.update(jax.grad(point_ce)(p), state, p)
        p = optax.apply_updates(p, upd)
    assert float(point_ce(p)) < 0.5 * ce
    assert float(act_eval_loss(p, batch, model=model, cfg=head_cfg)["val/point_acc"]) == 1.0
