"""ACT: the action-chunking CVAE transformer, with WildLMa's cross-attention map and end head.

Architecture (LeRobot's `modeling_act.py`, re-expressed in Flax):

- CVAE encoder (training only): a transformer over [cls, state, k normalised actions] with fixed
  1-D sinusoidal positions and a key-padding mask on actions past the episode end; the cls output
  gives (mu, log sigma^2) of a `latent_dim` Gaussian. At inference the latent is 0 (its prior mean).
- Transformer encoder over [latent, state] tokens (learned 1-D positions) and the image tokens of
  every camera: the frozen backbone's (h, w, C) map, projected to d_model by a 1x1 conv, with ACT's
  normalised 2-D sinusoidal positions (or learned ones) plus a learned camera embedding.
  Positions are added to queries and keys in every layer, as in DETR/ACT.
- Decoder: k zero queries with learned positions, self-attention, cross-attention to the encoder.
  Two heads per query: the action (A) and the 'end' logit.

The cross-attention map (text-image cosine, `cross_attention.py`) enters as its own 1x1 projection
summed with the feature projection. That is the same function as concatenating the map to the
features before one 1x1 conv (a linear map of a concatenation is the sum of linear maps); keeping it
separate lets the map be dropped out on its own and probed (`aux["map"]`).

Two speed options leave the default model unchanged (`ACTConfig` documents them):
`attention_impl` routes every attention layer through `jax.nn.dot_product_attention` ("xla", or
cuDNN's fused kernel with "cudnn") as flax's `attention_fn`, with the same params; `feature_pool`
average-pools each camera's map (and its cross-attention map) before tokenisation, so the encoder
sees p^2 times fewer image tokens.
"""

from __future__ import annotations

import functools
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from skills.act.config import ACTConfig, ACTSpec
from skills.act.cross_attention import cross_attention_map
from skills.act.layers import DecoderLayer, EncoderLayer, sinusoidal_1d, sinusoidal_2d


@struct.dataclass
class PolicyInputs:
    """What the policy sees at one time step (batched).

    Attributes:
      state: (B, S) normalised proprio.
      features: (B, n_cam, h, w, C) frozen backbone map per camera, in `cfg.cameras` order.
      text_emb: (B, N, D) text embeddings for the cross-attention map, or None without it.
    """

    state: jax.Array
    features: jax.Array
    text_emb: jax.Array | None = None


@struct.dataclass
class ACTOutput:
    """Attributes:
    actions: (B, k, A) normalised action chunk.
    end_logits: (B, k) logit that the skill has ended at each chunk step.
    """

    actions: jax.Array
    end_logits: jax.Array


def token_grid(cfg: ACTConfig, spec: ACTSpec) -> tuple[int, int]:
    """(h / p, w / p): each camera's image-token grid after `cfg.feature_pool` = p.

    Raises:
      ValueError: when p does not divide the backbone grid.
    """
    (h, w), p = spec.grid, cfg.feature_pool
    if h % p or w % p:
        raise ValueError(
            f"feature_pool={p} must divide the backbone's feature grid {spec.grid} (h and w)"
        )
    return h // p, w // p


def _avg_pool(x: jax.Array, p: int) -> jax.Array:
    """(..., h, w, C) -> (..., h / p, w / p, C): float32 means over non-overlapping p x p windows."""
    *lead, h, w, c = x.shape
    x = x.astype(jnp.float32).reshape(*lead, h // p, p, w // p, p, c)
    return x.mean(axis=(-4, -2))


class ACT(nn.Module):
    """The policy network. Build it with `make_act(cfg, spec)`.

    Attributes:
      cfg: hyperparameters.
      spec: input / output sizes.
    """

    cfg: ACTConfig
    spec: ACTSpec

    @nn.compact
    def __call__(
        self,
        inputs: PolicyInputs,
        actions: jax.Array | None = None,
        is_pad: jax.Array | None = None,
        *,
        train: bool,
    ) -> tuple[ACTOutput, dict[str, Any]]:
        """Predict an action chunk.

        Args:
          inputs: the observation (see `PolicyInputs`).
          actions: (B, k, A) normalised target chunk; used by the CVAE encoder when `train` and
            `cfg.use_vae`. Needs the "latent" rng.
          is_pad: (B, k) bool, chunk steps past the episode end (masked in the CVAE encoder).
          train: dropout and the CVAE posterior on (needs the "dropout" rng when dropout > 0).

        Returns:
          (ACTOutput, aux) with aux = {"mu", "log_sigma_x2": (B, latent) or None,
          "map": (B, n_cam, h / p, w / p, N) cross-attention map as the policy sees it (pooled by
          p = `cfg.feature_pool`, before map dropout), or None, "target": (B, 3) normalised
          target position of the localisation head (`cfg.target_weight` > 0), or None, "point":
          (B, n_cam, gh * gw) float32 logits of the pointing head (`cfg.point_weight` > 0), or
          None}.
        """
        cfg, spec = self.cfg, self.spec
        dt = jnp.dtype(cfg.dtype)
        d, k = cfg.d_model, cfg.chunk_size
        b, n_cam, h, w, c = inputs.features.shape
        if n_cam != len(cfg.cameras) or (h, w) != spec.grid or c != spec.feature_dim:
            raise ValueError(
                f"features have shape {inputs.features.shape}, expected (B, {len(cfg.cameras)}, "
                f"{spec.grid[0]}, {spec.grid[1]}, {spec.feature_dim}) for cameras {cfg.cameras}"
            )
        if inputs.state.shape != (b, spec.state_dim):
            raise ValueError(
                f"state has shape {inputs.state.shape}, expected ({b}, {spec.state_dim})"
            )
        state = inputs.state.astype(dt)
        p = cfg.feature_pool
        gh, gw = token_grid(cfg, spec)

        # ---- CVAE encoder -----------------------------------------------------------------------
        mu = log_sigma_x2 = None
        if cfg.use_vae and train:
            if actions is None:
                raise ValueError("training with use_vae needs the target action chunk")
            if is_pad is None:
                is_pad = jnp.zeros((b, k), bool)
            cls_tok = self.param("vae_cls", nn.initializers.normal(1.0), (1, 1, d))
            tokens = jnp.concatenate(
                [
                    jnp.broadcast_to(cls_tok, (b, 1, d)).astype(dt),
                    nn.Dense(d, dtype=dt, name="vae_state_proj")(state)[:, None],
                    nn.Dense(d, dtype=dt, name="vae_action_proj")(actions.astype(dt)),
                ],
                axis=1,
            )  # (B, 2 + k, d)
            pos = jnp.asarray(sinusoidal_1d(2 + k, d), dt)[None]
            keep = jnp.concatenate([jnp.ones((b, 2), bool), ~is_pad], axis=1)  # (B, 2 + k)
            mask = keep[:, None, None, :]
            for i in range(cfg.n_vae_encoder_layers):
                tokens = EncoderLayer(cfg, name=f"vae_encoder_{i}")(tokens, pos, mask, train=train)
            if cfg.pre_norm:
                tokens = nn.LayerNorm(dtype=dt, name="vae_encoder_norm")(tokens)
            stats = nn.Dense(2 * cfg.latent_dim, name="vae_latent_proj")(tokens[:, 0])
            stats = stats.astype(jnp.float32)
            mu, log_sigma_x2 = stats[:, : cfg.latent_dim], stats[:, cfg.latent_dim :]
            eps = jax.random.normal(self.make_rng("latent"), mu.shape)
            latent = mu + jnp.exp(0.5 * log_sigma_x2) * eps
        else:
            latent = jnp.zeros((b, cfg.latent_dim), jnp.float32)

        # ---- image tokens -----------------------------------------------------------------------
        feats = inputs.features  # (B, n_cam, h, w, C)
        if p > 1:
            feats = _avg_pool(feats, p)  # (B, n_cam, gh, gw, C)
        img = nn.Dense(d, dtype=dt, name="img_proj")(feats.astype(dt))  # (B, n_cam, gh, gw, d)
        attn_map = None
        if cfg.cross_attention:
            if inputs.text_emb is None:
                raise ValueError(
                    "cross_attention=True needs text embeddings (PolicyInputs.text_emb)"
                )
            if inputs.text_emb.shape[1:] != (cfg.n_texts, spec.text_dim):
                raise ValueError(
                    f"text_emb has shape {inputs.text_emb.shape}, expected "
                    f"(B, n_texts={cfg.n_texts}, {spec.text_dim})"
                )
            attn_map = cross_attention_map(inputs.features, inputs.text_emb)  # (B, n_cam, h, w, N)
            if p > 1:
                attn_map = _avg_pool(attn_map, p)  # (B, n_cam, gh, gw, N)
            dropped = nn.Dropout(cfg.map_dropout)(attn_map, deterministic=not train)
            img = img + nn.Dense(d, use_bias=False, dtype=dt, name="map_proj")(dropped.astype(dt))
        if cfg.image_pos_embedding == "sinusoidal":
            img_pos = jnp.asarray(sinusoidal_2d(gh, gw, d), dt)[None]  # (1, gh, gw, d)
            img_pos = jnp.broadcast_to(img_pos, (n_cam, gh, gw, d))
        else:
            img_pos = self.param(
                "img_pos", nn.initializers.normal(0.02), (n_cam, gh, gw, d)
            ).astype(dt)
        if cfg.camera_embedding:
            cam = self.param("camera_embed", nn.initializers.normal(0.02), (n_cam, 1, 1, d))
            img_pos = img_pos + cam.astype(dt)
        img = img.reshape(b, n_cam * gh * gw, d)
        img_pos = img_pos.reshape(1, n_cam * gh * gw, d)

        # ---- transformer encoder ----------------------------------------------------------------
        tokens = jnp.concatenate(
            [
                nn.Dense(d, dtype=dt, name="latent_proj")(latent.astype(dt))[:, None],
                nn.Dense(d, dtype=dt, name="state_proj")(state)[:, None],
                img,
            ],
            axis=1,
        )  # (B, 2 + n_cam gh gw, d)
        pos_1d = self.param("pos_1d", nn.initializers.normal(1.0), (2, d)).astype(dt)
        pos = jnp.concatenate([pos_1d[None], img_pos], axis=1)  # (1, 2 + n_cam gh gw, d)
        for i in range(cfg.n_encoder_layers):
            tokens = EncoderLayer(cfg, name=f"encoder_{i}")(tokens, pos, train=train)
        if cfg.pre_norm:
            tokens = nn.LayerNorm(dtype=dt, name="encoder_norm")(tokens)
        target = None
        if cfg.target_weight > 0:  # training-only localisation head (ACTConfig.target_weight)
            t = nn.gelu(nn.Dense(d, dtype=dt, name="target_hidden")(tokens[:, 1]))
            target = nn.Dense(3, name="target_head")(t).astype(jnp.float32)
        point = None
        if cfg.point_weight > 0:  # training-only pointing head (ACTConfig.point_weight)
            logits = nn.Dense(1, name="point_head")(tokens[:, 2:])[..., 0].astype(jnp.float32)
            point = logits.reshape(b, n_cam, gh * gw)

        # ---- decoder ----------------------------------------------------------------------------
        query_pos = self.param("query_pos", nn.initializers.normal(1.0), (k, d)).astype(dt)[None]
        x = jnp.zeros((b, k, d), dt)
        for i in range(cfg.n_decoder_layers):
            x = DecoderLayer(cfg, name=f"decoder_{i}")(x, tokens, query_pos, pos, train=train)
        x = nn.LayerNorm(dtype=dt, name="decoder_norm")(x)
        out_actions = nn.Dense(spec.action_dim, name="action_head")(x).astype(jnp.float32)
        end_logits = nn.Dense(1, name="end_head")(x)[..., 0].astype(jnp.float32)
        aux = {"mu": mu, "log_sigma_x2": log_sigma_x2, "map": attn_map, "target": target,
               "point": point}  # fmt: skip
        return ACTOutput(actions=out_actions, end_logits=end_logits), aux


def make_act(cfg: ACTConfig, spec: ACTSpec) -> ACT:
    """The policy module for a config and a data spec."""
    if cfg.cross_attention and spec.text_dim != spec.feature_dim:
        raise ValueError(
            f"cross_attention needs the image map in the text embedding space, but feature_dim="
            f"{spec.feature_dim} and text_dim={spec.text_dim}; use a CLIP backbone or turn "
            "cross_attention off"
        )
    token_grid(cfg, spec)
    return ACT(cfg, spec)


def dummy_inputs(cfg: ACTConfig, spec: ACTSpec, batch: int = 1) -> PolicyInputs:
    """Zero inputs of the right shapes (for `init` and shape checks)."""
    h, w = spec.grid
    return PolicyInputs(
        state=jnp.zeros((batch, spec.state_dim)),
        features=jnp.zeros((batch, len(cfg.cameras), h, w, spec.feature_dim)),
        text_emb=jnp.ones((batch, cfg.n_texts, spec.text_dim)) if cfg.cross_attention else None,
    )


def init_act(model: ACT, key: jax.Array):
    """Initial params of `model` (the CVAE encoder included)."""
    return _jitted_init(model.cfg, model.spec)(key)


@functools.lru_cache(maxsize=32)
def _jitted_init(cfg: ACTConfig, spec: ACTSpec):
    # One compiled init per (config, spec): re-initialising the same policy (sweeps, tests,
    # resumed runs) does not compile again. The dummy inputs are made inside `init`: built here,
    # under a caller's trace (`jax.eval_shape(lambda k: init_act(...))`), the cache kept tracers.
    model = ACT(cfg, spec)

    @jax.jit
    def init(key):
        inputs = dummy_inputs(cfg, spec)
        actions = jnp.zeros((1, cfg.chunk_size, spec.action_dim))
        key_p, key_l, key_d = jax.random.split(key, 3)
        rngs = {"params": key_p, "latent": key_l, "dropout": key_d}
        return model.init(rngs, inputs, actions, train=True)["params"]

    return init
