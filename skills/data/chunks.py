"""Action chunks: the k-step action windows ACT predicts, clamped to the episode with a pad mask."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def chunk_indices(length: int, starts: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame indices of action chunks, clamped to the episode, with the padding mask.

    Args:
      length: T, frames in the episode.
      starts: (N,) start frames in [0, T).
      k: chunk size.

    Returns:
      idx: (N, k) frame indices; past the end they repeat the last frame (T - 1).
      is_pad: (N, k) bool, True where the chunk runs past the episode end.
    """
    starts = np.asarray(starts)
    if np.any(starts < 0) or np.any(starts >= length):
        raise ValueError(f"chunk starts must lie in [0, {length}), got {starts}")
    idx = starts[:, None] + np.arange(k)[None, :]  # (N, k)
    is_pad = idx >= length
    return np.minimum(idx, length - 1), is_pad


def action_chunk(action: np.ndarray, start: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k actions from `start` on, padded with the last action past the episode end.

    Args:
      action: (T, A) actions of one episode.
      start: first frame.
      k: chunk size.

    Returns:
      chunk: (k, A).
      is_pad: (k,) bool, True on padded steps (masked out of the loss).
    """
    idx, is_pad = chunk_indices(action.shape[0], np.array([start]), k)
    return action[idx[0]], is_pad[0]


def flat_chunk_indices(
    lengths: Sequence[int], frames: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """`chunk_indices` over episodes concatenated on one time axis.

    Args:
      lengths: (E,) frames per episode.
      frames: (N,) global frame indices into the concatenation.
      k: chunk size.

    Returns:
      idx: (N, k) global indices, clamped to each frame's own episode.
      is_pad: (N, k) bool.
    """
    lengths = np.asarray(lengths)
    ends = np.cumsum(lengths)  # exclusive end of each episode
    ep = np.searchsorted(ends, frames, side="right")
    last = ends[ep] - 1
    idx = frames[:, None] + np.arange(k)[None, :]
    is_pad = idx > last[:, None]
    return np.minimum(idx, last[:, None]), is_pad
