"""The ACT objective: masked L1 on the action chunk, the CVAE's KL term, and the end-head BCE.

`loss = l1 + kl_weight * kl + end_weight * bce` (+ `target_weight` times the localisation head's
L1, + `point_weight` times the pointing head's cross-entropy), with the L1 and BCE averaged over
the chunk steps that lie inside the episode (LeRobot 0.6's masked mean). Validation
(`act_eval_loss`) runs the policy as deployed: no dropout, no CVAE posterior (latent 0), so it measures what inference does.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from flax import struct

from skills.act.config import ACTConfig
from skills.act.model import ACT, PolicyInputs
from skills.types import Metrics, Params


@struct.dataclass
class ACTBatch:
    """One training batch.

    Attributes:
      inputs: observation at the chunk start.
      actions: (B, k, A) normalised target actions (last action repeated past the end).
      is_pad: (B, k) bool, chunk steps past the episode end.
      end: (B, k) float32 end labels (1 on the demo's last n frames).
      imitate: (B,) float32 weight of each sample's action terms (0: a failed episode, which
        trains the end head only); None: all 1.
      target: (B, 3) normalised task-target position for the localisation head
        (`ACTConfig.target_weight`), or None.
      point: (B, n_cam) int32 index of the image token showing the target in each camera, -1
        where none does, for the pointing head (`ACTConfig.point_weight`), or None.
    """

    inputs: PolicyInputs
    actions: jax.Array
    is_pad: jax.Array
    end: jax.Array
    imitate: jax.Array | None = None
    target: jax.Array | None = None
    point: jax.Array | None = None


def _point_terms(aux, batch: ACTBatch) -> tuple[jax.Array, jax.Array] | None:
    """(cross-entropy, accuracy) of the pointing head over the labelled (frame, camera) pairs
    (None when the model has no such head)."""
    if aux.get("point") is None:
        return None
    if batch.point is None:
        raise ValueError("ACTConfig.point_weight > 0 needs the batch's target tokens")
    logits, label = aux["point"], batch.point  # (B, n_cam, T), (B, n_cam)
    known = (label >= 0).astype(jnp.float32)
    n = jnp.maximum(known.sum(), 1.0)
    ce = optax.softmax_cross_entropy_with_integer_labels(logits, jnp.maximum(label, 0))
    hit = (jnp.argmax(logits, axis=-1) == label).astype(jnp.float32)
    return (ce * known).sum() / n, (hit * known).sum() / n


def _target_l1(aux, batch: ACTBatch) -> jax.Array | None:
    """Mean L1 of the localisation head (None when the model or the batch has none)."""
    if aux.get("target") is None:
        return None
    if batch.target is None:
        raise ValueError("ACTConfig.target_weight > 0 needs the batch's target positions")
    return jnp.mean(jnp.abs(aux["target"] - batch.target))


def _chunk_terms(out, batch: ACTBatch) -> tuple[jax.Array, jax.Array, jax.Array]:
    valid = (~batch.is_pad).astype(jnp.float32)  # (B, k)
    n_valid = jnp.maximum(valid.sum(), 1.0)
    imitated = valid if batch.imitate is None else valid * batch.imitate[:, None]
    n_imitated = jnp.maximum(imitated.sum(), 1.0)
    abs_err = jnp.abs(out.actions - batch.actions)  # (B, k, A)
    l1 = (abs_err * imitated[..., None]).sum() / (n_imitated * batch.actions.shape[-1])
    bce = optax.sigmoid_binary_cross_entropy(out.end_logits, batch.end)  # (B, k)
    bce = (bce * valid).sum() / n_valid
    pred = out.end_logits > 0
    acc = ((pred == (batch.end > 0.5)) * valid).sum() / n_valid
    return l1, bce, acc


def act_loss(
    params: Params, batch: ACTBatch, key: jax.Array, *, model: ACT, cfg: ACTConfig
) -> tuple[jax.Array, Metrics]:
    """Training loss.

    Args:
      params: policy params.
      batch: the batch.
      key: PRNG key (dropout and the CVAE sample).
      model: the policy module.
      cfg: its config (loss weights).

    Returns:
      (loss, metrics) with metrics "train/loss", "train/l1", "train/kl", "train/end_bce",
      "train/end_acc".
    """
    key_drop, key_latent = jax.random.split(key)
    out, aux = model.apply(
        {"params": params},
        batch.inputs,
        batch.actions,
        batch.is_pad,
        train=True,
        rngs={"dropout": key_drop, "latent": key_latent},
    )
    l1, bce, acc = _chunk_terms(out, batch)
    if aux["mu"] is not None:
        mu, log_sigma_x2 = aux["mu"], aux["log_sigma_x2"]
        kl = jnp.mean(jnp.sum(-0.5 * (1 + log_sigma_x2 - mu**2 - jnp.exp(log_sigma_x2)), -1))
    else:
        kl = jnp.zeros(())
    loss = l1 + cfg.kl_weight * kl + cfg.end_weight * bce
    metrics = {"train/l1": l1, "train/kl": kl, "train/end_bce": bce, "train/end_acc": acc}
    target_l1 = _target_l1(aux, batch)
    if target_l1 is not None:
        loss = loss + cfg.target_weight * target_l1
        metrics["train/target_l1"] = target_l1
    point = _point_terms(aux, batch)
    if point is not None:
        loss = loss + cfg.point_weight * point[0]
        metrics["train/point_ce"], metrics["train/point_acc"] = point
    metrics["train/loss"] = loss
    return loss, metrics


def act_eval_loss(params: Params, batch: ACTBatch, *, model: ACT, cfg: ACTConfig) -> Metrics:
    """Validation metrics of the deployed policy (deterministic, latent 0).

    Returns:
      "val/loss" (l1 + end_weight * bce), "val/l1", "val/end_bce", "val/end_acc".
    """
    out, aux = model.apply({"params": params}, batch.inputs, train=False)
    l1, bce, acc = _chunk_terms(out, batch)
    metrics = {
        "val/loss": l1 + cfg.end_weight * bce,
        "val/l1": l1,
        "val/end_bce": bce,
        "val/end_acc": acc,
    }
    target_l1 = _target_l1(aux, batch)
    if target_l1 is not None:  # not in val/loss: it stays comparable with runs without the head
        metrics["val/target_l1"] = target_l1
    point = _point_terms(aux, batch)
    if point is not None:  # nor this: the deployed chunk never reads the pointing head
        metrics["val/point_ce"], metrics["val/point_acc"] = point
    return metrics
