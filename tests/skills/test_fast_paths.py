"""Fast paths of the skill policy: fused attention and token pooling, checked against the default.

The golden file `data/act_golden_pre_fast_paths.npz` holds a tiny ACT's config, params, inputs and
outputs written by the code before `attention_impl` and `feature_pool` existed (commit 303c757).
Regenerate it only when the default path is meant to change:
`PYTHONPATH=. python tests/skills/test_fast_paths.py --regen`.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments import bench_skill as bench
from skills.act.checkpoint import check_params_match
from skills.act.config import ACTConfig, ACTSpec
from skills.act.cross_attention import cross_attention_map
from skills.act.features import cache_key
from skills.act.model import PolicyInputs, init_act, make_act, token_grid
from skills.encoders import EncoderConfig, make_clip
from skills.encoders.api import ImageEncoder
from skills.encoders.clip import ClipVision
from skills.encoders.layers import Transformer, causal_mask, check_attention_impl

ROOT = Path(__file__).resolve().parents[2]

GOLDEN = Path(__file__).parent / "data" / "act_golden_pre_fast_paths.npz"
GOLDEN_SPEC = ACTSpec(state_dim=5, action_dim=3, feature_dim=8, grid=(4, 6), text_dim=8)


def _golden_cfg() -> ACTConfig:
    return ACTConfig.smoke(
        chunk_size=4, n_action_steps=4, d_model=16, dim_feedforward=32, latent_dim=4, n_texts=2
    )


def _golden_batch(cfg: ACTConfig, spec: ACTSpec, b: int = 3):
    rng = np.random.default_rng(0)
    h, w = spec.grid
    inputs = PolicyInputs(
        state=jnp.asarray(rng.normal(size=(b, spec.state_dim)), jnp.float32),
        features=jnp.asarray(rng.normal(size=(b, 2, h, w, spec.feature_dim)), jnp.float16),
        text_emb=jnp.asarray(rng.normal(size=(b, cfg.n_texts, spec.text_dim)), jnp.float32),
    )
    actions = jnp.asarray(rng.normal(size=(b, cfg.chunk_size, spec.action_dim)), jnp.float32)
    is_pad = jnp.asarray([[False] * 4, [False, False, True, True], [False, True, True, True]])
    return inputs, actions, is_pad


def _outputs(model, params, inputs, actions, is_pad) -> dict[str, np.ndarray]:
    """Inference and deterministic training (dropout 0, fixed latent key) outputs."""
    infer, _ = model.apply({"params": params}, inputs, train=False)
    train, aux = model.apply(
        {"params": params},
        inputs,
        actions,
        is_pad,
        train=True,
        rngs={"latent": jax.random.key(7), "dropout": jax.random.key(8)},
    )
    return {
        "infer_actions": np.asarray(infer.actions),
        "infer_end": np.asarray(infer.end_logits),
        "train_actions": np.asarray(train.actions),
        "train_end": np.asarray(train.end_logits),
        "train_mu": np.asarray(aux["mu"]),
    }


def _write_golden() -> None:
    cfg, spec = _golden_cfg(), GOLDEN_SPEC
    model = make_act(cfg, spec)
    params = init_act(model, jax.random.key(0))
    inputs, actions, is_pad = _golden_batch(cfg, spec)
    flat = {
        "params/" + jax.tree_util.keystr(p): np.asarray(x)
        for p, x in jax.tree_util.tree_flatten_with_path(params)[0]
    }
    outs = _outputs(model, params, inputs, actions, is_pad)
    meta = {"act": cfg.to_json(), "spec": spec.to_json(), "jax": jax.__version__}
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(GOLDEN, meta=np.asarray(json.dumps(meta)), **flat, **outs)
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size} bytes)")


def _load_golden():
    data = np.load(GOLDEN)
    meta = json.loads(str(data["meta"]))
    cfg, spec = ACTConfig.from_json(meta["act"]), ACTSpec.from_json(meta["spec"])
    model = make_act(cfg, spec)
    template = jax.eval_shape(lambda k: init_act(model, k), jax.random.key(0))
    params = jax.tree_util.tree_map_with_path(
        lambda p, _: jnp.asarray(data["params/" + jax.tree_util.keystr(p)]), template
    )
    return data, meta, cfg, spec, model, params


def test_golden_default_path_unchanged():
    """A config written before the new fields loads, and the default path gives the old outputs
    within float32 rounding. Not bit for bit, even on the jax version that wrote them: XLA's CPU
    code differs by processor (a 2-core AMD EPYC machine, 2026-12-17, same jax 0.10.2, gave
    `infer_actions` 6.3e-7 off in 30 of 36 entries), and a changed default path is orders of
    magnitude further off."""
    data, meta, cfg, spec, model, params = _load_golden()
    assert "attention_impl" not in meta["act"] and "feature_pool" not in meta["act"]
    assert (cfg.attention_impl, cfg.attention_dropout, cfg.feature_pool) == ("einsum", None, 1)
    outs = _outputs(model, params, *_golden_batch(cfg, spec))
    for name, got in outs.items():
        np.testing.assert_allclose(got, data[name], rtol=1e-5, atol=1e-5, err_msg=name)
    # Same params for every speed option (sinusoidal positions): old checkpoints load into them.
    for impl, pool in (("xla", 1), ("einsum", 2), ("xla", 2)):
        other = make_act(dataclasses.replace(cfg, attention_impl=impl, feature_pool=pool), spec)
        check_params_match(
            params, jax.eval_shape(lambda k, m=other: init_act(m, k), jax.random.key(0)), "golden"
        )


def test_config_fields():
    cfg = ACTConfig(dtype="bfloat16", attention_impl="cudnn", attention_dropout=0.0, feature_pool=2)
    assert ACTConfig.from_json(json.loads(json.dumps(cfg.to_json()))) == cfg
    assert ACTConfig().attention_dropout_rate == 0.1  # None takes `dropout`, as before
    assert ACTConfig(attention_dropout=0.0).attention_dropout_rate == 0.0
    with pytest.raises(
        ValueError, match="ACTConfig.attention_impl cudnn needs ACTConfig.dtype bfloat16"
    ):
        ACTConfig(attention_impl="cudnn")
    with pytest.raises(ValueError, match="ACTConfig.attention_impl='flash' unknown"):
        ACTConfig(attention_impl="flash")
    with pytest.raises(ValueError, match="attention_dropout"):
        ACTConfig(attention_dropout=1.0)
    with pytest.raises(ValueError, match="feature_pool"):
        ACTConfig(feature_pool=0)
    with pytest.raises(ValueError, match="must divide"):
        make_act(ACTConfig.smoke(feature_pool=4), GOLDEN_SPEC)  # grid (4, 6)
    check_attention_impl("cudnn", jnp.bfloat16)
    with pytest.raises(ValueError, match="no float32 kernel"):
        check_attention_impl("cudnn", jnp.float32)


@pytest.mark.parametrize("pre_norm", [False, True])
def test_xla_attention_matches_einsum(pre_norm):
    """attention_impl="xla" (jax.nn.dot_product_attention) = the flax path, same params, both in
    inference and in deterministic training (CVAE encoder with its key-padding mask)."""
    base = dataclasses.replace(_golden_cfg(), pre_norm=pre_norm, n_encoder_layers=2)
    spec = GOLDEN_SPEC
    ref_model = make_act(base, spec)
    params = init_act(ref_model, jax.random.key(1))
    xla_model = make_act(dataclasses.replace(base, attention_impl="xla"), spec)
    check_params_match(
        params, jax.eval_shape(lambda k: init_act(xla_model, k), jax.random.key(1)), "xla"
    )
    batch = _golden_batch(base, spec)
    assert bool(batch[2].any())  # some chunk steps are padded: the mask is exercised
    ref, got = _outputs(ref_model, params, *batch), _outputs(xla_model, params, *batch)
    for name in ref:
        np.testing.assert_allclose(got[name], ref[name], rtol=1e-5, atol=1e-5, err_msg=name)


def test_fused_attention_and_dropout():
    """The fused impls refuse attention-weight dropout in training, run any config in inference,
    and with attention_dropout=0 keep residual / FFN dropout exactly as the flax path does."""
    spec = GOLDEN_SPEC
    cfg = dataclasses.replace(_golden_cfg(), dropout=0.1)
    inputs, actions, is_pad = _golden_batch(cfg, spec)
    rngs = {"latent": jax.random.key(7), "dropout": jax.random.key(8)}
    fused = make_act(dataclasses.replace(cfg, attention_impl="xla"), spec)
    params = init_act(make_act(cfg, spec), jax.random.key(0))
    with pytest.raises(ValueError, match="attention_dropout=0.0"):
        fused.apply({"params": params}, inputs, actions, is_pad, train=True, rngs=rngs)
    ref_inf, _ = make_act(cfg, spec).apply({"params": params}, inputs, train=False)
    got_inf, _ = fused.apply({"params": params}, inputs, train=False)
    np.testing.assert_allclose(got_inf.actions, ref_inf.actions, rtol=1e-5, atol=1e-5)

    no_attn_drop = dataclasses.replace(cfg, attention_dropout=0.0)
    ref, _ = make_act(no_attn_drop, spec).apply(
        {"params": params}, inputs, actions, is_pad, train=True, rngs=rngs
    )
    fused = make_act(dataclasses.replace(no_attn_drop, attention_impl="xla"), spec)
    got, _ = fused.apply({"params": params}, inputs, actions, is_pad, train=True, rngs=rngs)
    np.testing.assert_allclose(got.actions, ref.actions, rtol=1e-5, atol=1e-5)
    assert not np.allclose(got.actions, ref_inf.actions)  # dropout did act


@pytest.mark.skipif(jax.default_backend() == "gpu", reason="checks the non-GPU error")
def test_cudnn_off_gpu_is_a_clear_error():
    cfg = dataclasses.replace(
        _golden_cfg(), dtype="bfloat16", attention_impl="cudnn", attention_dropout=0.0
    )
    model = make_act(cfg, GOLDEN_SPEC)
    params = init_act(make_act(_golden_cfg(), GOLDEN_SPEC), jax.random.key(0))
    inputs, _, _ = _golden_batch(cfg, GOLDEN_SPEC)
    with pytest.raises(ValueError, match="needs an NVIDIA GPU.*attention_impl='xla'"):
        model.apply({"params": params}, inputs, train=False)


def test_encoder_xla_attention_matches_einsum():
    """CLIP image tower (dense and pooled) and a causally masked stack: "xla" = "einsum"."""
    enc_cfg = EncoderConfig.smoke("clip")
    encoder, _ = make_clip(enc_cfg)
    params = encoder.init(jax.random.key(0))["visual"]
    x = jnp.asarray(np.random.default_rng(0).normal(size=(2, 64, 64, 3)), jnp.float32)
    for method in (ClipVision.dense, ClipVision.__call__):
        ref = ClipVision(enc_cfg.spec).apply({"params": params}, x, method=method)
        got = ClipVision(enc_cfg.spec, attention_impl="xla").apply(
            {"params": params}, x, method=method
        )
        np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-5)
    tokens = jnp.asarray(np.random.default_rng(1).normal(size=(2, 5, 16)), jnp.float32)
    stack = Transformer(width=16, layers=2, heads=2, mlp_dim=32)
    tparams = stack.init(jax.random.key(2), tokens)
    mask = causal_mask(5)
    ref = stack.apply(tparams, tokens, mask)
    got = Transformer(16, 2, 2, 32, attention_impl="xla").apply(tparams, tokens, mask)
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-5)
    # the mask matters: the first token sees only itself
    later = tokens.at[:, 1:].set(0.0)
    np.testing.assert_allclose(
        Transformer(16, 2, 2, 32, attention_impl="xla").apply(tparams, later, mask)[:, 0],
        got[:, 0],
        rtol=1e-5,
        atol=1e-5,
    )


@pytest.mark.parametrize("backbone", ["clip", "dinov2"])
def test_encoder_config_attention_impl(backbone):
    """`EncoderConfig.attention_impl` reaches the ViT tower through `ImageEncoder`: "xla" gives
    the einsum features; "cudnn" with a float32 tower is refused; the cache key ignores it."""
    cfg = EncoderConfig.smoke(backbone)
    plain = ImageEncoder(cfg)
    params = plain.init(jax.random.key(0))
    x = jnp.asarray(np.random.default_rng(0).random((2, cfg.image_size, cfg.image_size, 3)))
    fused = ImageEncoder(dataclasses.replace(cfg, attention_impl="xla"))
    assert fused._module().attention_impl == "xla"
    np.testing.assert_allclose(fused(params, x), plain(params, x), rtol=1e-5, atol=1e-5)
    with pytest.raises(
        ValueError, match="EncoderConfig.attention_impl cudnn needs EncoderConfig.dtype bfloat16"
    ):
        dataclasses.replace(cfg, attention_impl="cudnn")
    keyed = dataclasses.asdict(dataclasses.replace(cfg, attention_impl="xla"))
    assert cache_key(keyed, "w", "d", ["head"]) == cache_key(
        dataclasses.asdict(cfg), "w", "d", ["head"]
    )


def test_train_skill_encoder_flags():
    """`train_skill.py --encoder-dtype/--encoder-attention-impl` reach the backbone's config."""
    from experiments.train_skill import TrainSkillConfig, parse_args

    cfg = parse_args(["--preset", "smoke", "--encoder-dtype", "bfloat16"])
    enc = cfg.encoder_config
    assert (enc.dtype, enc.attention_impl) == ("bfloat16", "einsum")
    # Without weights the default CLIP is the shipped sim CLIP; the flags reach it all the same.
    enc = parse_args(["--encoder-attention-impl", "xla"]).encoder_config
    assert (enc.dtype, enc.attention_impl, enc.variant) == ("float32", "xla", "sim")
    enc = parse_args(["--variant", "B/16", "--encoder-attention-impl", "xla"]).encoder_config
    assert (enc.dtype, enc.attention_impl, enc.variant) == ("float32", "xla", "B/16")
    with pytest.raises(ValueError, match="cudnn needs --encoder-dtype bfloat16"):
        TrainSkillConfig(encoder_attention_impl="cudnn")


def _avg_pool_np(x: np.ndarray, p: int) -> np.ndarray:
    *lead, h, w, c = x.shape
    return x.reshape(*lead, h // p, p, w // p, p, c).mean(axis=(-4, -2))


def test_feature_pool_shapes():
    spec = GOLDEN_SPEC  # grid (4, 6)
    cfg = dataclasses.replace(_golden_cfg(), feature_pool=2, image_pos_embedding="learned")
    assert token_grid(cfg, spec) == (2, 3)
    model = make_act(cfg, spec)
    params = init_act(model, jax.random.key(0))
    assert params["img_pos"].shape == (2, 2, 3, cfg.d_model)  # sized to the pooled grid
    inputs, actions, is_pad = _golden_batch(cfg, spec)
    out, aux = model.apply({"params": params}, inputs, train=False)
    assert out.actions.shape == (3, cfg.chunk_size, spec.action_dim)
    assert aux["map"].shape == (3, 2, 2, 3, cfg.n_texts)
    # the map is computed at full resolution, then pooled (the mean of per-patch cosines)
    full = np.asarray(cross_attention_map(inputs.features, inputs.text_emb))
    np.testing.assert_allclose(aux["map"], _avg_pool_np(full, 2), atol=1e-6)
    out, _ = model.apply(
        {"params": params}, inputs, actions, is_pad, train=True, rngs={"latent": jax.random.key(0)}
    )
    assert np.isfinite(np.asarray(out.actions)).all()


def test_feature_pool_is_pooling_the_input():
    """Without the map, pool 2 on a (4, 6) grid = pool 1 on the 2x2-averaged (2, 3) features."""
    cfg = dataclasses.replace(_golden_cfg(), cross_attention=False)
    spec = dataclasses.replace(GOLDEN_SPEC, text_dim=0)
    pooled_spec = dataclasses.replace(spec, grid=(2, 3))
    pooled = make_act(dataclasses.replace(cfg, feature_pool=2), spec)
    plain = make_act(cfg, pooled_spec)
    params = init_act(plain, jax.random.key(3))
    inputs, actions, is_pad = _golden_batch(cfg, spec)
    inputs = inputs.replace(text_emb=None)
    small = inputs.replace(
        features=jnp.asarray(_avg_pool_np(np.asarray(inputs.features, np.float32), 2))
    )
    for train in (False, True):
        kw = dict(rngs={"latent": jax.random.key(0)}) if train else {}
        args = (actions, is_pad) if train else ()
        got, _ = pooled.apply({"params": params}, inputs, *args, train=train, **kw)
        ref, _ = plain.apply({"params": params}, small, *args, train=train, **kw)
        np.testing.assert_allclose(got.actions, ref.actions, rtol=1e-5, atol=1e-5)


def test_bench_flags(tmp_path):
    out = tmp_path / "b.json"
    argv = ["--tiny", "--attention-impl", "einsum", "cudnn", "--feature-pool", "1", "2"]
    cfg = bench.parse_args([*argv, "--dtypes", "bfloat16", "--out", str(out)])
    assert cfg.attention_impls == ("einsum", "cudnn") and cfg.feature_pools == (1, 2)
    assert cfg.out == str(out) and cfg.attention_dropout is None
    assert cfg.encoder_dtype == "float32"
    assert bench.parse_args([*argv, "--encoder-dtype", "bfloat16"]).encoder_dtype == "bfloat16"
    with pytest.raises(ValueError, match="needs --encoder-dtype bfloat16"):
        bench.parse_args([*argv, "--encoder-attention-impl", "cudnn"])
    names = [bench.variant_name(*v) for v in cfg.variants()]
    assert names == [
        "bfloat16",
        "bfloat16/einsum/pool2",
        "bfloat16/cudnn/pool1",
        "bfloat16/cudnn/pool2",
    ]
    base = ACTConfig()
    fused = bench._variant_config(base, cfg, "bfloat16", "cudnn", 2)
    assert (fused.attention_dropout, fused.feature_pool, fused.dtype) == (0.0, 2, "bfloat16")
    assert bench._variant_config(base, cfg, "bfloat16", "einsum", 1) == dataclasses.replace(
        base, dtype="bfloat16"
    )
    with pytest.raises(ValueError, match="--attention-dropout 0"):
        bench.parse_args([*argv, "--attention-dropout", "0.1"])
    if jax.default_backend() != "gpu":
        with pytest.raises(SystemExit, match="needs an NVIDIA GPU"):
            bench.main(cfg)


@pytest.mark.slow
def test_bench_tiny_fast_paths(tmp_path):
    """The speed variants run end to end at tiny size on CPU (xla stands in for cudnn)."""
    out = tmp_path / "b.json"
    cfg = bench.parse_args(
        ["--tiny", "--no-lerobot", "--dtypes", "float32", "--iters", "2", "--batch-sizes", "4"]
        + ["--attention-impl", "xla", "--feature-pool", "2", "--no-train-e2e", "--out", str(out)]
    )
    result = bench.main(cfg)
    res = result["ours"]["float32/xla/pool2"]
    assert res["variant"]["encoder_attention_impl"] == "xla"
    assert res["act_config"]["feature_pool"] == 2 and res["image_tokens"] == 2 * 2 * 2
    assert res["train_cached"]["4"]["samples_per_s"] > 0 and res["train_end_to_end"] == {}
    assert json.loads((tmp_path / "b.partial.json").read_text())["ours"]["float32/xla/pool2"]


if __name__ == "__main__":
    if sys.argv[1:] == ["--regen"]:
        _write_golden()
    else:
        sys.exit("usage: python tests/skills/test_fast_paths.py --regen")
