"""LeRobotDataset v2.0 / v2.1 reader: one parquet (+ one mp4 per camera) per episode."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from skills.data.episodes import END_FRAMES, EpisodeData, EpisodeFormatError
from skills.data.lerobot.common import (
    ACTION_KEY,
    STATE_KEY,
    VELOCITY_KEY,
    camera_features,
    check_features,
    decode_image_column,
    decode_video,
    episode_from_table,
    read_info,
    sort_frames,
)


def _read_jsonl(path: Path) -> list[dict]:
    if not path.is_file():
        raise EpisodeFormatError(f"{path}: missing (LeRobotDataset v2.x metadata)")
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def parse_splits(info: dict) -> dict[str, tuple[int, int]]:
    """info.json's `splits` ({"train": "0:40", ...}) as name -> [lo, hi) episode ranges."""
    splits = {}
    for name, rng in info.get("splits", {}).items():
        lo, hi = (int(x) for x in str(rng).split(":"))
        splits[name] = (lo, hi)
    return splits


def split_of(splits: dict[str, tuple[int, int]], idx: int) -> str:
    return next((n for n, (lo, hi) in splits.items() if lo <= idx < hi), "train")


def read_lerobot_v21(
    root: str | os.PathLike,
    *,
    cameras: Mapping[str, str] | None = None,
    state_key: str = STATE_KEY,
    velocity_key: str = VELOCITY_KEY,
    action_key: str = ACTION_KEY,
    episodes: Sequence[int] | None = None,
    end_frames: int = END_FRAMES,
) -> list[EpisodeData]:
    """Convert a LeRobotDataset v2.0 / v2.1 folder to `EpisodeData`.

    Layout read (paths from `meta/info.json`'s `data_path` / `video_path` templates):
    `meta/info.json`, `meta/episodes.jsonl`, `meta/tasks.jsonl`,
    `data/chunk-000/episode_000000.parquet`, `videos/chunk-000/<video_key>/episode_000000.mp4`.
    Camera features of dtype "video" are decoded from the mp4s, those of dtype "image" from the
    PNG bytes in the parquet. The end labels are made here (LeRobot has none): the last
    `end_frames` frames. `command` is None (a LeRobot action is not known to be a WBC command).

    Args:
      root: dataset folder.
      cameras: LeRobot feature key -> our camera name; None maps every
        "observation.images.<name>" (or "observation.image") feature to "<name>" (or "head").
      state_key: the qpos feature.
      velocity_key: the qvel feature, if present (otherwise qvel is (T, 0)).
      action_key: the action feature.
      episodes: episode indices to read (default all).
      end_frames: n of the end labels.

    Returns:
      One `EpisodeData` per episode.
    """
    import pyarrow.parquet as pq

    root = Path(root)
    info_path = root / "meta" / "info.json"
    info = read_info(root, ("v2.",))
    check_features(info, (state_key, action_key), info_path)
    cameras = camera_features(info, cameras, info_path)
    features = info["features"]

    tasks = {t["task_index"]: t["task"] for t in _read_jsonl(root / "meta" / "tasks.jsonl")}
    ep_meta = {e["episode_index"]: e for e in _read_jsonl(root / "meta" / "episodes.jsonl")}
    chunks_size = int(info.get("chunks_size", 1000))
    splits = parse_splits(info)
    fps = float(info.get("fps", 30))

    out = []
    for idx in sorted(ep_meta) if episodes is None else episodes:
        if idx not in ep_meta:
            raise EpisodeFormatError(f"{root}: episode {idx} is not in meta/episodes.jsonl")
        chunk = idx // chunks_size
        data_path = root / info["data_path"].format(episode_chunk=chunk, episode_index=idx)
        if not data_path.is_file():
            raise EpisodeFormatError(f"{data_path}: missing episode parquet")
        table = sort_frames(pq.read_table(data_path))
        images = {}
        for key, cam in cameras.items():
            if features[key]["dtype"] == "video":
                vpath = root / info["video_path"].format(
                    episode_chunk=chunk, video_key=key, episode_index=idx
                )
                images[cam] = decode_video(vpath)
            else:
                images[cam] = decode_image_column(table, key, data_path)
        success = True
        if "next.success" in table.column_names:
            success = bool(table.column("next.success").to_numpy()[-1])
        ep_tasks = ep_meta[idx].get("tasks") or []
        if not ep_tasks and "task_index" in table.column_names:
            ep_tasks = [tasks[int(table.column("task_index")[0].as_py())]]
        out.append(
            episode_from_table(
                table,
                images,
                path=data_path,
                state_key=state_key,
                velocity_key=velocity_key,
                action_key=action_key,
                tasks=tuple(ep_tasks),
                end_frames=end_frames,
                fps=fps,
                split=split_of(splits, idx),
                seed=-1,
                success=success,
            )
        )
    return out
