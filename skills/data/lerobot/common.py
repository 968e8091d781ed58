"""What the LeRobotDataset readers (v2.x, v3.0) share: info.json, feature columns, video decoding."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from skills.data.episodes import EpisodeData, EpisodeFormatError, end_labels

CAMERA_PREFIX = "observation.images."
STATE_KEY = "observation.state"
VELOCITY_KEY = "observation.velocity"
ACTION_KEY = "action"
END_KEY = "end"
COMMAND_KEY = "command"
OURS = "wildlma/"
"""Prefix of the v3.0 episodes-metadata columns that carry our fields LeRobot has no place for."""


def read_info(root: Path, versions: tuple[str, ...]) -> dict:
    """`meta/info.json` of a dataset whose `codebase_version` starts with one of `versions`."""
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise EpisodeFormatError(f"{info_path}: missing; {root} is not a LeRobotDataset")
    try:
        info = json.loads(info_path.read_text())
    except json.JSONDecodeError as e:
        raise EpisodeFormatError(f"{info_path}: not valid JSON ({e})") from e
    version = str(info.get("codebase_version", ""))
    if not version.startswith(versions):
        raise EpisodeFormatError(
            f"{info_path}: codebase_version {version!r} is not supported here (reads "
            f"{' / '.join(v + 'x' if v.endswith('.') else v for v in versions)})"
        )
    if not isinstance(info.get("features"), dict):
        raise EpisodeFormatError(f"{info_path}: no 'features' mapping")
    return info


def camera_features(
    info: dict, cameras: Mapping[str, str] | None, info_path: Path
) -> dict[str, str]:
    """LeRobot camera feature key -> our camera name, checked against `info["features"]`.

    None maps every "observation.images.<name>" (or "observation.image") image / video feature
    to "<name>" (or "head").
    """
    features = info["features"]
    if cameras is None:
        cameras = {}
        for key, feat in features.items():
            if feat.get("dtype") in ("video", "image") and key.startswith("observation.image"):
                name = key.removeprefix(CAMERA_PREFIX).removeprefix("observation.")
                cameras[key] = "head" if name == "image" else name
    for key in cameras:
        if key not in features or features[key].get("dtype") not in ("video", "image"):
            raise EpisodeFormatError(f"{info_path}: {key!r} is not an image/video feature")
    if not cameras:
        raise EpisodeFormatError(f"{info_path}: no camera features")
    return dict(cameras)


def check_features(info: dict, keys: tuple[str, ...], info_path: Path) -> None:
    features = info["features"]
    for key in keys:
        if key not in features:
            raise EpisodeFormatError(f"{info_path}: no feature {key!r} (has {sorted(features)})")


def list_column(table, key: str, path: Path) -> np.ndarray:
    """A numeric feature column (scalar, list or fixed-size list) as (rows, n) float32."""
    import pyarrow as pa

    if key not in table.column_names:
        raise EpisodeFormatError(f"{path}: no column {key!r} (columns: {table.column_names})")
    col = table.column(key).combine_chunks()
    if pa.types.is_list(col.type) or pa.types.is_fixed_size_list(col.type):
        values = col.flatten().to_numpy(zero_copy_only=False)
        return np.asarray(values, np.float32).reshape(len(col), -1)
    return np.asarray(col.to_numpy(zero_copy_only=False), np.float32).reshape(len(col), -1)


def decode_video(
    path: str | os.PathLike,
    *,
    start_s: float = 0.0,
    num_frames: int | None = None,
    fps: float | None = None,
) -> np.ndarray:
    """Frames of a video file as (T, H, W, 3) uint8 RGB (ffmpeg via imageio-ffmpeg: AV1, H.264...).

    Args:
      path: the video.
      start_s: first frame's timestamp [s] (v3.0 files hold many episodes one after another).
      num_frames: frames to return from there (default: to the end of the file).
      fps: the video's frame rate; needed with `start_s > 0`: ffmpeg seeks to half a frame
        before `start_s` and keeps the frames from there, so a timestamp a little off
        (float rounding of from_timestamp) still starts at the right frame.

    Returns:
      (T, H, W, 3) uint8.
    """
    import imageio_ffmpeg

    path = Path(path)
    if not path.is_file():
        raise EpisodeFormatError(f"{path}: missing video file")
    input_params, output_params = [], ["-fps_mode", "passthrough"]
    if start_s > 0:
        if not fps:
            raise ValueError("decode_video: start_s > 0 needs the video's fps")
        input_params = ["-ss", f"{max(start_s - 0.5 / fps, 0.0):.6f}"]
    if num_frames is not None:
        output_params += ["-frames:v", str(int(num_frames))]
    try:
        reader = imageio_ffmpeg.read_frames(
            str(path), pix_fmt="rgb24", input_params=input_params, output_params=output_params
        )
        meta = next(reader)
        w, h = meta["size"]
        frames = [np.frombuffer(buf, np.uint8).reshape(h, w, 3) for buf in reader]
    except (OSError, RuntimeError, StopIteration) as e:
        raise EpisodeFormatError(f"{path}: cannot decode video ({e})") from e
    if not frames:
        raise EpisodeFormatError(f"{path}: no frames from {start_s:.3f} s")
    if num_frames is not None and len(frames) < num_frames:
        raise EpisodeFormatError(
            f"{path}: {len(frames)} frames from {start_s:.3f} s, the episode has {num_frames}"
        )
    return np.stack(frames)


def decode_image_column(table, key: str, path: Path) -> np.ndarray:
    """An "image" feature column (PNG / JPEG bytes, or a path) as (rows, H, W, 3) uint8 RGB."""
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


def sort_frames(table):
    """Rows of one episode in frame order (writers need not store them sorted)."""
    if "frame_index" in table.column_names:
        return table.take(np.argsort(table.column("frame_index").to_numpy(), kind="stable"))
    return table


def episode_from_table(
    table,
    images: dict[str, np.ndarray],
    *,
    path: Path,
    state_key: str,
    velocity_key: str,
    action_key: str,
    tasks: tuple[str, ...],
    end_frames: int,
    fps: float,
    **attrs,
) -> EpisodeData:
    """An `EpisodeData` from one episode's rows (sorted) and its decoded camera frames.

    The end labels are the table's "end" column when it has one (our exports), else the last
    `end_frames` frames (LeRobot has no end signal). `attrs` are the remaining `EpisodeData`
    fields (task, split, seed, success); `command` is the table's "command" column if any.
    """
    qpos = list_column(table, state_key, path)
    t = qpos.shape[0]
    action = list_column(table, action_key, path)
    if velocity_key in table.column_names:
        qvel = list_column(table, velocity_key, path)
    else:
        qvel = np.zeros((t, 0), np.float32)
    for cam, frames in images.items():
        if frames.shape[0] < t:
            raise EpisodeFormatError(
                f"{path}: camera {cam!r} has {frames.shape[0]} frames, the episode has {t} rows"
            )
        images[cam] = frames[:t]
    if END_KEY in table.column_names:
        end = list_column(table, END_KEY, path)[:, 0].astype(np.uint8)
    else:
        end = end_labels(t, end_frames)
    if COMMAND_KEY in table.column_names:  # our exports: the WBC command beside the action
        attrs.setdefault("command", list_column(table, COMMAND_KEY, path))
    attrs.setdefault("task", tasks[0] if tasks else "")
    try:
        return EpisodeData(
            qpos=qpos,
            qvel=qvel,
            images=images,
            action=action,
            task_texts=tasks,
            end=end,
            fps=fps,
            **attrs,
        )
    except ValueError as e:
        raise EpisodeFormatError(f"{path}: {e}") from e
