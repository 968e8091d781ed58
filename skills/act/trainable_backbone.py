"""The image backbone trained with the policy: frozen BatchNorm statistics, param labels, features.

BatchNorm. The ResNet's BN layers are `FrozenBatchNorm` (inference form, four params), as in
DETR / ACT / LeRobot, which train torchvision's ResNet-18 with `FrozenBatchNorm2d`. We keep them
frozen when training end to end: the statistics (mean, var) never change, so the backbone is the
same deterministic function in training, validation, `SkillPolicy` and the exported artifact, and
nothing depends on the batch. Batch statistics were rejected: ACT trains with batch 8 and two
cameras, so at the last stage (4 x 4 at 128 px, 2 x 2 at 64 px) each channel's statistics come
from 32-128 correlated values (frames of a few demos), which makes the training forward noisy and
opens a gap between the batch statistics of training and the running averages of deployment.
The affine part (scale, bias) is trained like the convolutions.

Statistics without pretrained weights. With torchvision weights the frozen statistics are
ImageNet's; no weights can be downloaded here, and a random init's statistics (mean 0, var 1) leave
the network unnormalised. `calibrate_batchnorm` therefore sets each BN's statistics once, before
training, to the batch statistics of its input over a batch of training frames, layer by layer
(every earlier layer already normalised by its own), i.e. BN's train-mode forward on that batch,
then freezes them. Backbones without BN (ViTs) are left as they are.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from skills.act.features import make_feature_fn
from skills.encoders.resnet import FrozenBatchNorm
from skills.types import Params

# Optimizer labels (`optax.multi_transform`): trained at the backbone's lr, or never updated.
TRAINED, FROZEN = "backbone", "frozen"
BN_STATS = ("mean", "var")


def _bn_interceptor(record: Callable[[tuple[str, ...], jax.Array, Any], jax.Array | None]):
    """A flax method interceptor calling `record(path, x, module)` on every FrozenBatchNorm input;
    a non-None return replaces the layer's output."""

    def intercept(next_fun, args, kwargs, context):
        mod = context.module
        if not isinstance(mod, FrozenBatchNorm) or context.method_name != "__call__":
            return next_fun(*args, **kwargs)
        out = record(tuple(mod.path), args[0], mod)
        return next_fun(*args, **kwargs) if out is None else out

    return intercept


def batchnorm_statistics(encoder: Any, params: Params, images: jax.Array) -> dict[tuple, tuple]:
    """Per-BN (mean, var) of its input over (B, H, W), each layer normalised by its own batch
    statistics (BN's train-mode forward): {module path: ((C,), (C,))}. Pure; jit at the caller.

    Args:
      encoder: `skills.encoders` ImageEncoder.
      params: its params.
      images: (B, S, S, 3) in [0, 1] at the encoder's image size.
    """
    stats: dict[tuple, tuple] = {}

    def record(path, x, mod):
        x32 = x.astype(jnp.float32)
        mean, var = x32.mean((0, 1, 2)), x32.var((0, 1, 2))
        stats[path] = (mean, var)
        p = mod.variables["params"]
        mul = p["scale"] * jax.lax.rsqrt(var + mod.eps)
        return (x32 * mul + (p["bias"] - mean * mul)).astype(x.dtype)

    with nn.intercept_methods(_bn_interceptor(record)):
        encoder(params, images)
    return stats


def batchnorm_paths(encoder: Any, params: Params) -> tuple[tuple[str, ...], ...]:
    """Param-tree paths of the encoder's FrozenBatchNorm layers (none for ViTs); no compute."""
    size = encoder.cfg.image_size
    paths: list[tuple[str, ...]] = []

    def record(path, x, mod):
        paths.append(path)
        return None

    # A fresh function each call: jax caches traces by function, and a cached trace would not
    # run the interceptor (the encoder object is hashable, so `eval_shape(encoder, ...)` hits).
    with nn.intercept_methods(_bn_interceptor(record)):
        jax.eval_shape(
            lambda p, x: encoder(p, x),
            params,
            jax.ShapeDtypeStruct((1, size, size, 3), jnp.float32),
        )
    return tuple(paths)


def _params_root(encoder: Any) -> tuple[str, ...]:
    """Where the image module's params sit in the encoder's tree (CLIP: under "visual")."""
    return ("visual",) if encoder.cfg.backbone == "clip" else ()


def calibrate_batchnorm(encoder: Any, params: Params, images: np.ndarray) -> Params:
    """`params` with every BN's (mean, var) set to `batchnorm_statistics` on `images`.

    Args:
      encoder: the image encoder.
      params: its (randomly initialised) params.
      images: (B, H, W, 3) uint8 training frames (resized to the encoder's size here).

    Returns:
      A new params tree (the input is not modified); unchanged for backbones without BN.
    """
    if not batchnorm_paths(encoder, params):
        return params
    from skills.act.features import preprocess_images

    size = encoder.cfg.image_size
    fn = jax.jit(lambda p, im: batchnorm_statistics(encoder, p, preprocess_images(im, size)))
    # (a new jitted lambda per call: the statistics are collected while tracing)
    stats = jax.device_get(fn(params, jnp.asarray(images)))
    out = jax.tree.map(lambda x: x, params)  # fresh containers
    root = _params_root(encoder)
    for path, (mean, var) in stats.items():
        node = out
        for name in root + path:
            node[name] = dict(node[name])
            node = node[name]
        node["mean"], node["var"] = jnp.asarray(mean), jnp.asarray(var)
    return out


def param_labels(encoder: Any, params: Params) -> Params:
    """Optimizer label of every backbone leaf: FROZEN for BN statistics and for what the image
    encoder does not read (CLIP's text tower and logit scale), TRAINED otherwise."""
    root = _params_root(encoder)
    bn = {root + p for p in batchnorm_paths(encoder, params)}

    def label(path, _):
        names = tuple(getattr(k, "key", str(k)) for k in path)
        if names[: len(root)] != root:
            return FROZEN
        return FROZEN if names[-1] in BN_STATS and names[:-1] in bn else TRAINED

    return jax.tree_util.tree_map_with_path(label, params)


def make_batch_features(encoder: Any) -> Callable[[Params, jax.Array], jax.Array]:
    """Pure `(enc_params, images (B, n_cam, H, W, 3) uint8) -> (B, n_cam, h, w, C) float32`: the
    cameras of a batch through the backbone in one call, differentiable in `enc_params`. The
    same `make_feature_fn` as `SkillPolicy` uses, so training and deployment see one function."""
    feature_fn = make_feature_fn(encoder)

    def features(enc_params, images):
        b, n_cam = images.shape[:2]
        flat = images.reshape((b * n_cam, *images.shape[2:]))  # (B n_cam, H, W, 3)
        feats = feature_fn(enc_params, flat)  # (B n_cam, h, w, C)
        return feats.reshape((b, n_cam, *feats.shape[1:]))

    return features
