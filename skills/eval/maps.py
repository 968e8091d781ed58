"""MaskCLIP text maps on demonstration frames: what the cross-attention of CLIP-ACT is fed.

For a few frames of a recorded episode (head and wrist cameras), the cosine of the sim CLIP's
dense MaskCLIP features with the episode's object words, at the encoder's input size; and a
figure of them over the frames, for the ablation notebook.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from skills.data.episodes import read_episode
from skills.encoders.api import load_pretrained
from skills.encoders.simclip.evaluate import Probe
from skills.encoders.simclip.io import SHIPPED_DIR, WEIGHTS_FILE, encoder_config_of
from wbc.report import save_figure


@dataclasses.dataclass(frozen=True)
class TextMap:
    """One frame's map: image (S, S, 3) uint8 at the encoder's size, map (h, w) cosines."""

    camera: str
    frame: int
    text: str
    image: np.ndarray
    cosine: np.ndarray


def load_probe(folder: Path | str = SHIPPED_DIR) -> Probe:
    """The sim CLIP (or any checkpoint folder of its layout) behind the public encoder API."""
    enc = encoder_config_of(folder)
    return Probe(enc, load_pretrained(enc, Path(folder) / WEIGHTS_FILE), batch=8)


def episode_text_maps(
    episode: Path | str,
    probe: Probe,
    fractions: Sequence[float] = (0.0, 0.5, 1.0),
    cameras: Sequence[str] | None = None,
    text: str | None = None,
) -> list[TextMap]:
    """Maps of the frames at `fractions` of the episode's length, for each camera.

    Args:
      episode: an `episode_<i>.hdf5`.
      probe: `load_probe()`.
      fractions: where in the episode, 0 = first frame, 1 = last.
      cameras: default all the episode's cameras.
      text: default the episode's first object word (what the skill was conditioned on).
    """
    ep = read_episode(episode)
    text = text or (ep.task_texts[0] if ep.task_texts else ep.task)
    size = probe.image_encoder.cfg.image_size
    frames = sorted({min(ep.length - 1, round(f * (ep.length - 1))) for f in fractions})
    out = []
    for cam in cameras or ep.cameras:
        if cam not in ep.images:
            raise KeyError(f"{episode}: no camera {cam!r}; it has {sorted(ep.images)}")
        raw = ep.images[cam][frames].astype(np.float32) / 255.0
        images = np.asarray(
            jax.image.resize(jnp.asarray(raw), (len(frames), size, size, 3), "bilinear")
        )
        cos = probe.cosine_maps(images, [text] * len(frames))
        for i, t in enumerate(frames):
            img = (np.clip(images[i], 0, 1) * 255).astype(np.uint8)
            out.append(TextMap(cam, int(t), text, img, cos[i]))
    return out


def map_figure(maps: Sequence[TextMap], path: Path | str) -> Path:
    """A grid: per camera a row of frames and a row of their maps (upsampled) over them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cams = list(dict.fromkeys(m.camera for m in maps))
    frames = sorted({m.frame for m in maps})
    rows, cols = 2 * len(cams), len(frames)
    fig, axes = plt.subplots(rows, cols, figsize=(2.4 * cols, 2.4 * rows))
    axes = np.atleast_2d(axes).reshape(rows, cols)
    for m in maps:
        r, c = 2 * cams.index(m.camera), frames.index(m.frame)
        size = m.image.shape[0]
        up = np.asarray(jax.image.resize(jnp.asarray(m.cosine), (size, size), "bilinear"))
        axes[r, c].imshow(m.image)
        axes[r, c].set_title(f"{m.camera}, frame {m.frame}", fontsize=7)
        axes[r + 1, c].imshow(m.image)
        axes[r + 1, c].imshow(up, alpha=0.5, cmap="jet")
        axes[r + 1, c].set_title(f"map of '{m.text}'", fontsize=7)
    for ax in axes.ravel():
        ax.axis("off")
    return save_figure(fig, path)
