"""Saving a pretrained sim CLIP where `load_pretrained` reads it (the encoder msgpack format).

Weights are stored in float16 to fit the shipped size budget; `load_pretrained` computes in
float32, and every number in the shipped eval table is measured on the stored (rounded) weights.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jax
import numpy as np

from skills.encoders import checkpoints
from skills.encoders.api import EncoderConfig
from skills.types import Params

WEIGHTS_FILE = "clip_sim.msgpack"
# The shipped sim CLIP (checkpoints/clip-sim/), resolved from the package, not the current folder:
# the default image/text encoder of skill training when no real CLIP weights are given.
SHIPPED_DIR = Path(__file__).resolve().parents[3] / "checkpoints" / "clip-sim"
LAYOUT = "simclip"


def save_checkpoint(
    folder: str | Path, params: Params, cfg: EncoderConfig, meta: dict[str, Any], half: bool = True
) -> Path:
    """Writes `WEIGHTS_FILE` (params, float16 when `half`) and `config.json` (`meta` + encoder)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    dtype = np.float16 if half else np.float32
    host = jax.tree.map(lambda a: np.asarray(a, dtype), params)
    path = folder / WEIGHTS_FILE
    tmp = folder / (WEIGHTS_FILE + ".tmp")
    checkpoints.save_params(
        tmp, host, backbone=cfg.backbone, variant=cfg.variant, layout=LAYOUT, clip_act=cfg.clip_act
    )
    tmp.replace(path)
    encoder = {"backbone": cfg.backbone, "variant": cfg.variant, "image_size": cfg.image_size,
               "clip_act": cfg.clip_act}  # fmt: skip
    (folder / "config.json").write_text(json.dumps({"encoder": encoder, **meta}, indent=2) + "\n")
    return path


def encoder_config_of(folder: str | Path) -> EncoderConfig:
    """The `EncoderConfig` recorded beside a saved checkpoint."""
    enc = json.loads((Path(folder) / "config.json").read_text())["encoder"]
    return EncoderConfig(**enc)
