"""Synthetic demos: a learnable toy 'reach the object' dataset for smoke runs and tests."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from skills.data.episodes import CAMERAS, EpisodeData, write_episode

_SYNTH_OBJECTS = (("red ball", (230, 40, 40)), ("blue box", (40, 60, 230)))


def make_synthetic_episode(
    seed: int,
    *,
    length: int = 40,
    image_hw: tuple[int, int] = (32, 32),
    cameras: Sequence[str] = CAMERAS,
    nq: int = 6,
) -> EpisodeData:
    """A toy 'reach the object' demo that an image-conditioned policy can learn.

    A coloured square sits at a random spot; the arm's qpos moves to it over the episode; the action
    is a WBC command whose EE target is the object position and whose twist is the remaining offset;
    the gripper closes over the last quarter. The object's position is visible only in the images
    (the head camera sees it at its position, the wrist camera sees the remaining offset), so the
    policy must use them.

    Args:
      seed: picks the object, its position and the start pose.
      length: T.
      image_hw: (H, W) of every camera.
      cameras: camera names.
      nq: qpos size (the first 2 dims are the arm's planar position).

    Returns:
      The episode (command == action).
    """
    rng = np.random.default_rng(seed)
    h, w = image_hw
    name, colour = _SYNTH_OBJECTS[seed % len(_SYNTH_OBJECTS)]
    target = rng.uniform(-0.8, 0.8, size=2)
    start = rng.uniform(-0.3, 0.3, size=2)
    s = np.linspace(0.0, 1.0, length)[:, None]
    pos = start + (target - start) * (3 * s**2 - 2 * s**3)  # (T, 2) smooth reach
    qpos = np.concatenate([pos, np.zeros((length, nq - 2))], 1)
    qpos[:, 2:] = 0.1 * np.sin(np.arange(length)[:, None] * 0.1 + np.arange(nq - 2))
    qvel = np.gradient(qpos, axis=0)
    remaining = target - pos  # (T, 2)
    gripper = (s[:, 0] > 0.75).astype(np.float32)
    action = np.concatenate(
        [
            remaining,
            np.zeros((length, 1)),  # twist
            target[None].repeat(length, 0),
            np.full((length, 1), 0.3),  # ee_pos
            np.tile([1.0, 0.0, 0.0, 0.0], (length, 1)),  # ee_quat
            gripper[:, None],
        ],
        axis=1,
    ).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w]
    images = {}
    for cam in cameras:
        frames = np.full((length, h, w, 3), 90, np.uint8)
        for t in range(length):
            p = target if cam == cameras[0] else 0.5 * remaining[t]
            cy, cx = (p[1] + 1) / 2 * (h - 1), (p[0] + 1) / 2 * (w - 1)
            blob = (np.abs(yy - cy) <= h / 8) & (np.abs(xx - cx) <= w / 8)
            frames[t][blob] = colour
        images[cam] = frames
    return EpisodeData(
        qpos=qpos,
        qvel=qvel,
        images=images,
        action=action,
        command=action,
        task_texts=(name,),
        task="reach",
        seed=seed,
        fps=50.0,
    )


def write_synthetic_dataset(
    data_dir: str | os.PathLike,
    *,
    n_episodes: int = 8,
    length: int = 40,
    image_hw: tuple[int, int] = (32, 32),
    cameras: Sequence[str] = CAMERAS,
    seed: int = 0,
) -> list[Path]:
    """Write `n_episodes` synthetic episodes (`make_synthetic_episode`) to `data_dir`."""
    paths = []
    for i in range(n_episodes):
        ep = make_synthetic_episode(seed + i, length=length, image_hw=image_hw, cameras=cameras)
        if i == n_episodes - 1 and n_episodes > 1:
            ep = dataclasses.replace(ep, split="val")
        p = Path(data_dir) / f"episode_{i}.hdf5"
        write_episode(p, ep)
        paths.append(p)
    return paths
