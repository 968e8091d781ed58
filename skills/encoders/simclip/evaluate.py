"""Evaluation of a sim CLIP: retrieval, zero-shot classification, MaskCLIP pointing and mIoU.

Metrics are pure numpy functions of embeddings and maps; `Probe` computes those through the
public encoder API (`make_clip`, i.e. exactly what a skill reads), so a number here is a number
about the loaded checkpoint. Scene renders come from the six task scenes themselves
(`envs.scenes`: I.D. and O.O.D. variants, head and wrist cameras), never from the corpus.

Pointing: the text's cosine map (h, w) is upsampled bilinearly to the image and its argmax pixel
must fall inside the object's mask ("pixel"); "patch" asks only that the argmax patch overlaps the
mask. IoU thresholds the min-max normalised upsampled map at 0.5.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from envs.render import ensure_headless_gl
from envs.scenes import objects as pools
from envs.scenes.registry import make_scene
from skills.encoders.api import EncoderConfig, make_clip
from skills.encoders.simclip.corpus import render_segmented, segmentation_option
from skills.types import Params

SCENES_WITH_OBJECTS = ("tabletop_grasp", "ground_grasp", "shelf_rearrange", "trash_pickup")
CAMERAS = ("head_cam", "wrist_cam")


@dataclasses.dataclass(frozen=True)
class Render:
    """One scene render: image (S, S, 3) uint8, masks (M, S, S) bool and the M labels."""

    image: np.ndarray
    masks: np.ndarray
    labels: tuple[str, ...]
    scene: str
    camera: str


def scene_renders(
    split: str, variants: int, image_size: int, seed: int = 10_000, min_pixels: int = 12
) -> list[Render]:
    """Renders `variants` seeds of each scene with objects, both cameras; objects under
    `min_pixels` visible pixels are left out, and renders with none are dropped."""
    import mujoco

    out = []
    option = segmentation_option()
    for name in SCENES_WITH_OBJECTS:
        scene = make_scene(name)
        for i in range(variants):
            variant = scene.sample(seed + i, split)
            model, data = scene.build(variant)
            model.vis.global_.offwidth = max(model.vis.global_.offwidth, image_size)
            model.vis.global_.offheight = max(model.vis.global_.offheight, image_size)
            ensure_headless_gl()  # EGL on a headless machine, whatever MUJOCO_GL said at import
            renderer = mujoco.Renderer(model, image_size, image_size)
            try:
                for cam in CAMERAS:
                    rgb, geom = render_segmented(renderer, data, model.camera(cam).id, option)
                    masks, labels = [], []
                    for obj in variant.objects:
                        mask = geom == model.geom(obj.name).id
                        if mask.sum() >= min_pixels:
                            masks.append(mask)
                            labels.append(obj.label)
                    if masks:
                        out.append(Render(rgb, np.stack(masks), tuple(labels), name, cam))
            finally:
                renderer.close()
    return out


def class_labels(split: str) -> tuple[str, ...]:
    """Every label the scenes' pools of a split can produce (colours of that split)."""
    if split == "id":
        groups, colors = (pools.GRASP_ID, pools.TRASH_ID, pools.SHELF_ID), pools.COLOR_NAMES_ID
    else:
        groups, colors = (pools.GRASP_OOD, pools.TRASH_OOD, pools.SHELF_OOD), pools.COLOR_NAMES_OOD
    labels = [lab.format(c=c) for g in groups for lab, *_ in g for c in colors]
    return tuple(dict.fromkeys(labels))


def retrieval(image_emb: np.ndarray, text_emb: np.ndarray, pos: np.ndarray) -> dict[str, float]:
    """Top-1/5 text->image and image->text retrieval with multiple positives.

    Args:
      image_emb: (N, D); text_emb: (N, D) (text i written for image i).
      pos: (N, N) bool, [i, j] when text j describes image i.
    """
    img = image_emb / np.linalg.norm(image_emb, axis=-1, keepdims=True)
    txt = text_emb / np.linalg.norm(text_emb, axis=-1, keepdims=True)
    sim = img @ txt.T  # (N_img, N_txt)
    out = {}
    for k in (1, 5):
        top_t = np.argsort(-sim, axis=1)[:, :k]  # texts per image
        top_i = np.argsort(-sim, axis=0)[:k, :]  # images per text
        out[f"i2t_top{k}"] = float(np.take_along_axis(pos, top_t, 1).any(1).mean())
        out[f"t2i_top{k}"] = float(np.take_along_axis(pos, top_i, 0).any(0).mean())
    out["chance_top1"] = float(pos.mean())
    return out


def zero_shot(image_emb: np.ndarray, class_emb: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Top-1/5 accuracy of (N, D) image embeddings over (C, D) class texts; truth (N,) ints."""
    sim = image_emb / np.linalg.norm(image_emb, axis=-1, keepdims=True)
    sim = sim @ (class_emb / np.linalg.norm(class_emb, axis=-1, keepdims=True)).T
    order = np.argsort(-sim, axis=1)
    return {
        "top1": float((order[:, 0] == truth).mean()),
        "top5": float((order[:, :5] == truth[:, None]).any(1).mean()),
        "chance_top1": 1.0 / class_emb.shape[0],
    }


def pointing(maps: np.ndarray, masks: np.ndarray) -> dict[str, float]:
    """Pointing accuracy and IoU of (N, h, w) cosine maps against (N, S, S) bool masks."""
    n, h, w = maps.shape
    size = masks.shape[1]
    up = np.asarray(jax.image.resize(jnp.asarray(maps), (n, size, size), "bilinear"))
    flat = up.reshape(n, -1)
    pixel_hit = masks.reshape(n, -1)[np.arange(n), flat.argmax(1)]
    cover = masks.reshape(n, h, size // h, w, size // w).any(axis=(2, 4)).reshape(n, -1)
    patch_hit = cover[np.arange(n), maps.reshape(n, -1).argmax(1)]
    lo, hi = flat.min(1, keepdims=True), flat.max(1, keepdims=True)
    pred = ((flat - lo) / np.maximum(hi - lo, 1e-6) > 0.5).reshape(masks.shape)
    inter = (pred & masks).sum(axis=(1, 2))
    union = (pred | masks).sum(axis=(1, 2))
    return {
        "point_pixel": float(pixel_hit.mean()),
        "point_patch": float(patch_hit.mean()),
        "miou": float((inter / np.maximum(union, 1)).mean()),
        "n": int(n),
    }


def crop(image: np.ndarray, mask: np.ndarray, size: int, min_side: int = 32) -> np.ndarray:
    """A square crop around the mask (1.6 x its extent, at least `min_side`), resized to size."""
    ys, xs = np.nonzero(mask)
    cy, cx = (ys.min() + ys.max()) / 2, (xs.min() + xs.max()) / 2
    side = max(1.6 * max(ys.max() - ys.min(), xs.max() - xs.min()), min_side)
    s = image.shape[0]
    side = min(side, s)
    y0 = int(np.clip(cy - side / 2, 0, s - side))
    x0 = int(np.clip(cx - side / 2, 0, s - side))
    patch = image[y0 : y0 + int(side), x0 : x0 + int(side)].astype(np.float32) / 255.0
    return np.asarray(jax.image.resize(jnp.asarray(patch), (size, size, 3), "bilinear"))


class Probe:
    """Embeddings and maps of one params tree through the public CLIP encoders (jitted)."""

    def __init__(self, cfg: EncoderConfig, params: Params, batch: int = 32):
        self.image_encoder, self.text_encoder = make_clip(cfg)
        self.params, self.batch = params, batch
        self._dense = jax.jit(lambda p, x: self.image_encoder(p, x))
        self._pooled = jax.jit(lambda p, x: self.image_encoder.pooled(p, x))
        self._text = jax.jit(lambda p, t: self.text_encoder(p, t))

    def _batched(self, fn, x: np.ndarray) -> np.ndarray:
        parts = []
        for i in range(0, len(x), self.batch):
            chunk = x[i : i + self.batch]
            pad = self.batch - len(chunk)  # one shape, one compile
            chunk = np.concatenate([chunk, np.repeat(chunk[-1:], pad, 0)]) if pad else chunk
            parts.append(np.asarray(fn(self.params, jnp.asarray(chunk)))[: self.batch - pad])
        return np.concatenate(parts)

    def pooled(self, images01: np.ndarray) -> np.ndarray:
        """(N, S, S, 3) float in [0, 1] -> (N, D)."""
        return self._batched(self._pooled, images01)

    def dense(self, images01: np.ndarray) -> np.ndarray:
        """(N, S, S, 3) float in [0, 1] -> (N, h, w, D) MaskCLIP features."""
        return self._batched(self._dense, images01)

    def text(self, texts: Sequence[str]) -> np.ndarray:
        """N strings -> (N, D)."""
        return self._batched(self._text, self.text_encoder.tokenize(list(texts)))

    def cosine_maps(self, images01: np.ndarray, texts: Sequence[str]) -> np.ndarray:
        """(N, h, w) cosine of image i's MaskCLIP map with text i."""
        feats = self.dense(images01)
        t = self.text(texts)
        feats = feats / np.linalg.norm(feats, axis=-1, keepdims=True)
        t = t / np.linalg.norm(t, axis=-1, keepdims=True)
        return np.einsum("nhwd,nd->nhw", feats, t)
