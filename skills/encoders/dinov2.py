"""DINOv2 ViT (Oquab et al. 2023) image tower, giving patch-token feature maps.

Architecture of `dinov2_vits14` / `dinov2_vitb14` (no registers): patch conv with bias, class
token, learned positional embeddings for a 37x37 grid (518 px pretraining), pre-norm blocks with
LayerScale, LayerNorm eps 1e-6, exact-GELU MLP, final LayerNorm. The positional grid is resized
like `transformers.Dinov2Model` (torch bicubic to the exact patch grid). The torch hub model
instead interpolates with `scale_factor = (n + 0.1) / 37`, which samples slightly different
positions; the two agree exactly only at 518 px.

Inputs are already normalised (ImageNet mean/std); `skills.encoders.api` does that.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from skills.encoders.layers import Transformer, patch_embedding, patch_tokens


@dataclasses.dataclass(frozen=True)
class Dinov2Spec:
    """Sizes of one DINOv2 ViT.

    Attributes:
      width: token width C.
      layers: blocks.
      heads: attention heads.
      patch: patch size in pixels.
      pos_grid: side of the stored positional grid (37 for the released models).
      mlp_ratio: MLP hidden size / width.
      ln_eps: LayerNorm epsilon.
    """

    width: int = 384
    layers: int = 12
    heads: int = 6
    patch: int = 14
    pos_grid: int = 37
    mlp_ratio: int = 4
    ln_eps: float = 1e-6


DINOV2_VARIANTS: dict[str, Dinov2Spec] = {
    "S/14": Dinov2Spec(),
    "B/14": Dinov2Spec(width=768, heads=12),
    "tiny": Dinov2Spec(width=64, layers=2, heads=2, pos_grid=8),
}


class Dinov2(nn.Module):
    """DINOv2 backbone returning the normalised patch tokens as a feature map.

    Attributes:
      spec: sizes.
      dtype: compute dtype (params stay float32).
      attention_impl: how the blocks' attention core runs (`layers.AttentionImpl`; same params).
    """

    spec: Dinov2Spec
    dtype: Any = jnp.float32
    attention_impl: str = "einsum"

    def setup(self):
        s = self.spec
        self.patch_embed = patch_embedding(s.width, s.patch, use_bias=True, dtype=self.dtype)
        self.cls_token = self.param("cls_token", nn.initializers.normal(1e-6), (s.width,))
        self.pos_embed = self.param(
            "pos_embed", nn.initializers.normal(0.02), (1 + s.pos_grid**2, s.width)
        )
        self.transformer = Transformer(
            s.width,
            s.layers,
            s.heads,
            s.mlp_ratio * s.width,
            "gelu",
            s.ln_eps,
            layerscale=True,
            dtype=self.dtype,
            attention_impl=self.attention_impl,
        )
        self.norm = nn.LayerNorm(epsilon=s.ln_eps, dtype=self.dtype)

    def __call__(self, x: jax.Array) -> jax.Array:
        """Patch features.

        Args:
          x: (B, H, W, 3) normalised images, H and W multiples of the patch size.

        Returns:
          (B, H / patch, W / patch, C) final-LayerNorm patch tokens (class token dropped).
        """
        s = self.spec
        grid = (s.pos_grid, s.pos_grid)
        tokens, (h, w) = patch_tokens(
            x, self.patch_embed, self.cls_token, self.pos_embed, grid, s.patch
        )  # (B, 1 + hw, C)
        tokens = self.norm(self.transformer(tokens))  # (B, 1 + hw, C)
        return tokens[:, 1:].reshape(x.shape[0], h, w, s.width)
