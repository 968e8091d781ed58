"""LeRobot feature statistics: per-episode min/max/mean/std/count/quantiles and their aggregate.

The numbers follow LeRobot's `compute_stats` conventions, so its normalisers (MEAN_STD, MIN_MAX,
QUANTILES) read them unchanged: vectors get per-dimension stats over the episode's frames;
images get per-channel stats of pixels scaled to [0, 1], shaped (3, 1, 1); `count` is (1,).
The dataset's stats are the count-weighted aggregate of the episodes' (pooled variance; the
quantiles are count-weighted means of the episodes' quantiles, as LeRobot aggregates them).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)
IMAGE_SAMPLE_FRAMES = 50
"""At most this many evenly spaced frames of an episode enter its image stats (as LeRobot
samples images), at every other pixel: a close estimate at a small cost."""

Stats = dict[str, np.ndarray]


def vector_stats(x: np.ndarray) -> Stats:
    """Stats of one episode's (T, D) feature (a (T,) feature counts as D = 1)."""
    x = np.asarray(x, np.float64).reshape(len(x), -1)
    out = {
        "min": x.min(0),
        "max": x.max(0),
        "mean": x.mean(0),
        "std": x.std(0),
        "count": np.array([len(x)], np.int64),
    }
    qs = np.quantile(x, QUANTILES, axis=0)
    out.update(zip(QUANTILE_KEYS, qs, strict=True))
    return out


def image_stats(frames: np.ndarray) -> Stats:
    """Per-channel stats of (T, H, W, 3) uint8 frames, in [0, 1], each shaped (3, 1, 1)."""
    idx = np.unique(np.linspace(0, len(frames) - 1, min(len(frames), IMAGE_SAMPLE_FRAMES)).round())
    px = frames[idx.astype(int), ::2, ::2].reshape(-1, 3).astype(np.float64) / 255.0
    out = {k: v.reshape(3, 1, 1) for k, v in vector_stats(px).items() if k != "count"}
    out["count"] = np.array([len(idx)], np.int64)
    return out


def aggregate_stats(per_episode: Sequence[Mapping[str, Stats]]) -> dict[str, Stats]:
    """Dataset stats from the episodes' (feature -> stats), count-weighted.

    Args:
      per_episode: one {feature: stats} per episode.

    Returns:
      {feature: stats} over every feature any episode has.
    """
    keys = list(dict.fromkeys(k for ep in per_episode for k in ep))
    out = {}
    for key in keys:
        eps = [ep[key] for ep in per_episode if key in ep]
        counts = np.stack([s["count"] for s in eps]).astype(np.float64)  # (E, 1)
        means = np.stack([s["mean"] for s in eps])
        w = counts.reshape(counts.shape + (1,) * (means.ndim - 2))
        total = counts.sum()
        mean = (means * w).sum(0) / total
        var = ((np.stack([s["std"] for s in eps]) ** 2 + (means - mean) ** 2) * w).sum(0) / total
        agg = {
            "min": np.min(np.stack([s["min"] for s in eps]), 0),
            "max": np.max(np.stack([s["max"] for s in eps]), 0),
            "mean": mean,
            "std": np.sqrt(var),
            "count": np.array([int(total)], np.int64),
        }
        for q in QUANTILE_KEYS:
            agg[q] = (np.stack([s[q] for s in eps]) * w).sum(0) / total
        out[key] = agg
    return out


def to_json(stats: Mapping[str, Stats]) -> dict:
    """{feature: {stat: nested lists}}, the layout of LeRobot's meta/stats.json."""
    return {k: {s: np.asarray(v).tolist() for s, v in st.items()} for k, st in stats.items()}
