"""LeRobotDataset v2.0 / v2.1 reader: per-episode parquet (+ mp4 per camera) -> `EpisodeData`."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from skills.data.episodes import END_FRAMES, EpisodeData, EpisodeFormatError, end_labels


def _read_jsonl(path: Path) -> list[dict]:
    if not path.is_file():
        raise EpisodeFormatError(f"{path}: missing (LeRobotDataset v2.x metadata)")
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def _list_column(table, key: str, path: Path) -> np.ndarray:
    import pyarrow as pa

    if key not in table.column_names:
        raise EpisodeFormatError(f"{path}: no column {key!r} (columns: {table.column_names})")
    col = table.column(key).combine_chunks()
    if pa.types.is_list(col.type) or pa.types.is_fixed_size_list(col.type):
        values = col.flatten().to_numpy(zero_copy_only=False)
        return np.asarray(values, np.float32).reshape(len(col), -1)
    return np.asarray(col.to_numpy(zero_copy_only=False), np.float32).reshape(len(col), -1)


def decode_video(path: str | os.PathLike) -> np.ndarray:
    """All frames of a video file as (T, H, W, 3) uint8 RGB (ffmpeg via imageio-ffmpeg: AV1,
    H.264, ...)."""
    import imageio_ffmpeg

    path = Path(path)
    if not path.is_file():
        raise EpisodeFormatError(f"{path}: missing video file")
    try:
        reader = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
        meta = next(reader)
        w, h = meta["size"]
        frames = [np.frombuffer(buf, np.uint8).reshape(h, w, 3) for buf in reader]
    except (OSError, RuntimeError, StopIteration) as e:
        raise EpisodeFormatError(f"{path}: cannot decode video ({e})") from e
    if not frames:
        raise EpisodeFormatError(f"{path}: video has no frames")
    return np.stack(frames)


def _decode_image_column(table, key: str, path: Path) -> np.ndarray:
    import cv2

    frames = []
    for item in table.column(key).to_pylist():
        data = item.get("bytes") if isinstance(item, dict) else None
        if data is None and isinstance(item, dict) and item.get("path"):
            data = Path(item["path"]).read_bytes()
        if data is None:
            raise EpisodeFormatError(f"{path}: image column {key!r} has an empty entry")
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise EpisodeFormatError(f"{path}: cannot decode an image of column {key!r}")
        frames.append(img[..., ::-1])
    return np.stack(frames)


def read_lerobot_v21(
    root: str | os.PathLike,
    *,
    cameras: Mapping[str, str] | None = None,
    state_key: str = "observation.state",
    velocity_key: str = "observation.velocity",
    action_key: str = "action",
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
    if not info_path.is_file():
        raise EpisodeFormatError(f"{info_path}: missing; {root} is not a LeRobotDataset")
    info = json.loads(info_path.read_text())
    version = str(info.get("codebase_version", ""))
    if not version.startswith("v2."):
        raise EpisodeFormatError(
            f"{info_path}: codebase_version {version!r} is not supported (v2.0 / v2.1 only; v3.0 "
            "packs many episodes per file)"
        )
    features = info.get("features", {})
    for key in (state_key, action_key):
        if key not in features:
            raise EpisodeFormatError(f"{info_path}: no feature {key!r} (has {sorted(features)})")
    if cameras is None:
        cameras = {}
        for key, feat in features.items():
            if feat.get("dtype") in ("video", "image") and key.startswith("observation.image"):
                name = key.removeprefix("observation.images.").removeprefix("observation.")
                cameras[key] = "head" if name == "image" else name
    for key in cameras:
        if key not in features or features[key].get("dtype") not in ("video", "image"):
            raise EpisodeFormatError(f"{info_path}: {key!r} is not an image/video feature")
    if not cameras:
        raise EpisodeFormatError(f"{info_path}: no camera features")

    tasks = {t["task_index"]: t["task"] for t in _read_jsonl(root / "meta" / "tasks.jsonl")}
    ep_meta = {e["episode_index"]: e for e in _read_jsonl(root / "meta" / "episodes.jsonl")}
    chunks_size = int(info.get("chunks_size", 1000))
    splits = {}
    for name, rng in info.get("splits", {}).items():
        lo, hi = (int(x) for x in str(rng).split(":"))
        splits[name] = (lo, hi)
    fps = float(info.get("fps", 30))

    out = []
    for idx in sorted(ep_meta) if episodes is None else episodes:
        if idx not in ep_meta:
            raise EpisodeFormatError(f"{root}: episode {idx} is not in meta/episodes.jsonl")
        chunk = idx // chunks_size
        data_path = root / info["data_path"].format(episode_chunk=chunk, episode_index=idx)
        if not data_path.is_file():
            raise EpisodeFormatError(f"{data_path}: missing episode parquet")
        table = pq.read_table(data_path)
        if "frame_index" in table.column_names:
            order = np.argsort(table.column("frame_index").to_numpy())
            table = table.take(order)
        qpos = _list_column(table, state_key, data_path)
        t = qpos.shape[0]
        action = _list_column(table, action_key, data_path)
        if velocity_key in table.column_names:
            qvel = _list_column(table, velocity_key, data_path)
        else:
            qvel = np.zeros((t, 0), np.float32)
        images = {}
        for key, cam in cameras.items():
            if features[key]["dtype"] == "video":
                vpath = root / info["video_path"].format(
                    episode_chunk=chunk, video_key=key, episode_index=idx
                )
                frames = decode_video(vpath)
                if frames.shape[0] < t:
                    raise EpisodeFormatError(
                        f"{vpath}: {frames.shape[0]} frames, the parquet has {t} rows"
                    )
                images[cam] = frames[:t]
            else:
                images[cam] = _decode_image_column(table, key, data_path)
        success = True
        if "next.success" in table.column_names:
            success = bool(np.asarray(table.column("next.success").to_numpy())[-1])
        ep_tasks = ep_meta[idx].get("tasks") or []
        if not ep_tasks and "task_index" in table.column_names:
            ep_tasks = [tasks[int(table.column("task_index")[0].as_py())]]
        split = next((n for n, (lo, hi) in splits.items() if lo <= idx < hi), "train")
        try:
            out.append(
                EpisodeData(
                    qpos=qpos,
                    qvel=qvel,
                    images=images,
                    action=action,
                    task_texts=tuple(ep_tasks),
                    end=end_labels(t, end_frames),
                    task=ep_tasks[0] if ep_tasks else "",
                    split=split,
                    seed=-1,
                    success=success,
                    fps=fps,
                )
            )
        except ValueError as e:
            raise EpisodeFormatError(f"{data_path}: {e}") from e
    return out
