"""Transformer layers of the ACT policy: fixed positions, attention, the encoder and decoder layers.

The layers follow LeRobot's `modeling_act.py` (DETR-style: positions are added to queries and keys
in every layer; post-norm unless `ACTConfig.pre_norm`). `ACTConfig.attention_impl` chooses how
the attention core runs (`skills.encoders.layers.AttentionImpl`), with the same params.
"""

from __future__ import annotations

import functools
import math

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from skills.act.config import ACTConfig
from skills.encoders.layers import dot_product_attention

xavier = nn.initializers.xavier_uniform()


def sinusoidal_1d(n: int, d: int) -> np.ndarray:
    """(n, d) fixed sine/cosine positions of 'Attention is all you need'."""
    pos = np.arange(n)[:, None]
    angle = pos / np.power(10000.0, 2 * (np.arange(d) // 2) / d)[None, :]
    out = np.zeros((n, d), np.float32)
    out[:, 0::2] = np.sin(angle[:, 0::2])
    out[:, 1::2] = np.cos(angle[:, 1::2])
    return out


def sinusoidal_2d(h: int, w: int, d: int) -> np.ndarray:
    """(h, w, d) ACT's 2-D positions: y and x each normalised to (0, 2 pi], d/2 channels each."""
    half = d // 2
    eps, two_pi = 1e-6, 2 * math.pi
    y = np.arange(1, h + 1, dtype=np.float64)[:, None].repeat(w, 1)
    x = np.arange(1, w + 1, dtype=np.float64)[None, :].repeat(h, 0)
    y = y / (h + eps) * two_pi
    x = x / (w + eps) * two_pi
    inv_freq = 10000.0 ** (2 * (np.arange(half) // 2) / half)

    def embed(r):
        r = r[..., None] / inv_freq  # (h, w, half)
        return np.stack([np.sin(r[..., 0::2]), np.cos(r[..., 1::2])], -1).reshape(h, w, half)

    return np.concatenate([embed(y), embed(x)], -1).astype(np.float32)


class _FFN(nn.Module):
    cfg: ACTConfig

    @nn.compact
    def __call__(self, x, *, train: bool):
        act = nn.relu if self.cfg.feedforward_activation == "relu" else nn.gelu
        dt = jnp.dtype(self.cfg.dtype)
        x = nn.Dense(self.cfg.dim_feedforward, kernel_init=xavier, dtype=dt, name="linear1")(x)
        x = nn.Dropout(self.cfg.dropout)(act(x), deterministic=not train)
        return nn.Dense(self.cfg.d_model, kernel_init=xavier, dtype=dt, name="linear2")(x)


def _jax_attention(
    query: jax.Array,
    key: jax.Array,
    value: jax.Array,
    mask: jax.Array | None = None,
    dropout_rate: float = 0.0,
    deterministic: bool = True,
    *,
    impl: str,
) -> jax.Array:
    """flax `attention_fn` over `jax.nn.dot_product_attention`: q (B, T, N, H), k, v (B, S, N, H).

    Flax names the arguments it passes (it drops those absent from this signature), and asks
    for dropout only when `dropout_rate > 0` and not deterministic: that is the conflict.
    """
    if dropout_rate > 0.0 and not deterministic:
        raise ValueError(
            f"ACTConfig.attention_impl={impl!r} has no dropout on attention weights "
            f"(jax.nn.dot_product_attention), but training asks for attention dropout "
            f"{dropout_rate} (attention_dropout=None takes `dropout`). Set attention_dropout=0.0 "
            "(residual and FFN dropout keep `dropout`), or use attention_impl='einsum'"
        )
    return dot_product_attention(query, key, value, impl=impl, mask=mask)


def _attention(cfg: ACTConfig, name: str) -> nn.MultiHeadDotProductAttention:
    fused = {}
    if cfg.attention_impl != "einsum":
        fused["attention_fn"] = functools.partial(_jax_attention, impl=cfg.attention_impl)
    return nn.MultiHeadDotProductAttention(
        num_heads=cfg.n_heads,
        qkv_features=cfg.d_model,
        out_features=cfg.d_model,
        dropout_rate=cfg.attention_dropout_rate,
        kernel_init=xavier,
        dtype=jnp.dtype(cfg.dtype),
        name=name,
        **fused,
    )


class EncoderLayer(nn.Module):
    """Self-attention block; positions added to queries and keys (post- or pre-norm)."""

    cfg: ACTConfig

    @nn.compact
    def __call__(self, x, pos, mask=None, *, train: bool):
        cfg, det = self.cfg, not train
        dt = jnp.dtype(cfg.dtype)
        norm1, norm2 = nn.LayerNorm(dtype=dt, name="norm1"), nn.LayerNorm(dtype=dt, name="norm2")
        skip = x
        if cfg.pre_norm:
            x = norm1(x)
        qk = x + pos
        x = _attention(cfg, "self_attn")(qk, qk, x, mask=mask, deterministic=det)
        x = skip + nn.Dropout(cfg.dropout)(x, deterministic=det)
        if cfg.pre_norm:
            skip, x = x, norm2(x)
        else:
            x = norm1(x)
            skip = x
        x = skip + nn.Dropout(cfg.dropout)(_FFN(cfg, name="ffn")(x, train=train), deterministic=det)
        return x if cfg.pre_norm else norm2(x)


class DecoderLayer(nn.Module):
    """Self-attention over the queries, cross-attention to the encoder, FFN."""

    cfg: ACTConfig

    @nn.compact
    def __call__(self, x, memory, query_pos, memory_pos, *, train: bool):
        cfg, det = self.cfg, not train
        dt = jnp.dtype(cfg.dtype)
        norms = [nn.LayerNorm(dtype=dt, name=f"norm{i}") for i in (1, 2, 3)]
        drop = nn.Dropout(cfg.dropout)
        skip = x
        if cfg.pre_norm:
            x = norms[0](x)
        qk = x + query_pos
        x = skip + drop(
            _attention(cfg, "self_attn")(qk, qk, x, deterministic=det), deterministic=det
        )
        if cfg.pre_norm:
            skip, x = x, norms[1](x)
        else:
            x = norms[0](x)
            skip = x
        x = _attention(cfg, "cross_attn")(
            x + query_pos, memory + memory_pos, memory, deterministic=det
        )
        x = skip + drop(x, deterministic=det)
        if cfg.pre_norm:
            skip, x = x, norms[2](x)
        else:
            x = norms[1](x)
            skip = x
        x = skip + drop(_FFN(cfg, name="ffn")(x, train=train), deterministic=det)
        return x if cfg.pre_norm else norms[2](x)
