"""The frozen image/text encoders the skill policy codes against: config, factories, loading.

`make_image_encoder(cfg)` gives an `ImageEncoder` whose `__call__(params, images)` maps RGB images
in [0, 1] to a dense feature map (B, h, w, C), for every backbone:
- clip: MaskCLIP features in CLIP's joint space (comparable by cosine with `ClipTextEncoder`);
- resnet18: the last-stage map (C = 512);
- dinov2: final-LayerNorm patch tokens (C = 384 for S/14, 768 for B/14).
Normalisation (each backbone's mean/std) happens inside. For CLIP, `make_clip(cfg)` also gives the
text tower; both read the one params tree from `ImageEncoder.init` (`visual`, `text`,
`logit_scale`). `load_pretrained(cfg, path)` reads an upstream checkpoint (or our converted
msgpack), converts it and validates every shape against the model. Nothing here is jitted: wrap
the calls in `jax.jit` at the caller (the encoder objects are hashable and can be closed over).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from skills.encoders import checkpoints, convert, rules
from skills.encoders.clip import CLIP_MEAN, CLIP_STD, CLIP_VARIANTS, ClipSpec, ClipText, ClipVision
from skills.encoders.clip import clip_logits as _clip_logits
from skills.encoders.dinov2 import DINOV2_VARIANTS, Dinov2, Dinov2Spec
from skills.encoders.layers import check_attention_impl
from skills.encoders.resnet import RESNET_VARIANTS, ResNet, ResNetSpec, resnet_grid
from skills.encoders.tokenizer import default_tokenizer
from skills.types import Params

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)

VARIANTS: dict[str, tuple[str, ...]] = {
    "clip": tuple(CLIP_VARIANTS),
    "resnet18": tuple(RESNET_VARIANTS),
    "dinov2": tuple(DINOV2_VARIANTS),
}
DEFAULT_VARIANT = {"clip": "B/16", "resnet18": "18", "dinov2": "S/14"}
CLIP_ACTIVATIONS = ("quick_gelu", "gelu")
COMPUTE_DTYPES = ("float32", "bfloat16")


@dataclasses.dataclass(frozen=True)
class EncoderConfig:
    """Which frozen image backbone, at which input size.

    Attributes:
      backbone: "clip" | "resnet18" | "dinov2".
      variant: clip "B/16" | "B/32" | "L/14" | "sim" (checkpoints/clip-sim/) | "tiny"; dinov2
        "S/14" | "B/14" | "tiny"; resnet18 "18" | "tiny". `EncoderConfig.default(backbone)` picks the full-size one.
      image_size: square input side in pixels; a multiple of the patch size for ViTs. Positional
        embeddings are interpolated when it differs from the pretraining size.
      clip_act: CLIP MLP activation: "quick_gelu" for OpenAI CLIP, HF `openai/clip-*` and
        open_clip `*-quickgelu` weights; "gelu" for LAION open_clip weights (e.g. `ViT-B-16`
        laion2b). It is not stored in state dicts, so it is set here.
      dtype: image-tower compute dtype, "float32" (parity-tested) or "bfloat16" (faster on GPU;
        params stay float32, LayerNorm statistics and softmax run in float32, output is float32).
        The text tower always runs in float32.
      attention_impl: how the ViT image towers' (CLIP, DINOv2) attention runs: "einsum"
        (default, parity-tested), "xla" or "cudnn" (fused, GPU and bfloat16 only); see
        `skills.encoders.layers`. The params and the math are the same, so it is not part of
        the feature-cache key. ResNet ignores it.
    """

    backbone: str = "clip"
    variant: str = "B/16"
    image_size: int = 224
    clip_act: str = "quick_gelu"
    dtype: str = "float32"
    attention_impl: str = "einsum"

    def __post_init__(self):
        if self.backbone not in VARIANTS:
            raise ValueError(
                f"backbone {self.backbone!r} unknown; expected one of {list(VARIANTS)}"
            )
        if self.variant not in VARIANTS[self.backbone]:
            raise ValueError(
                f"variant {self.variant!r} is not a {self.backbone} variant; expected one of "
                f"{VARIANTS[self.backbone]} (EncoderConfig.default({self.backbone!r}) picks one)"
            )
        if self.image_size < 1:
            raise ValueError(f"image_size must be positive, got {self.image_size}")
        patch = self.patch
        if patch and self.image_size % patch:
            raise ValueError(
                f"image_size {self.image_size} is not a multiple of the {self.backbone} "
                f"{self.variant} patch size {patch}"
            )
        if self.clip_act not in CLIP_ACTIVATIONS:
            raise ValueError(f"clip_act {self.clip_act!r} unknown; expected {CLIP_ACTIVATIONS}")
        if self.dtype not in COMPUTE_DTYPES:
            raise ValueError(f"dtype {self.dtype!r} unknown; expected one of {COMPUTE_DTYPES}")
        check_attention_impl(
            self.attention_impl,
            self.dtype,
            owner="EncoderConfig.attention_impl",
            dtype_owner="EncoderConfig.dtype",
        )

    @classmethod
    def default(cls, backbone: str, image_size: int = 224) -> EncoderConfig:
        """Full-size config of a backbone (CLIP B/16, DINOv2 S/14, ResNet-18)."""
        if backbone not in DEFAULT_VARIANT:
            raise ValueError(f"backbone {backbone!r} unknown; expected one of {list(VARIANTS)}")
        return cls(backbone=backbone, variant=DEFAULT_VARIANT[backbone], image_size=image_size)

    @classmethod
    def smoke(cls, backbone: str = "clip") -> EncoderConfig:
        """Tiny model of the same architecture at 64 px (tests, laptops)."""
        size = 56 if backbone == "dinov2" else 64
        return cls(backbone=backbone, variant="tiny", image_size=size)

    @property
    def spec(self) -> ClipSpec | ResNetSpec | Dinov2Spec:
        """Architecture sizes of the variant."""
        if self.backbone == "clip":
            return dataclasses.replace(CLIP_VARIANTS[self.variant], act=self.clip_act)
        if self.backbone == "dinov2":
            return DINOV2_VARIANTS[self.variant]
        return RESNET_VARIANTS[self.variant]

    @property
    def patch(self) -> int:
        """ViT patch size, 0 for ResNet."""
        if self.backbone == "clip":
            return CLIP_VARIANTS[self.variant].patch
        if self.backbone == "dinov2":
            return DINOV2_VARIANTS[self.variant].patch
        return 0


def _normalize(images: jax.Array, mean: tuple[float, ...], std: tuple[float, ...]) -> jax.Array:
    return (images - jnp.asarray(mean, images.dtype)) / jnp.asarray(std, images.dtype)


def _check_images(images: jax.Array, size: int) -> None:
    if images.ndim != 4 or images.shape[1:] != (size, size, 3):
        raise ValueError(f"images must be (B, {size}, {size}, 3) RGB in [0, 1], got {images.shape}")


@dataclasses.dataclass(frozen=True)
class ImageEncoder:
    """A frozen image backbone: `(params, images (B, H, W, 3) in [0, 1]) -> (B, h, w, C)`.

    Attributes:
      cfg: the encoder config.
    """

    cfg: EncoderConfig

    @property
    def feature_dim(self) -> int:
        """C of the dense map (CLIP: the joint-space dim, 512 for B/16)."""
        spec = self.cfg.spec
        if isinstance(spec, ClipSpec):
            return spec.embed_dim
        if isinstance(spec, Dinov2Spec):
            return spec.width
        return spec.widths[-1]

    @property
    def grid(self) -> tuple[int, int]:
        """(h, w) of the dense map at `cfg.image_size`."""
        if self.cfg.backbone == "resnet18":
            side = resnet_grid(self.cfg.image_size, len(self.cfg.spec.widths))  # type: ignore[union-attr]
        else:
            side = self.cfg.image_size // self.cfg.patch
        return (side, side)

    def _module(self) -> Any:
        spec, dtype = self.cfg.spec, jnp.dtype(self.cfg.dtype)
        if isinstance(spec, ClipSpec):
            return ClipVision(spec, dtype, attention_impl=self.cfg.attention_impl)
        if isinstance(spec, Dinov2Spec):
            return Dinov2(spec, dtype, attention_impl=self.cfg.attention_impl)
        return ResNet(spec, dtype)

    def init(self, key: jax.Array) -> Params:
        """Random params (for tests; real weights come from `load_pretrained`).

        For CLIP the tree is `{"visual", "text", "logit_scale"}`, shared with `ClipTextEncoder`.
        Deterministic in `key` (typed or raw). XLA:CPU compiles the threefry generator slowly
        (once per distinct shape), so `key` is mapped once to an RBG key and the whole
        init runs as one jitted program. RBG bits are backend-specific: a key gives the same
        params on one platform, not necessarily on CPU and GPU alike, so the fingerprint of a
        random init is not portable across platforms (that of loaded weights is).
        """
        rbg_key = jax.random.wrap_key_data(jax.random.bits(key, (4,), jnp.uint32), impl="rbg")
        return _init_params(self, rbg_key)

    def _init(self, key: jax.Array) -> Params:
        size = self.cfg.image_size
        dummy = jnp.zeros((1, size, size, 3), jnp.float32)
        if self.cfg.backbone != "clip":
            return self._module().init(key, dummy)["params"]
        spec = self.cfg.spec
        assert isinstance(spec, ClipSpec)
        key_v, key_t = jax.random.split(key)
        tokens = jnp.zeros((1, spec.context_length), jnp.int32)
        return {
            "visual": ClipVision(spec).init(key_v, dummy)["params"],
            "text": ClipText(spec).init(key_t, tokens)["params"],
            "logit_scale": jnp.asarray(np.log(1 / 0.07), jnp.float32),
        }

    def __call__(self, params: Params, images: jax.Array) -> jax.Array:
        """Dense features.

        Args:
          params: tree from `init` / `load_pretrained`.
          images: (B, image_size, image_size, 3) float32 RGB in [0, 1].

        Returns:
          (B, h, w, feature_dim) with (h, w) = `grid`. CLIP: MaskCLIP joint-space features.
        """
        _check_images(images, self.cfg.image_size)
        dtype = jnp.dtype(self.cfg.dtype)
        if self.cfg.backbone == "clip":
            x = _normalize(images.astype(jnp.float32), CLIP_MEAN, CLIP_STD).astype(dtype)
            out = self._module().apply({"params": params["visual"]}, x, method=ClipVision.dense)
        else:
            x = _normalize(images.astype(jnp.float32), IMAGENET_MEAN, IMAGENET_STD).astype(dtype)
            out = self._module().apply({"params": params}, x)
        return out.astype(jnp.float32)

    def pooled(self, params: Params, images: jax.Array) -> jax.Array:
        """CLIP only: the global image embedding (CLIP's `encode_image`), (B, D), not normalised."""
        if self.cfg.backbone != "clip":
            raise ValueError(f"pooled embeddings exist for clip only, not {self.cfg.backbone}")
        _check_images(images, self.cfg.image_size)
        x = _normalize(images.astype(jnp.float32), CLIP_MEAN, CLIP_STD)
        out = self._module().apply({"params": params["visual"]}, x.astype(self.cfg.dtype))
        return out.astype(jnp.float32)


@functools.partial(jax.jit, static_argnums=0)
def _init_params(encoder: ImageEncoder, key: jax.Array) -> Params:
    return encoder._init(key)


@dataclasses.dataclass(frozen=True)
class ClipTextEncoder:
    """CLIP text tower plus tokenizer, reading `params["text"]` of the CLIP tree.

    Attributes:
      cfg: the encoder config (backbone "clip").
    """

    cfg: EncoderConfig

    def __post_init__(self):
        if self.cfg.backbone != "clip":
            raise ValueError(f"ClipTextEncoder needs backbone 'clip', got {self.cfg.backbone!r}")

    @property
    def spec(self) -> ClipSpec:
        spec = self.cfg.spec
        assert isinstance(spec, ClipSpec)
        return spec

    @property
    def embed_dim(self) -> int:
        """D of the joint space."""
        return self.spec.embed_dim

    def tokenize(self, texts: Sequence[str]) -> np.ndarray:
        """(N, 77) int32 CLIP BPE ids `[SOT, ..., EOT, 0...]` (numpy, outside jit)."""
        return default_tokenizer(self.spec.context_length)(texts)

    def __call__(self, params: Params, tokens: jax.Array) -> jax.Array:
        """Text embeddings.

        Args:
          params: the CLIP tree (uses `params["text"]`).
          tokens: (N, 77) int ids from `tokenize`.

        Returns:
          (N, D) embeddings in the joint space, not normalised.
        """
        tokens = jnp.asarray(tokens, jnp.int32)
        if tokens.ndim != 2:
            raise ValueError(f"tokens must be (N, L), got {tokens.shape}")
        return ClipText(self.spec).apply({"params": params["text"]}, tokens)


def clip_logits(params: Params, image_emb: jax.Array, text_emb: jax.Array) -> jax.Array:
    """CLIP's (B, N) logits `exp(logit_scale) * cos` from pooled image and text embeddings."""
    return _clip_logits(image_emb, text_emb, params["logit_scale"])


def make_image_encoder(cfg: EncoderConfig) -> ImageEncoder:
    """The frozen image backbone of `cfg` (CLIP: MaskCLIP dense features)."""
    return ImageEncoder(cfg)


def make_clip(cfg: EncoderConfig) -> tuple[ImageEncoder, ClipTextEncoder]:
    """CLIP image (MaskCLIP dense) and text encoders sharing one params tree from `.init`."""
    if cfg.backbone != "clip":
        raise ValueError(f"make_clip needs backbone 'clip', got {cfg.backbone!r}")
    return ImageEncoder(cfg), ClipTextEncoder(cfg)


def expected_shapes(cfg: EncoderConfig) -> Any:
    """Tree of `jax.ShapeDtypeStruct` of the params of `cfg` (no compute)."""
    return jax.eval_shape(ImageEncoder(cfg)._init, jax.random.key(0))


def convert_state_dict(cfg: EncoderConfig, sd: dict[str, np.ndarray]) -> tuple[Params, str]:
    """Converts an upstream state dict to params of `cfg`, validating every key and shape.

    Args:
      cfg: target config; its backbone must match the checkpoint's.
      sd: upstream state dict as numpy arrays (`checkpoints.read_state_dict`).

    Returns:
      (params as numpy arrays, detected layout name).

    Raises:
      CheckpointMismatchError: missing / unexpected keys or shape mismatches, named.
    """
    layout, backbone = checkpoints.detect_layout(sd)
    if backbone != cfg.backbone:
        raise rules.CheckpointMismatchError(
            f"checkpoint is a {backbone} ({layout}) state dict but cfg.backbone is {cfg.backbone!r}"
        )
    sd = checkpoints.strip_for_layout(sd, layout)
    params = convert.convert_layout(layout, sd, cfg.spec)
    rules.validate_shapes(params, expected_shapes(cfg), f"{cfg.backbone} {cfg.variant}")
    return params, layout


def load_pretrained(cfg: EncoderConfig, path: str | os.PathLike) -> Params:
    """Loads weights for `cfg` from an upstream checkpoint or a converted msgpack file.

    Args:
      cfg: encoder config (backbone, variant; `clip_act` for LAION CLIP weights).
      path: OpenAI CLIP `.pt`, open_clip `.bin`/`.safetensors`, HF `model.safetensors` /
        `pytorch_model.bin` (CLIPModel, ResNetModel, Dinov2Model), torchvision `.pth`, DINOv2
        hub `.pth`, or a `.msgpack` written by `experiments/convert_weights.py`.

    Returns:
      Params tree (jax arrays) for `make_image_encoder(cfg)` / `make_clip(cfg)`.

    Raises:
      CheckpointMismatchError: the file does not match cfg (names keys and shapes).
    """
    path = Path(path)
    if path.suffix == ".msgpack":
        data = checkpoints.load_params(path)
        if (data["backbone"], data["variant"]) != (cfg.backbone, cfg.variant):
            raise rules.CheckpointMismatchError(
                f"{path} holds {data['backbone']} {data['variant']}, "
                f"cfg asks for {cfg.backbone} {cfg.variant}"
            )
        act = data.get("clip_act", "")
        if cfg.backbone == "clip" and act and act != cfg.clip_act:
            raise rules.CheckpointMismatchError(
                f"{path} holds CLIP weights trained with {act!r} but cfg.clip_act is "
                f"{cfg.clip_act!r}; use EncoderConfig(..., clip_act={act!r})"
            )
        # Shipped weights may be stored in float16 (checkpoints/clip-sim/); compute in float32.
        params = jax.tree.map(lambda a: np.asarray(a, np.float32), data["params"])
        rules.validate_shapes(params, expected_shapes(cfg), f"{cfg.backbone} {cfg.variant}")
    else:
        params, _ = convert_state_dict(cfg, checkpoints.read_state_dict(path))
    return jax.tree.map(jnp.asarray, params)


def params_fingerprint(params: Params) -> str:
    """Short stable hash of the weights (paths, shapes, dtypes and bytes), for cache keys.

    Returns:
      16 hex characters; equal trees give equal strings across processes and machines.
    """
    digest = hashlib.sha256()
    leaves = jax.tree_util.tree_flatten_with_path(params)[0]
    for path, leaf in sorted(leaves, key=lambda pl: jax.tree_util.keystr(pl[0])):
        arr = np.ascontiguousarray(np.asarray(leaf))
        arr = arr.astype(arr.dtype.newbyteorder("<"), copy=False)
        digest.update(jax.tree_util.keystr(path).encode())
        digest.update(f"{arr.dtype.str}{arr.shape}".encode())
        digest.update(arr.tobytes())
    return digest.hexdigest()[:16]
