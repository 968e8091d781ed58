"""Contrastive losses: symmetric InfoNCE (CLIP's) and a MaskCLIP grounding term.

`info_nce` is CLIP's loss with a learnable log temperature; it takes a positives matrix because in
rendered worlds two images of a batch often hold an object of the same name ("a red cube"), and
treating those pairs as negatives would teach the model to tell identical captions apart.

`grounding_loss` trains the dense path the skills read: for each caption of an image, a softmax
over the image's patches of the MaskCLIP cosine map is pulled toward the object's patch coverage
(from the segmentation masks). It is what makes the map of a text peak on its object, which
image-level InfoNCE alone does not ask for in a small model trained from scratch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _normalize(x: jax.Array) -> jax.Array:
    return x / jnp.linalg.norm(x, axis=-1, keepdims=True).clip(1e-6)


def info_nce(
    image_emb: jax.Array,
    text_emb: jax.Array,
    logit_scale: jax.Array,
    positives: jax.Array | None = None,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Symmetric InfoNCE.

    Args:
      image_emb: (B, D) image embeddings (any norm).
      text_emb: (B, D) text embeddings, text i written for image i.
      logit_scale: () log inverse temperature; logits are `exp(logit_scale) * cos`.
      positives: (B, B) bool, [i, j] when text j describes image i (default: the diagonal);
        each row and column needs at least one.

    Returns:
      loss (mean of the image->text and text->image cross-entropies), metrics.
    """
    b = image_emb.shape[0]
    pos = jnp.eye(b, dtype=bool) if positives is None else positives
    pos = pos.astype(jnp.float32)
    logits = jnp.exp(logit_scale) * _normalize(image_emb) @ _normalize(text_emb).T  # (B, B)
    target_i2t = pos / pos.sum(axis=1, keepdims=True)
    target_t2i = pos / pos.sum(axis=0, keepdims=True)
    loss_i2t = -(target_i2t * jax.nn.log_softmax(logits, axis=1)).sum(axis=1).mean()
    loss_t2i = -(target_t2i * jax.nn.log_softmax(logits, axis=0)).sum(axis=0).mean()
    hit_i2t = jnp.take_along_axis(pos, jnp.argmax(logits, axis=1)[:, None], axis=1).mean()
    hit_t2i = jnp.take_along_axis(pos, jnp.argmax(logits, axis=0)[None, :], axis=0).mean()
    metrics = {
        "loss_i2t": loss_i2t,
        "loss_t2i": loss_t2i,
        "acc_i2t": hit_i2t,
        "acc_t2i": hit_t2i,
        "temperature": jnp.exp(-logit_scale),
    }
    return 0.5 * (loss_i2t + loss_t2i), metrics


def grounding_loss(
    dense: jax.Array, text_emb: jax.Array, coverage: jax.Array, scale: float
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Patch-softmax grounding of each caption in its own image.

    Args:
      dense: (B, h, w, D) MaskCLIP features.
      text_emb: (B, K, D) embeddings of the image's K slot captions.
      coverage: (B, K, h, w) share of each patch covered by slot k's mask (0 for empty slots).
      scale: inverse temperature of the patch softmax.

    Returns:
      loss (mean over slots that cover any patch), metrics (pointing: argmax patch covered).
    """
    b, h, w, d = dense.shape
    feats = _normalize(dense).reshape(b, h * w, d)
    cos = jnp.einsum("bpd,bkd->bkp", feats, _normalize(text_emb))  # (B, K, hw)
    cover = coverage.reshape(*coverage.shape[:2], h * w)
    mass = cover.sum(-1)  # (B, K)
    valid = (mass > 0).astype(jnp.float32)
    target = cover / jnp.maximum(mass, 1e-6)[..., None]
    nll = -(target * jax.nn.log_softmax(scale * cos, axis=-1)).sum(-1)  # (B, K)
    count = jnp.maximum(valid.sum(), 1.0)
    hit = jnp.take_along_axis(cover, jnp.argmax(cos, -1)[..., None], -1)[..., 0] > 0
    return (nll * valid).sum() / count, {"point_acc": (hit * valid).sum() / count}


def patch_coverage(labels: jax.Array, slots: int, patch: int) -> jax.Array:
    """(B, S, S) label maps (0 background, k + 1 slot k) -> (B, K, S/patch, S/patch) coverage."""
    b, hh, ww = labels.shape
    onehot = jax.nn.one_hot(labels.astype(jnp.int32) - 1, slots, dtype=jnp.float32)  # 0 -> zeros
    grid = onehot.reshape(b, hh // patch, patch, ww // patch, patch, slots).mean(axis=(2, 4))
    return grid.transpose(0, 3, 1, 2)
