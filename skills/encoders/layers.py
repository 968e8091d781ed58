"""Pre-norm transformer layers shared by the CLIP and DINOv2 towers, and the attention kernels.

Attention keeps separate `q`, `k`, `v`, `out` projections (the converters split fused `in_proj` /
`qkv` weights) so the MaskCLIP value path (`Block.value_path`) can reuse `v` and `out` without
query-key attention.

How the softmax(q k^T / sqrt(d)) v core runs is a choice (`AttentionImpl`), shared with the ACT
policy (`ACTConfig.attention_impl`); the params are the same for every choice:
- "einsum": the explicit einsum / softmax / einsum of each module (the parity-tested default);
- "xla": `jax.nn.dot_product_attention(implementation="xla")`, the same math with float32
  logits and softmax (equal to "einsum" within float32 rounding; in bfloat16 it rounds less);
- "cudnn": `jax.nn.dot_product_attention(implementation="cudnn")`, cuDNN's fused (flash)
  attention. NVIDIA GPUs only, bfloat16 / float16 compute only, and no dropout on the weights;
  `check_attention_impl` and `dot_product_attention` raise clear errors otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal

import flax.linen as nn
import jax
import jax.numpy as jnp

from skills.encoders.interp import resize_pos_embed


def quick_gelu(x: jax.Array) -> jax.Array:
    """OpenAI CLIP's activation, `x * sigmoid(1.702 x)`."""
    return x * jax.nn.sigmoid(1.702 * x)


def exact_gelu(x: jax.Array) -> jax.Array:
    """Erf GELU, as `torch.nn.GELU()` and transformers' "gelu"."""
    return jax.nn.gelu(x, approximate=False)


ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "quick_gelu": quick_gelu,
    "gelu": exact_gelu,
}


def activation(name: str) -> Callable[[jax.Array], jax.Array]:
    """Looks an activation up by name, with a clear error."""
    if name not in ACTIVATIONS:
        raise ValueError(f"unknown activation {name!r}; expected one of {sorted(ACTIVATIONS)}")
    return ACTIVATIONS[name]


AttentionImpl = Literal["einsum", "xla", "cudnn"]
ATTENTION_IMPLS: tuple[str, ...] = ("einsum", "xla", "cudnn")
_CUDNN_DTYPES = (jnp.dtype(jnp.bfloat16), jnp.dtype(jnp.float16))


def check_attention_impl(
    impl: str, dtype: Any = None, *, owner: str = "attention_impl", dtype_owner: str = "dtype"
) -> None:
    """Raises ValueError for an unknown `impl`, or for "cudnn" with a `dtype` it has no kernel for.

    Args:
      impl: one of `ATTENTION_IMPLS`.
      dtype: compute dtype of q, k, v (None: not checked).
      owner: how the option is named in the message (e.g. "ACTConfig.attention_impl", or a CLI
        flag such as "--encoder-attention-impl").
      dtype_owner: how the dtype option is named there (e.g. "--encoder-dtype").
    """
    if impl not in ATTENTION_IMPLS:
        raise ValueError(f"{owner}={impl!r} unknown; expected one of {ATTENTION_IMPLS}")
    if impl == "cudnn" and dtype is not None and jnp.dtype(dtype) not in _CUDNN_DTYPES:
        raise ValueError(
            f"{owner} cudnn needs {dtype_owner} bfloat16 or float16 (cuDNN's fused attention has "
            f"no {jnp.dtype(dtype).name} kernel); use {dtype_owner} bfloat16, or {owner} xla for "
            "the same math in any dtype"
        )


def dot_product_attention(
    query: jax.Array,
    key: jax.Array,
    value: jax.Array,
    *,
    impl: str,
    bias: jax.Array | None = None,
    mask: jax.Array | None = None,
) -> jax.Array:
    """`jax.nn.dot_product_attention` with `implementation=impl` ("xla" or "cudnn"), scale 1/sqrt(H).

    Args:
      query: (B, T, N, H).
      key, value: (B, S, N, H), same dtype as `query`.
      impl: "xla" or "cudnn" (see the module docstring; "einsum" lives in the modules).
      bias: additive logits bias broadcastable to (B, N, T, S), or None.
      mask: bool, True = attend, broadcastable to (B, N, T, S), or None. cuDNN takes a mask as
        a large negative bias, so in training it then needs even T and S (a cuDNN limit), and
        bias and mask are broadcast here to full (T, S) (cuDNN does not broadcast those axes).

    Returns:
      (B, T, N, H) in the dtype of `query`.

    Raises:
      ValueError: for "cudnn" when the default backend is not a GPU, or a dtype cuDNN lacks.
    """
    if impl not in ("xla", "cudnn"):
        raise ValueError(f"dot_product_attention runs impl 'xla' or 'cudnn', got {impl!r}")
    if impl == "cudnn":
        if jax.default_backend() != "gpu":
            raise ValueError(
                "attention_impl='cudnn' runs cuDNN's fused attention, which needs an NVIDIA GPU; "
                f"the default backend here is {jax.default_backend()!r}. Use attention_impl='xla' "
                "(the same math through XLA) or 'einsum'"
            )
        check_attention_impl(impl, query.dtype)
        t, s = query.shape[1], key.shape[1]
        bias = None if bias is None else _broadcast_ts(bias, t, s)
        mask = None if mask is None else _broadcast_ts(mask, t, s)
    return jax.nn.dot_product_attention(
        query, key, value, bias=bias, mask=mask, implementation=impl
    )


def _broadcast_ts(x: jax.Array, t: int, s: int) -> jax.Array:
    """A bias or mask broadcastable to (B, N, T, S) as (B or 1, N or 1, T, S)."""
    x = x.reshape((1,) * (4 - x.ndim) + x.shape)
    return jnp.broadcast_to(x, (*x.shape[:2], t, s))


def causal_mask(length: int) -> jax.Array:
    """(L, L) additive mask: 0 on and below the diagonal, -inf above (CLIP text tower)."""
    allowed = jnp.tril(jnp.ones((length, length), dtype=bool))
    return jnp.where(allowed, 0.0, -jnp.inf).astype(jnp.float32)


class Attention(nn.Module):
    """Multi-head self-attention with separate q/k/v/out projections (all with bias).

    Attributes:
      width: token width W.
      heads: attention heads.
      dtype: compute dtype.
      attention_impl: how the attention core runs (`AttentionImpl`; params do not depend on it).
    """

    width: int
    heads: int
    dtype: Any = jnp.float32
    attention_impl: str = "einsum"

    def setup(self):
        if self.width % self.heads:
            raise ValueError(f"width {self.width} is not divisible by heads {self.heads}")
        check_attention_impl(self.attention_impl, self.dtype)
        self.q = nn.Dense(self.width, dtype=self.dtype)
        self.k = nn.Dense(self.width, dtype=self.dtype)
        self.v = nn.Dense(self.width, dtype=self.dtype)
        self.out = nn.Dense(self.width, dtype=self.dtype)

    def __call__(self, x: jax.Array, mask: jax.Array | None = None) -> jax.Array:
        """Args: x (B, L, W); mask (L, L) additive or None. Returns (B, L, W)."""
        b, length, _ = x.shape
        head_dim = self.width // self.heads

        def split(y: jax.Array) -> jax.Array:
            return y.reshape(b, length, self.heads, head_dim)  # (B, L, H, Dh)

        q, k, v = split(self.q(x)), split(self.k(x)), split(self.v(x))
        if self.attention_impl != "einsum":
            bias = None if mask is None else mask[None, None]  # (1, 1, L, L)
            y = dot_product_attention(q, k, v, impl=self.attention_impl, bias=bias)
            return self.out(y.reshape(b, length, self.width))
        logits = jnp.einsum("blhd,bmhd->bhlm", q, k).astype(jnp.float32)  # (B, H, L, L)
        logits = logits / math.sqrt(head_dim)
        if mask is not None:
            logits = logits + mask
        weights = jax.nn.softmax(logits, axis=-1).astype(self.dtype)  # softmax in float32
        y = jnp.einsum("bhlm,bmhd->blhd", weights, v).reshape(b, length, self.width)
        return self.out(y)

    def value_path(self, x: jax.Array) -> jax.Array:
        """MaskCLIP: `out(v(x))`, i.e. attention whose weights are the identity. (B, L, W)."""
        return self.out(self.v(x))


class Mlp(nn.Module):
    """Two-layer feed-forward block `fc2(act(fc1(x)))`."""

    hidden: int
    width: int
    act: str = "gelu"
    dtype: Any = jnp.float32

    def setup(self):
        self.fc1 = nn.Dense(self.hidden, dtype=self.dtype)
        self.fc2 = nn.Dense(self.width, dtype=self.dtype)

    def __call__(self, x: jax.Array) -> jax.Array:
        return self.fc2(activation(self.act)(self.fc1(x)))


class Block(nn.Module):
    """Pre-norm residual block `x + ls1 * attn(ln1(x))`, then `x + ls2 * mlp(ln2(x))`.

    Attributes:
      width: token width W.
      heads: attention heads.
      mlp_dim: hidden size of the MLP.
      act: MLP activation name (see `ACTIVATIONS`).
      ln_eps: LayerNorm epsilon (CLIP 1e-5, DINOv2 1e-6).
      layerscale: learned per-channel residual scales `ls1`, `ls2` (DINOv2).
      dtype: compute dtype (params stay float32; LayerNorm statistics and softmax in float32).
      attention_impl: how the attention core runs (`AttentionImpl`).
    """

    width: int
    heads: int
    mlp_dim: int
    act: str = "gelu"
    ln_eps: float = 1e-5
    layerscale: bool = False
    dtype: Any = jnp.float32
    attention_impl: str = "einsum"

    def setup(self):
        self.ln1 = nn.LayerNorm(epsilon=self.ln_eps, dtype=self.dtype)
        self.attn = Attention(self.width, self.heads, self.dtype, self.attention_impl)
        self.ln2 = nn.LayerNorm(epsilon=self.ln_eps, dtype=self.dtype)
        self.mlp = Mlp(self.mlp_dim, self.width, self.act, self.dtype)
        if self.layerscale:
            self.ls1 = self.param("ls1", nn.initializers.ones, (self.width,))
            self.ls2 = self.param("ls2", nn.initializers.ones, (self.width,))

    def _scales(self) -> tuple[jax.Array | float, jax.Array | float]:
        if not self.layerscale:
            return (1.0, 1.0)
        return (self.ls1.astype(self.dtype), self.ls2.astype(self.dtype))

    def __call__(self, x: jax.Array, mask: jax.Array | None = None) -> jax.Array:
        """Args: x (B, L, W); mask (L, L) additive or None. Returns (B, L, W)."""
        ls1, ls2 = self._scales()
        x = x + ls1 * self.attn(self.ln1(x), mask)
        return x + ls2 * self.mlp(self.ln2(x))

    def value_path(self, x: jax.Array) -> jax.Array:
        """MaskCLIP's last block: q-k attention replaced by the value path, residual and MLP kept.

        `v = x + out(v_proj(ln1(x)))`, then `v + mlp(ln2(v))` (MaskCLIP `TransformerEncoderLayer`
        with `return_qkv`). No token mixing, so each patch keeps its own location.

        Args:
          x: (B, L, W) tokens entering the block.

        Returns:
          (B, L, W) tokens.
        """
        ls1, ls2 = self._scales()
        v = x + ls1 * self.attn.value_path(self.ln1(x))
        return v + ls2 * self.mlp(self.ln2(v))


class Transformer(nn.Module):
    """A stack of `Block`s named `blocks_0 ... blocks_{n-1}` (fields as in `Block`)."""

    width: int
    layers: int
    heads: int
    mlp_dim: int
    act: str = "gelu"
    ln_eps: float = 1e-5
    layerscale: bool = False
    dtype: Any = jnp.float32
    attention_impl: str = "einsum"

    def setup(self):
        self.blocks = [
            Block(
                self.width,
                self.heads,
                self.mlp_dim,
                self.act,
                self.ln_eps,
                self.layerscale,
                self.dtype,
                self.attention_impl,
            )
            for _ in range(self.layers)
        ]

    def __call__(self, x: jax.Array, mask: jax.Array | None = None) -> jax.Array:
        """Args: x (B, L, W). Returns (B, L, W) after all blocks."""
        for block in self.blocks:
            x = block(x, mask)
        return x

    def maskclip(self, x: jax.Array) -> jax.Array:
        """All blocks but the last as usual, the last through `Block.value_path`. (B, L, W)."""
        for block in self.blocks[:-1]:
            x = block(x)
        return self.blocks[-1].value_path(x)


def patch_embedding(width: int, patch: int, *, use_bias: bool, dtype: Any) -> nn.Conv:
    """The ViT patchifier: a `patch` x `patch` convolution of stride `patch` to `width` channels."""
    return nn.Conv(
        width,
        (patch, patch),
        strides=(patch, patch),
        padding="VALID",
        use_bias=use_bias,
        dtype=dtype,
    )


def patch_tokens(
    x: jax.Array,
    embed: nn.Module,
    cls_token: jax.Array,
    pos_embed: jax.Array,
    pos_grid: tuple[int, int],
    patch: int,
) -> tuple[jax.Array, tuple[int, int]]:
    """ViT input tokens: the class token, then the patches, plus the resized position embedding.

    Args:
      x: (B, H, W, 3) normalised images, H and W multiples of `patch`.
      embed: the patchifier (`patch_embedding`), (B, H, W, 3) -> (B, h, w, C).
      cls_token: (C,) class token.
      pos_embed: (1 + gh * gw, C) position embedding on its stored grid.
      pos_grid: (gh, gw), the stored grid, bicubically resized to (h, w).
      patch: patch size in pixels.

    Returns:
      tokens: (B, 1 + h * w, C).
      (h, w): the patch grid.
    """
    if x.shape[1] % patch or x.shape[2] % patch:
        raise ValueError(f"image size {x.shape[1:3]} is not a multiple of patch {patch}")
    patches = embed(x)  # (B, h, w, C)
    b, h, w, c = patches.shape
    cls = jnp.broadcast_to(cls_token.astype(patches.dtype), (b, 1, c))
    pos = resize_pos_embed(pos_embed, pos_grid, (h, w))  # (1 + hw, C)
    tokens = jnp.concatenate([cls, patches.reshape(b, h * w, c)], axis=1)
    return tokens + pos.astype(tokens.dtype), (h, w)  # (B, 1 + hw, C)
