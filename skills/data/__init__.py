"""Demonstration data: episodes, folders of them, action chunks, normalisation, readers.

- `episodes`: `EpisodeData` and the ACT-layout hdf5 format (atomic write, validating read).
- `dataset`: the episodes of one folder and their fingerprint.
- `chunks`: action-chunk indices with the padding mask.
- `normalize`: `NormStats` of states and actions.
- `synthetic`: a learnable toy dataset for smoke runs and tests.
- `lerobot`: LeRobotDataset v2.0 / v2.1 -> `EpisodeData`.
"""

# merge shim: re-exports for importers outside this change; the lead rewrites them
from skills.data.chunks import action_chunk, chunk_indices, flat_chunk_indices
from skills.data.dataset import Dataset, dataset_fingerprint, episode_paths, load_dataset
from skills.data.episodes import (
    CAMERAS,
    END_FRAMES,
    FORMAT_VERSION,
    EpisodeData,
    EpisodeFormatError,
    end_labels,
    read_episode,
    write_episode,
)
from skills.data.lerobot import decode_video, read_lerobot_v21
from skills.data.normalize import NormStats, compute_norm_stats, dataset_norm_stats
from skills.data.synthetic import make_synthetic_episode, write_synthetic_dataset

__all__ = [
    "CAMERAS",
    "END_FRAMES",
    "FORMAT_VERSION",
    "Dataset",
    "EpisodeData",
    "EpisodeFormatError",
    "NormStats",
    "action_chunk",
    "chunk_indices",
    "compute_norm_stats",
    "dataset_fingerprint",
    "dataset_norm_stats",
    "decode_video",
    "end_labels",
    "episode_paths",
    "flat_chunk_indices",
    "load_dataset",
    "make_synthetic_episode",
    "read_episode",
    "read_lerobot_v21",
    "write_episode",
    "write_synthetic_dataset",
]
