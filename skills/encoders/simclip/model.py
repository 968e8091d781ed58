"""The CLIP being pretrained: the project's `ClipVision` / `ClipText`, one params tree.

The tree is the one `skills.encoders.api.ImageEncoder.init` makes (`visual`, `text`,
`logit_scale`), so a trained checkpoint loads through `load_pretrained` unchanged. Training needs
the pooled embedding (for InfoNCE) and the MaskCLIP map (for grounding) of the same images;
`pooled_and_dense` runs the shared blocks once and splits at the last one, exactly as
`ClipVision.__call__` and `ClipVision.dense` do separately (a test checks both).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from skills.encoders.api import EncoderConfig, ImageEncoder
from skills.encoders.clip import CLIP_MEAN, CLIP_STD, ClipSpec, ClipText, ClipVision
from skills.types import Params


def encoder_config(variant: str, image_size: int) -> EncoderConfig:
    """The `EncoderConfig` that loads what this package trains."""
    return EncoderConfig(backbone="clip", variant=variant, image_size=image_size)


def init_params(key: jax.Array, cfg: EncoderConfig) -> Params:
    """Random CLIP params of `cfg` (the same tree `load_pretrained` returns)."""
    return ImageEncoder(cfg).init(key)


def normalize_images(images: jax.Array) -> jax.Array:
    """(B, S, S, 3) uint8 -> CLIP-normalised float32 (what `ImageEncoder` feeds the tower)."""
    x = images.astype(jnp.float32) / 255.0
    return (x - jnp.asarray(CLIP_MEAN)) / jnp.asarray(CLIP_STD)


def _pooled_and_dense(module: ClipVision, x: jax.Array) -> tuple[jax.Array, jax.Array]:
    tokens, (h, w) = module._tokens(x)  # noqa: SLF001 - same module, split at the last block
    blocks = module.transformer.blocks
    for block in blocks[:-1]:
        tokens = block(tokens)
    proj = module.proj.astype(module.dtype)
    pooled = module.ln_post(blocks[-1](tokens)[:, 0]) @ proj  # (B, D)
    dense = module.ln_post(blocks[-1].value_path(tokens)[:, 1:]) @ proj  # (B, hw, D)
    return pooled, dense.reshape(x.shape[0], h, w, module.spec.embed_dim)


def pooled_and_dense(spec: ClipSpec, visual: Params, x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Pooled (B, D) and MaskCLIP (B, h, w, D) embeddings of normalised images (B, S, S, 3)."""
    return ClipVision(spec).apply({"params": visual}, x, method=_pooled_and_dense)


def encode_text(spec: ClipSpec, text: Params, tokens: jax.Array) -> jax.Array:
    """(N, L) token ids -> (N, D) text embeddings."""
    return ClipText(spec).apply({"params": text}, tokens)
