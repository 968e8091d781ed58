"""The backbone and ACT as one module (`EndToEndACT`), its config and its optimizer.

`EndToEndACT` has ACT's call signature, with raw uint8 frames (B, n_cam, H, W, 3) where ACT takes
backbone features, and params {"backbone": the encoder's tree, "policy": ACT's}. So the frozen
path's step, loss and gather (`train.make_train_step`, `loss.act_loss`, `train.with_gather`) run
on it unchanged. Frozen backbone leaves (BatchNorm statistics, CLIP's text tower:
`trainable_backbone.param_labels`) get no gradient and no update.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import flax.linen as nn
import jax
import optax

from skills.act.config import ACTConfig, ACTSpec
from skills.act.model import ACT, PolicyInputs, init_act
from skills.act.train import TrainConfig
from skills.act.trainable_backbone import FROZEN, TRAINED, make_batch_features, param_labels
from skills.types import Params

POLICY = "policy"


@dataclasses.dataclass(frozen=True)
class E2EConfig:
    """What end-to-end training adds to `TrainConfig` (which still sets the policy's optimizer).

    Attributes:
      backbone_lr: AdamW learning rate of the backbone (LeRobot's `optimizer_lr_backbone`,
        1e-5 there as its policy lr); None: the policy's `TrainConfig.lr`. Warm-up as the policy.
      backbone_weight_decay: AdamW weight decay of the backbone; None: `TrainConfig.weight_decay`.
      calibrate_frames: training frames (evenly spread) whose statistics become the frozen
        BatchNorm statistics of a randomly initialised backbone before training
        (`trainable_backbone.calibrate_batchnorm`); 0 keeps the init's mean 0 / var 1.
        Pretrained weights (`--weights`) always keep their own statistics.
    """

    backbone_lr: float | None = None
    backbone_weight_decay: float | None = None
    calibrate_frames: int = 128

    def __post_init__(self):
        if self.backbone_lr is not None and not self.backbone_lr > 0:
            raise ValueError(f"E2EConfig.backbone_lr must be > 0 or None, got {self.backbone_lr}")
        wd = self.backbone_weight_decay
        if wd is not None and wd < 0:
            raise ValueError(f"E2EConfig.backbone_weight_decay must be >= 0 or None, got {wd}")
        if self.calibrate_frames < 0:
            raise ValueError(
                f"E2EConfig.calibrate_frames must be >= 0, got {self.calibrate_frames}"
            )


class EndToEndACT(nn.Module):
    """Backbone + ACT with ACT's signature: `inputs.features` holds raw uint8 frames
    (B, n_cam, H, W, 3); params are {"backbone": the encoder's tree, "policy": ACT's}.

    Attributes:
      cfg: policy config.
      spec: data spec (the backbone's feature size and grid).
      encoder: `skills.encoders` ImageEncoder.
      frozen: backbone param paths never trained (BN statistics, CLIP's text tower), as tuples
        of names: gradients stop there.
    """

    cfg: ACTConfig
    spec: ACTSpec
    encoder: Any
    frozen: tuple[tuple[str, ...], ...] = ()

    @nn.compact
    def __call__(self, inputs: PolicyInputs, actions=None, is_pad=None, *, train: bool):
        enc_params = self.param("backbone", lambda key: self.encoder.init(key))
        frozen = set(self.frozen)

        def stop(path, x):
            names = tuple(getattr(k, "key", str(k)) for k in path)
            return jax.lax.stop_gradient(x) if names in frozen else x

        enc_params = jax.tree_util.tree_map_with_path(stop, enc_params)
        feats = make_batch_features(self.encoder)(enc_params, inputs.features)
        policy = ACT(self.cfg, self.spec, name=POLICY)
        return policy(inputs.replace(features=feats), actions, is_pad, train=train)


def make_e2e_model(cfg: ACTConfig, spec: ACTSpec, encoder: Any) -> EndToEndACT:
    """The end-to-end module, its frozen backbone paths filled in (`trainable_backbone`)."""
    labels = param_labels(encoder, jax.eval_shape(encoder.init, jax.random.key(0)))
    frozen = [
        tuple(getattr(k, "key", str(k)) for k in path)
        for path, label in jax.tree_util.tree_leaves_with_path(labels)
        if label == FROZEN
    ]
    return EndToEndACT(cfg, spec, encoder, frozen=tuple(sorted(frozen)))


def optimizer_labels(model: EndToEndACT) -> Params:
    """The label tree of the {"backbone", "policy"} params (`make_e2e_optimizer`)."""
    key = jax.random.key(0)
    policy = jax.eval_shape(lambda k: init_act(ACT(model.cfg, model.spec), k), key)
    return {
        "backbone": param_labels(model.encoder, jax.eval_shape(model.encoder.init, key)),
        POLICY: jax.tree.map(lambda _: POLICY, policy),
    }


def make_e2e_optimizer(
    cfg: TrainConfig, e2e: E2EConfig, labels: Params
) -> optax.GradientTransformation:
    """Global-norm clip over everything, then AdamW per group: the policy at `cfg.lr`, the
    backbone at `e2e.backbone_lr`, frozen leaves never updated (no weight decay either)."""

    def adamw(lr: float, wd: float):
        sched: Any = optax.linear_schedule(0.0, lr, cfg.warmup_steps) if cfg.warmup_steps else lr
        return optax.adamw(sched, weight_decay=wd)

    b_lr = cfg.lr if e2e.backbone_lr is None else e2e.backbone_lr
    b_wd = cfg.weight_decay if e2e.backbone_weight_decay is None else e2e.backbone_weight_decay
    groups = {
        POLICY: adamw(cfg.lr, cfg.weight_decay),
        TRAINED: adamw(b_lr, b_wd),
        FROZEN: optax.set_to_zero(),
    }
    return optax.chain(
        optax.clip_by_global_norm(cfg.grad_clip), optax.multi_transform(groups, labels)
    )


def make_predict_fn(model: EndToEndACT) -> Callable[[Params, PolicyInputs], tuple]:
    """Training-time inference `(params, inputs with raw frames) -> (actions, end_logits)`,
    normalised, latent 0 (what validation measures and `SkillPolicy` deploys)."""

    def predict(params, inputs):
        out, _ = model.apply({"params": params}, inputs, train=False)
        return out.actions, out.end_logits

    return predict
