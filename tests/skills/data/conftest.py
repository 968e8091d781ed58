"""Shared fixtures of the data tests."""

from __future__ import annotations

import numpy as np
import pytest

from skills.data.episodes import EpisodeData


def _episode(t=15, seed=0, cams=("head", "wrist")) -> EpisodeData:
    rng = np.random.default_rng(seed)
    return EpisodeData(
        qpos=rng.normal(size=(t, 5)),
        qvel=rng.normal(size=(t, 4)),
        images={c: rng.integers(0, 255, (t, 8, 12, 3), dtype=np.uint8) for c in cams},
        action=rng.normal(size=(t, 11)),
        command=rng.normal(size=(t, 11)),
        task_texts=("door handle", "the red mug ☕"),
        task="open_door",
        split="val",
        seed=7,
        success=False,
        fps=30.0,
    )


@pytest.fixture
def make_episode():
    """`make_episode(t=15, seed=0, cams=("head", "wrist"))`: a random valid episode."""
    return _episode
