"""Frozen image and text encoders for the skills: CLIP (MaskCLIP dense), ResNet-18, DINOv2.

Public API (see `skills.encoders.api`): `EncoderConfig`, `ImageEncoder`, `ClipTextEncoder`,
`make_image_encoder`, `make_clip`, `load_pretrained`, `params_fingerprint`. Where to get real
weights and how to convert them: docs/WEIGHTS.md.
"""

from skills.encoders.api import (
    ClipTextEncoder,
    EncoderConfig,
    ImageEncoder,
    clip_logits,
    convert_state_dict,
    expected_shapes,
    load_pretrained,
    make_clip,
    make_image_encoder,
    params_fingerprint,
)
from skills.encoders.rules import CheckpointMismatchError
from skills.encoders.tokenizer import ClipTokenizer

__all__ = [
    "CheckpointMismatchError",
    "ClipTextEncoder",
    "ClipTokenizer",
    "EncoderConfig",
    "ImageEncoder",
    "clip_logits",
    "convert_state_dict",
    "expected_shapes",
    "load_pretrained",
    "make_clip",
    "make_image_encoder",
    "params_fingerprint",
]
