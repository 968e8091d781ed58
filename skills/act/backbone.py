"""The frozen backbone of a skill: encoder objects, their params, and a per-text embedding cache.

The params are never trained. They come from a converted pretrained file (`weights`) or, where
no weights exist (tests, benchmarks, machines without the files), from a seeded random init;
either way their fingerprint goes into the feature-cache key and the checkpoint, and a policy
refuses other weights. The one exception is an end-to-end run (`skills.act.train_e2e`, the ACT
baseline): its backbone is `trained`, its params are stored in the checkpoint, and `weights` /
`seed` then record where training started.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

from skills.act.features import FeatureCache, build_feature_cache
from skills.encoders import (
    EncoderConfig,
    load_pretrained,
    make_clip,
    make_image_encoder,
    params_fingerprint,
)


@dataclasses.dataclass(eq=False)
class Backbone:
    """A frozen image encoder (+ CLIP text tower) with its params.

    Attributes:
      cfg: encoder config.
      encoder: image encoder, `(params, images in [0, 1]) -> (B, h, w, C)`.
      text_encoder: CLIP text encoder (same params), or None for non-CLIP backbones.
      params: frozen params.
      fingerprint: `params_fingerprint(params)`.
      weights: file the params were loaded from, or None (random init from `seed`); for a
        trained backbone, the file its training started from.
      seed: init seed when `weights` is None.
      trained: the params were trained with the policy (end to end) and come from the policy's
        checkpoint; features then reach the policy in float32 (no float16 feature cache).
    """

    cfg: EncoderConfig
    encoder: Any
    text_encoder: Any
    params: Any
    fingerprint: str
    weights: str | None
    seed: int
    trained: bool = False
    _text_cache: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def info(self) -> dict[str, Any]:
        """What a checkpoint records about the backbone ("trained" only for a trained one)."""
        info: dict[str, Any] = {
            "fingerprint": self.fingerprint,
            "weights": self.weights,
            "seed": self.seed,
        }
        if self.trained:
            info["trained"] = True
        return info

    def encoder_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self.cfg)

    def feature_cache(
        self,
        episode_files: Sequence[str | os.PathLike],
        *,
        cameras: Sequence[str],
        cache_root: str | os.PathLike,
        progress: Callable[[int, int], None] | None = None,
        skip_corrupt: bool = False,
    ) -> tuple[FeatureCache, bool]:
        """`build_feature_cache` of these episodes under this backbone: (cache, built)."""
        return build_feature_cache(
            episode_files,
            encoder=self.encoder,
            enc_params=self.params,
            encoder_cfg=self.encoder_json(),
            fingerprint=self.fingerprint,
            cameras=cameras,
            cache_root=cache_root,
            progress=progress,
            skip_corrupt=skip_corrupt,
        )

    def text_embeddings(self, texts: Sequence[str]) -> np.ndarray:
        """(N, D) CLIP text embeddings, computed once per distinct text.

        Raises:
          ValueError: for a backbone without a text tower.
        """
        if self.text_encoder is None:
            raise ValueError(
                f"backbone {self.cfg.backbone!r} has no text tower: the cross-attention map needs "
                "CLIP (use --no-cross-attention with resnet18 / dinov2)"
            )
        for t in texts:
            if t not in self._text_cache:
                tokens = self.text_encoder.tokenize([t])
                emb = _jitted_call(self.text_encoder)(self.params, tokens)
                self._text_cache[t] = np.asarray(emb)[0]
        return np.stack([self._text_cache[t] for t in texts])


@functools.lru_cache(maxsize=16)
def _jitted_init(encoder: Any):
    return jax.jit(encoder.init)


@functools.lru_cache(maxsize=16)
def _jitted_call(encoder: Any):
    return jax.jit(encoder.__call__)


def load_backbone(
    cfg: EncoderConfig, *, weights: str | Path | None = None, seed: int = 0
) -> Backbone:
    """Build the encoder(s) and their frozen params.

    Args:
      cfg: encoder config.
      weights: pretrained file (`skills.encoders.load_pretrained` formats), or None for a
        seeded random init.
      seed: random-init seed.
    """
    if cfg.backbone == "clip":
        encoder, text_encoder = make_clip(cfg)
    else:
        encoder, text_encoder = make_image_encoder(cfg), None
    if weights is not None:
        params = load_pretrained(cfg, weights)
    else:
        params = _jitted_init(encoder)(jax.random.key(seed))
    return Backbone(
        cfg=cfg,
        encoder=encoder,
        text_encoder=text_encoder,
        params=params,
        fingerprint=params_fingerprint(params),
        weights=None if weights is None else str(Path(weights).absolute()),
        seed=seed,
    )


# The repository root: shipped skills record their backbone file relative to it.
REPO_ROOT = Path(__file__).resolve().parents[2]


def resolve_weights(weights: str | None) -> str | None:
    """A recorded backbone file as a path that exists here: as recorded, else (a relative path, as
    shipped checkpoints record `checkpoints/clip-sim/...`) under the repository root. The
    fingerprint check after loading is what guarantees it is the same file."""
    if weights is None or Path(weights).exists() or Path(weights).is_absolute():
        return weights
    in_repo = REPO_ROOT / weights
    return str(in_repo) if in_repo.exists() else weights


def backbone_from_meta(
    encoder: dict[str, Any], backbone: dict[str, Any], params: Any = None
) -> Backbone:
    """The backbone a checkpoint was trained with (re-made from its recorded source or `params`).

    A trained backbone (`backbone["trained"]`) has no source to re-make it from: its `params`
    (the checkpoint's) are required.

    Raises:
      ValueError: when the resulting weights' fingerprint differs from the recorded one, or a
        trained backbone comes without params.
    """
    cfg = EncoderConfig(**encoder)
    trained = bool(backbone.get("trained", False))
    if params is None and trained:
        raise ValueError(
            "the backbone was trained with the policy (end to end) and its params are not in "
            "this checkpoint; pass them, or load a checkpoint that stores them"
        )
    if params is None:
        weights = resolve_weights(backbone.get("weights"))
        b = load_backbone(cfg, weights=weights, seed=int(backbone.get("seed", 0)))
    else:
        enc, txt = make_clip(cfg) if cfg.backbone == "clip" else (make_image_encoder(cfg), None)
        b = Backbone(
            cfg=cfg,
            encoder=enc,
            text_encoder=txt,
            params=params,
            fingerprint=params_fingerprint(params),
            weights=backbone.get("weights") if trained else None,
            seed=int(backbone.get("seed", 0)),
            trained=trained,
        )
    if b.fingerprint != backbone["fingerprint"]:
        raise ValueError(
            f"backbone weights fingerprint {b.fingerprint} differs from the checkpoint's "
            f"{backbone['fingerprint']} (trained with weights={backbone.get('weights')}, "
            f"seed={backbone.get('seed')}): the policy only works with the backbone it was "
            "trained on"
        )
    return b
