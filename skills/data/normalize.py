"""Normalisation statistics (`NormStats`) of states and actions, stored with checkpoints."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from skills.data.episodes import EpisodeData
from skills.data.proprio import episode_state


@dataclasses.dataclass(frozen=True, eq=False)
class NormStats:
    """Per-dimension statistics of one array (state or action), stored with checkpoints.

    Attributes:
      mean, std, min, max: (D,) float32. `std` is floored at `min_std` so constant dims (e.g. the
        quaternion of a fixed orientation) normalise to 0 instead of blowing up.
    """

    mean: np.ndarray
    std: np.ndarray
    min: np.ndarray
    max: np.ndarray

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, np.asarray(getattr(self, f.name), np.float32))
        shapes = {f.name: getattr(self, f.name).shape for f in dataclasses.fields(self)}
        if len(set(shapes.values())) != 1 or self.mean.ndim != 1:
            raise ValueError(f"NormStats fields must all be (D,), got {shapes}")
        if np.any(self.std <= 0):
            raise ValueError("NormStats.std must be > 0")

    @property
    def dim(self) -> int:
        return int(self.mean.shape[0])

    def normalize(self, x):
        """(x - mean) / std, on numpy or jax arrays of shape (..., D)."""
        return (x - self.mean) / self.std

    def denormalize(self, x):
        """Inverse of `normalize`."""
        return x * self.std + self.mean

    def to_json(self) -> dict[str, list[float]]:
        return {f.name: getattr(self, f.name).tolist() for f in dataclasses.fields(self)}

    @classmethod
    def from_json(cls, d: Mapping[str, Sequence[float]]) -> NormStats:
        missing = {f.name for f in dataclasses.fields(cls)} - set(d)
        if missing:
            raise ValueError(f"NormStats JSON lacks {sorted(missing)}")
        return cls(**{f.name: np.asarray(d[f.name]) for f in dataclasses.fields(cls)})


def compute_norm_stats(arrays: Sequence[np.ndarray], *, min_std: float = 1e-2) -> NormStats:
    """Per-dimension mean / std / min / max over the frames of several episodes.

    Args:
      arrays: (T_i, D) arrays, one per episode.
      min_std: floor on the standard deviation.

    Returns:
      The stats.
    """
    if not arrays:
        raise ValueError("compute_norm_stats needs at least one array")
    x = np.concatenate([np.asarray(a, np.float64) for a in arrays], axis=0)
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"compute_norm_stats needs (T, D) arrays with frames, got {x.shape}")
    return NormStats(mean=x.mean(0), std=np.maximum(x.std(0), min_std), min=x.min(0), max=x.max(0))


def dataset_norm_stats(
    episodes: Sequence[EpisodeData], *, proprio: str, min_std: float = 1e-2
) -> dict:
    """{"state": NormStats of the policy state, "action": NormStats of action} over `episodes`.

    Args:
      episodes: the training episodes.
      proprio: how the state comes from qpos (`skills.data.proprio`, the spec's `proprio`).
      min_std: floor on the standard deviation.
    """
    return {
        "state": compute_norm_stats(
            [episode_state(e.qpos, proprio) for e in episodes], min_std=min_std
        ),
        "action": compute_norm_stats([e.action for e in episodes], min_std=min_std),
    }
