"""Convert upstream encoder weights (CLIP, ResNet-18, DINOv2) to this repo's msgpack format.

One command per checkpoint (docs/WEIGHTS.md lists where each file comes from):

    python experiments/convert_weights.py --backbone clip --src ViT-B-16.pt --out clip_b16.msgpack
    python experiments/convert_weights.py --backbone clip --src open_clip_model.safetensors \
        --clip-act gelu --out clip_b16_laion.msgpack
    python experiments/convert_weights.py --backbone resnet18 --src resnet18-f37072fd.pth \
        --out resnet18.msgpack
    python experiments/convert_weights.py --backbone dinov2 --variant S/14 \
        --src dinov2_vits14_pretrain.pth --out dinov2_s14.msgpack

The layout (OpenAI / open_clip / HF CLIPModel / torchvision / HF ResNet / DINOv2 hub / HF
Dinov2Model) is detected from the keys; every key and shape is checked against the model of
`--backbone --variant`, and a mismatch names the missing / unexpected keys and wrong shapes. The
output (`flax.serialization` msgpack with provenance: backbone, variant, layout) loads with
`skills.encoders.load_pretrained(cfg, "clip_b16.msgpack")`, without torch. It prints one JSON line:
layout, parameter count, `params_fingerprint` (the feature-cache key) and the output path.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

if not __package__:  # `python experiments/convert_weights.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from experiments.cli import parse
from skills.encoders import EncoderConfig, convert_state_dict, params_fingerprint
from skills.encoders.api import DEFAULT_VARIANT
from skills.encoders.checkpoints import read_state_dict, save_params


@dataclasses.dataclass(frozen=True)
class ConvertConfig:
    """Arguments of the converter.

    Attributes:
      backbone: "clip" | "resnet18" | "dinov2".
      src: upstream checkpoint (.pt / .pth / .bin / .safetensors).
      out: output .msgpack path.
      variant: model variant; empty picks the backbone's default (B/16, 18, S/14).
      clip_act: CLIP activation: "quick_gelu" (OpenAI, HF openai/*) or "gelu" (LAION open_clip).
        Upstream files do not record it; the output does, and loading it into an
        `EncoderConfig` with the other `clip_act` raises.
    """

    backbone: str = "clip"
    src: Path = Path("ViT-B-16.pt")
    out: Path = Path("clip_b16.msgpack")
    variant: str = ""
    clip_act: str = "quick_gelu"

    def __post_init__(self):
        if self.backbone not in DEFAULT_VARIANT:
            raise ValueError(
                f"backbone {self.backbone!r} unknown; expected {list(DEFAULT_VARIANT)}"
            )
        if self.out.suffix != ".msgpack":
            raise ValueError(f"--out must end in .msgpack, got {self.out}")

    @property
    def encoder(self) -> EncoderConfig:
        variant = self.variant or DEFAULT_VARIANT[self.backbone]
        return EncoderConfig(backbone=self.backbone, variant=variant, clip_act=self.clip_act)


def get_config() -> ConvertConfig:
    """Default: OpenAI CLIP ViT-B/16 from `ViT-B-16.pt` in the working directory."""
    return ConvertConfig()


def convert(cfg: ConvertConfig) -> dict[str, object]:
    """Reads, converts, validates and writes one checkpoint; returns a summary."""
    enc = cfg.encoder
    params, layout = convert_state_dict(enc, read_state_dict(cfg.src))
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    act = enc.clip_act if enc.backbone == "clip" else ""
    save_params(
        cfg.out, params, backbone=enc.backbone, variant=enc.variant, layout=layout, clip_act=act
    )
    leaves = [np.asarray(x) for x in _leaves(params)]
    return {
        "backbone": enc.backbone,
        "variant": enc.variant,
        "clip_act": enc.clip_act if enc.backbone == "clip" else None,
        "layout": layout,
        "num_params": int(sum(x.size for x in leaves)),
        "fingerprint": params_fingerprint(params),
        "out": str(cfg.out),
    }


def _leaves(tree: object) -> list[object]:
    if isinstance(tree, dict):
        return [leaf for v in tree.values() for leaf in _leaves(v)]
    return [tree]


def main(cfg: ConvertConfig) -> None:
    print(json.dumps(convert(cfg)))


if __name__ == "__main__":
    main(parse(ConvertConfig, default=get_config(), description=__doc__))
