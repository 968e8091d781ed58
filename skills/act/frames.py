"""Raw camera frames of a dataset in host memory, for end-to-end backbone training.

The frozen path never holds images (its feature cache is built episode by episode); end-to-end
training gathers every batch's uint8 frames from one (N, n_cam, H, W, 3) array in the order of
the training arrays (about 0.9 GB for 9k frames of two 128 x 128 cameras). Episodes whose images
cannot be read are left out and named, as the feature cache does.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from skills.act.arrays import episode_frames
from skills.data.episodes import EpisodeData, EpisodeFormatError, read_episode


def episode_images(
    paths: Sequence[Path], cameras: Sequence[str], *, skip_corrupt: bool
) -> tuple[np.ndarray, list[int], list[tuple[str, str]]]:
    """The frames of every readable episode, in order: (N, n_cam, H, W, 3) uint8 in host memory.

    Returns:
      (images, indices of the episodes kept, (file, reason) of those left out).

    Raises:
      EpisodeFormatError: an unreadable episode (unless `skip_corrupt`), a missing camera, cameras
        of different sizes, or no readable episode.
    """
    chunks, kept, skipped = [], [], []
    for i, p in enumerate(paths):
        try:
            ep = read_episode(p)
        except EpisodeFormatError as e:
            if not skip_corrupt:
                raise
            skipped.append((str(p), str(e)))
            continue
        missing = [c for c in cameras if c not in ep.images]
        if missing:
            raise EpisodeFormatError(f"{p}: has no camera(s) {missing} (cameras asked: {cameras})")
        shapes = {ep.images[c].shape[1:] for c in cameras}
        if len(shapes) != 1:
            raise EpisodeFormatError(f"{p}: cameras {cameras} differ in size {sorted(shapes)}")
        chunks.append(np.stack([ep.images[c] for c in cameras], axis=1))  # (T, n_cam, H, W, 3)
        kept.append(i)
    if not chunks:
        raise EpisodeFormatError(f"no episode's images could be read: {skipped}")
    if len({c.shape[1:] for c in chunks}) != 1:
        raise EpisodeFormatError(
            f"episodes differ in image size: {sorted({c.shape[1:] for c in chunks})}"
        )
    return np.concatenate(chunks), kept, skipped


def calibration_frames(episodes: Sequence[EpisodeData], images: np.ndarray, eps, n: int):
    """(n * n_cam, H, W, 3) frames evenly spread over the episodes `eps`, all cameras."""
    pool = episode_frames([e.length for e in episodes], eps)
    pick = pool[np.linspace(0, len(pool) - 1, min(n, len(pool))).round().astype(np.int64)]
    return images[pick].reshape((-1, *images.shape[2:]))
