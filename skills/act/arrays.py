"""Training arrays: every frame of the dataset on one axis, the train / val split, and batches.

The trainer gathers each batch from these arrays (on device when they fit, see
`TrainConfig.device_features_max_gb`), so no per-step host-to-device copy of features happens.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from flax import struct

from skills.act.config import ACTConfig, ACTSpec
from skills.act.loss import ACTBatch
from skills.act.model import PolicyInputs, token_grid
from skills.data.episodes import EpisodeData
from skills.data.normalize import NormStats
from skills.data.pointing import pixel_tokens, target_pixels
from skills.data.proprio import episode_state, proprio_kind, state_dim, with_hand


@struct.dataclass
class TrainArrays:
    """All frames of the dataset on one axis, normalised (device- or host-resident).

    Attributes:
      features: (N, n_cam, h, w, C) float16 backbone maps.
      state: (N, S) normalised policy state (`skills.data.proprio`).
      action: (N, A) normalised actions.
      end: (N,) float32 end labels.
      episode: (N,) int32 episode of each frame.
      text_emb: (E, n_texts, D) per-episode text embeddings, or None.
      imitate: (N,) float32, 1 on frames of successful episodes, 0 on failed ones (None: all
        imitated). A failed episode teaches the end head what "not done" looks like (its end
        labels are all 0) but its actions are not imitated.
      target: (N, 3) normalised task-target position of each frame for the localisation head
        (`ACTConfig.target_weight`), or None.
      point: (N, n_cam) int32 image token showing the target in each camera, -1 where none
        does (`skills.data.pointing`; `ACTConfig.point_weight`), or None.
    """

    features: Any
    state: Any
    action: Any
    end: Any
    episode: Any
    text_emb: Any = None
    imitate: Any = None
    target: Any = None
    point: Any = None


def gather_batch(arrays: TrainArrays, frames, idx, is_pad) -> ACTBatch:
    """The batch of frames `frames` (B,) with chunk indices `idx` (B, k) (numpy or jax)."""
    text = None if arrays.text_emb is None else arrays.text_emb[arrays.episode[frames]]
    inputs = PolicyInputs(
        state=arrays.state[frames], features=arrays.features[frames], text_emb=text
    )
    imitate = None if arrays.imitate is None else arrays.imitate[frames]
    target = None if arrays.target is None else arrays.target[frames]
    point = None if arrays.point is None else arrays.point[frames]
    return ACTBatch(
        inputs=inputs, actions=arrays.action[idx], is_pad=is_pad, end=arrays.end[idx],
        imitate=imitate, target=target, point=point,
    )  # fmt: skip


def split_episodes(episodes: Sequence[EpisodeData], val_fraction: float) -> tuple[list, list]:
    """(train, val) episode indices: split="val" episodes, else the last `val_fraction` of them.

    With a single episode, validation reuses it (the caller reports that).
    """
    val = [i for i, e in enumerate(episodes) if e.split == "val"]
    train = [i for i, e in enumerate(episodes) if e.split != "val"]
    if val and train:
        return train, val
    n = len(episodes)
    if n == 1:
        return [0], [0]
    n_val = min(max(1, math.ceil(val_fraction * n)), n - 1) if val_fraction > 0 else 0
    idx = list(range(n))
    return (idx[: n - n_val], idx[n - n_val :]) if n_val else (idx, idx)


def episode_texts(episodes: Sequence[EpisodeData], n_texts: int) -> list[tuple[str, ...]]:
    """Exactly `n_texts` texts per episode: the first ones, the last repeated if there are fewer."""
    out = []
    for i, e in enumerate(episodes):
        if not e.task_texts:
            raise ValueError(
                f"episode {i} (task {e.task!r}) has no task_texts; cross-attention needs at least "
                "one (or train with --no-cross-attention)"
            )
        texts = list(e.task_texts[:n_texts])
        texts += [texts[-1]] * (n_texts - len(texts))
        out.append(tuple(texts))
    return out


def data_spec(
    episodes: Sequence[EpisodeData],
    *,
    feature_dim: int,
    grid: tuple[int, int],
    text_dim: int,
    privileged: bool = False,
    hand: bool = False,
) -> ACTSpec:
    """The policy's data spec: its state is `skills.data.proprio`'s kind for the episodes' qpos
    width (our robot's recorded qpos -> "robot": no world position or yaw); `privileged`: the
    episodes carry the target's position (`skills.data.privileged.with_target`); `hand`: the
    state also reads the hand's position (`skills.data.proprio.with_hand`).

    Raises:
      ValueError: episodes of different qpos or action widths.
    """
    widths = {(e.qpos.shape[1], e.action.shape[1]) for e in episodes}
    if len(widths) != 1:
        raise ValueError(f"episodes have different (qpos, action) widths: {sorted(widths)}")
    ((nq, na),) = widths
    kind = "privileged" if privileged else proprio_kind(nq)
    if hand:
        kind = with_hand(kind)
    return ACTSpec(
        state_dim=state_dim(kind, nq),
        action_dim=na,
        feature_dim=feature_dim,
        grid=grid,
        text_dim=text_dim,
        proprio=kind,
    )


def make_train_arrays(
    episodes: Sequence[EpisodeData],
    features: np.ndarray,
    norm_stats: dict[str, NormStats],
    text_emb: np.ndarray | None,
    *,
    proprio: str,
    target: np.ndarray | None = None,
    point: np.ndarray | None = None,
) -> TrainArrays:
    """Host arrays of the dataset (features may be a memmap; they are not copied here); the
    state is `proprio`'s vector of each frame's qpos (the spec's `proprio`); `target` (N, 3)
    the localisation head's positions [m] (`skills.data.privileged.target_offsets`), stored
    standardised (training only: the deployed policy never reads them); `point` (N, n_cam) the
    pointing head's token labels (`skills.data.pointing.pixel_tokens`)."""
    lengths = [e.length for e in episodes]
    if features.shape[0] != sum(lengths):
        raise ValueError(f"features have {features.shape[0]} frames, episodes {sum(lengths)}")
    cat = lambda xs: np.concatenate(xs, axis=0)  # noqa: E731
    state = cat([episode_state(e.qpos, proprio) for e in episodes])
    return TrainArrays(
        features=features,
        state=norm_stats["state"].normalize(state).astype(np.float32),
        action=norm_stats["action"].normalize(cat([e.action for e in episodes])).astype(np.float32),
        # a failed episode never reached the end: none of its frames is an end frame
        end=cat([e.end * bool(e.success) for e in episodes]).astype(np.float32),
        episode=np.repeat(np.arange(len(episodes), dtype=np.int32), lengths),
        text_emb=None if text_emb is None else np.asarray(text_emb, np.float32),
        imitate=np.repeat(
            np.array([float(bool(e.success)) for e in episodes], np.float32), lengths
        ),
        target=None if target is None else _standardised(np.asarray(target, np.float32)),
        point=None if point is None else _point_labels(point, sum(lengths)),
    )


def pointing_labels(
    episodes: Sequence[EpisodeData], cfg: ACTConfig, spec: ACTSpec
) -> np.ndarray | None:
    """(N, n_cam) the pointing head's labels on the policy's token grid (after its pooling),
    all episodes' frames concatenated; None without the head (`ACTConfig.point_weight` 0)."""
    if cfg.point_weight <= 0:
        return None
    return pixel_tokens(target_pixels(episodes, cfg.cameras), token_grid(cfg, spec))


def _point_labels(point, n: int) -> np.ndarray:
    x = np.asarray(point)
    if x.ndim != 2 or x.shape[0] != n or not np.issubdtype(x.dtype, np.integer):
        raise ValueError(
            f"pointing labels must be (N={n}, n_cam) integers, got {x.shape} {x.dtype}"
        )
    return x.astype(np.int32)


def _standardised(x: np.ndarray) -> np.ndarray:
    if x.shape != (x.shape[0], 3):
        raise ValueError(f"target positions must be (N, 3), got {x.shape}")
    return ((x - x.mean(0)) / np.maximum(x.std(0), 1e-2)).astype(np.float32)


def episode_frames(lengths: Sequence[int], eps: Sequence[int]) -> np.ndarray:
    """Global frame indices (on the concatenated axis) of the episodes `eps`."""
    offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    return np.concatenate([offsets[e] + np.arange(lengths[e]) for e in eps])
