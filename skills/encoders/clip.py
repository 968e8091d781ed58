"""CLIP ViT image and text towers, with MaskCLIP dense features.

The architecture is OpenAI's CLIP ViT (Radford et al. 2021): patch conv without bias, class token,
learned positional embeddings, `ln_pre`, pre-norm blocks, `ln_post` and a linear projection into
the joint space; the text tower is a causal transformer pooled at the end-of-text token (the
largest id, so `argmax` of the tokens) and projected into the same space.

`ClipVision.dense` is MaskCLIP (Zhou et al., "Extract Free Dense Labels from CLIP", ECCV 2022):
the last block's query-key attention is replaced by its value path (see
`layers.Block.value_path`), then `ln_post` and the visual projection are applied per patch, so
each patch lands in the joint space and can be compared with text embeddings by cosine.

Inputs here are already normalised (CLIP mean/std); `skills.encoders.api` does that.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from skills.encoders.layers import Transformer, causal_mask, patch_embedding, patch_tokens

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


@dataclasses.dataclass(frozen=True)
class ClipSpec:
    """Sizes of one CLIP ViT model.

    Attributes:
      width: vision token width.
      layers: vision blocks.
      heads: vision attention heads.
      patch: patch size in pixels.
      image_size: pretraining image size; the stored positional grid is image_size // patch.
      text_width: text token width.
      text_layers: text blocks.
      text_heads: text attention heads.
      embed_dim: joint embedding size D.
      vocab_size: token vocabulary (49408 for the CLIP BPE).
      context_length: text positions (77).
      act: MLP activation, "quick_gelu" (OpenAI / HF openai/*) or "gelu" (LAION open_clip).
      ln_eps: LayerNorm epsilon.
    """

    width: int = 768
    layers: int = 12
    heads: int = 12
    patch: int = 16
    image_size: int = 224
    text_width: int = 512
    text_layers: int = 12
    text_heads: int = 8
    embed_dim: int = 512
    vocab_size: int = 49408
    context_length: int = 77
    act: str = "quick_gelu"
    ln_eps: float = 1e-5

    @property
    def pos_grid(self) -> tuple[int, int]:
        """(h, w) patch grid of the stored positional embedding."""
        return (self.image_size // self.patch, self.image_size // self.patch)


CLIP_VARIANTS: dict[str, ClipSpec] = {
    "B/16": ClipSpec(),
    "B/32": ClipSpec(patch=32),
    "L/14": ClipSpec(
        width=1024, layers=24, heads=16, patch=14, text_width=768, text_heads=12, embed_dim=768
    ),
    # Same architecture, small enough to pretrain on rendered sim worlds on a CPU and to ship
    # (`skills.encoders.simclip`, checkpoints/clip-sim/); 128 px, an 8 x 8 MaskCLIP grid.
    "sim": ClipSpec(
        width=256,
        layers=4,
        heads=4,
        patch=16,
        image_size=128,
        text_width=128,
        text_layers=3,
        text_heads=2,
        embed_dim=128,
    ),
    # Same architecture, test-sized: used by the parity tests and smoke configs.
    "tiny": ClipSpec(
        width=64,
        layers=2,
        heads=2,
        patch=16,
        text_width=64,
        text_layers=2,
        text_heads=2,
        embed_dim=32,
    ),
}


class ClipVision(nn.Module):
    """CLIP ViT image tower. Param names follow OpenAI's `visual.*` with split attention.

    Attributes:
      spec: sizes.
      dtype: compute dtype (params stay float32).
      attention_impl: how the blocks' attention core runs, "einsum" | "xla" | "cudnn"
        (`layers.AttentionImpl`; same params). The MaskCLIP last block has no q-k attention.
    """

    spec: ClipSpec
    dtype: Any = jnp.float32
    attention_impl: str = "einsum"

    def setup(self):
        s = self.spec
        self.conv1 = patch_embedding(s.width, s.patch, use_bias=False, dtype=self.dtype)
        scale = s.width**-0.5
        gh, gw = s.pos_grid
        self.class_embedding = self.param(
            "class_embedding", nn.initializers.normal(scale), (s.width,)
        )
        self.positional_embedding = self.param(
            "positional_embedding", nn.initializers.normal(scale), (1 + gh * gw, s.width)
        )
        self.ln_pre = nn.LayerNorm(epsilon=s.ln_eps, dtype=self.dtype)
        self.transformer = Transformer(
            s.width,
            s.layers,
            s.heads,
            4 * s.width,
            s.act,
            s.ln_eps,
            dtype=self.dtype,
            attention_impl=self.attention_impl,
        )
        self.ln_post = nn.LayerNorm(epsilon=s.ln_eps, dtype=self.dtype)
        self.proj = self.param("proj", nn.initializers.normal(scale), (s.width, s.embed_dim))

    def _tokens(self, x: jax.Array) -> tuple[jax.Array, tuple[int, int]]:
        """Normalised images (B, H, W, 3) -> tokens (B, 1 + h*w, W) after ln_pre, and (h, w)."""
        s = self.spec
        tokens, hw = patch_tokens(
            x, self.conv1, self.class_embedding, self.positional_embedding, s.pos_grid, s.patch
        )  # (B, 1 + hw, W)
        return self.ln_pre(tokens), hw

    def __call__(self, x: jax.Array) -> jax.Array:
        """Pooled image embedding (CLIP's `encode_image`).

        Args:
          x: (B, H, W, 3) normalised images, H and W multiples of the patch size.

        Returns:
          (B, D) image embeddings in the joint space (not normalised).
        """
        tokens, _ = self._tokens(x)
        tokens = self.transformer(tokens)
        return self.ln_post(tokens[:, 0]) @ self.proj.astype(self.dtype)  # (B, D)

    def dense(self, x: jax.Array) -> jax.Array:
        """MaskCLIP dense features.

        Args:
          x: (B, H, W, 3) normalised images, H and W multiples of the patch size.

        Returns:
          (B, H / patch, W / patch, D) per-patch embeddings in the joint space (not normalised).
        """
        tokens, (h, w) = self._tokens(x)
        tokens = self.transformer.maskclip(tokens)  # (B, 1 + hw, W)
        feats = self.ln_post(tokens[:, 1:]) @ self.proj.astype(self.dtype)  # (B, hw, D)
        return feats.reshape(x.shape[0], h, w, self.spec.embed_dim)


class ClipText(nn.Module):
    """CLIP text tower. Param names follow OpenAI's top-level text keys with split attention."""

    spec: ClipSpec

    def setup(self):
        s = self.spec
        self.token_embedding = nn.Embed(
            s.vocab_size, s.text_width, embedding_init=nn.initializers.normal(0.02)
        )
        self.positional_embedding = self.param(
            "positional_embedding", nn.initializers.normal(0.01), (s.context_length, s.text_width)
        )
        self.transformer = Transformer(
            s.text_width, s.text_layers, s.text_heads, 4 * s.text_width, s.act, s.ln_eps
        )
        self.ln_final = nn.LayerNorm(epsilon=s.ln_eps)
        self.text_projection = self.param(
            "text_projection",
            nn.initializers.normal(s.text_width**-0.5),
            (s.text_width, s.embed_dim),
        )

    def __call__(self, tokens: jax.Array) -> jax.Array:
        """Text embedding (CLIP's `encode_text`).

        Args:
          tokens: (N, L) int token ids, L <= context_length, each row holding one end-of-text
            token with the largest id in the row (as `ClipTokenizer` produces).

        Returns:
          (N, D) text embeddings in the joint space (not normalised).
        """
        length = tokens.shape[1]
        if length > self.spec.context_length:
            raise ValueError(f"{length} tokens exceed context {self.spec.context_length}")
        x = self.token_embedding(tokens) + self.positional_embedding[:length]  # (N, L, W)
        x = self.transformer(x, causal_mask(length))
        x = self.ln_final(x)
        eot = jnp.argmax(tokens, axis=-1)  # (N,) end-of-text has the largest id
        pooled = jnp.take_along_axis(x, eot[:, None, None], axis=1)[:, 0]  # (N, W)
        return pooled @ self.text_projection  # (N, D)


def clip_logits(image_emb: jax.Array, text_emb: jax.Array, logit_scale: jax.Array) -> jax.Array:
    """CLIP's image-text logits `exp(logit_scale) * cos(image, text)`.

    Args:
      image_emb: (B, D) image embeddings.
      text_emb: (N, D) text embeddings.
      logit_scale: () log temperature.

    Returns:
      (B, N) logits per image.
    """
    img = image_emb / jnp.linalg.norm(image_emb, axis=-1, keepdims=True)
    txt = text_emb / jnp.linalg.norm(text_emb, axis=-1, keepdims=True)
    return jnp.exp(logit_scale) * img @ txt.T
