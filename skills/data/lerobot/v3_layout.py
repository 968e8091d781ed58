"""LeRobotDataset v3.0 layout of our episodes: paths, features, frame rows, tasks, splits.

The pure half of the writer (`v3_write` owns the files): what LeRobot's loader expects to find,
derived from the episodes. The mapping of our fields is in the package docstring
(`skills.data.lerobot`).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from skills.data.episodes import EpisodeData
from skills.data.lerobot.common import (
    ACTION_KEY,
    CAMERA_PREFIX,
    COMMAND_KEY,
    END_KEY,
    OURS,
    STATE_KEY,
    VELOCITY_KEY,
)
from skills.data.lerobot.stats import image_stats, vector_stats
from wbc.command import COMMAND_SIZE

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
CODEC_NAMES = {"libsvtav1": "av1", "libx264": "h264", "libx265": "hevc"}
"""ffmpeg encoder -> the codec name LeRobot records in a video feature's info."""
COMMAND_NAMES = ("vx", "vy", "yaw_rate", "ee_x", "ee_y", "ee_z", "ee_qw", "ee_qx", "ee_qy", "ee_qz")
COMMAND_NAMES += ("gripper",)  # `wbc.command.Command.to_array`'s layout


def lerobot_task(ep: EpisodeData) -> str:
    """The task string a LeRobot policy is given: our policy's texts (`task_texts`) comma-joined,
    leaving out a text that another one contains ("blue block" beside "pick up the blue
    block"), or the task name when an episode has no texts."""
    texts = [t for t in ep.task_texts if not any(t != u and t in u for u in ep.task_texts)]
    return ", ".join(dict.fromkeys(texts)) or ep.task


@dataclasses.dataclass(frozen=True)
class Spec:
    """What every episode of one dataset must share."""

    fps: float
    nq: int
    nv: int
    na: int
    command: bool
    cameras: tuple[tuple[str, int, int], ...]  # (name, H, W)

    @classmethod
    def of(cls, ep: EpisodeData) -> Spec:
        cams = tuple((c, *ep.images[c].shape[1:3]) for c in ep.cameras)
        return cls(
            float(ep.fps), ep.qpos.shape[1], ep.qvel.shape[1], ep.action.shape[1],
            ep.command is not None, cams,
        )  # fmt: skip

    def features(self, vcodec: str) -> dict:
        def vec(n, names):
            return {"dtype": "float32", "shape": [n], "names": list(names)}

        def scalar(dtype):
            return {"dtype": dtype, "shape": [1], "names": None}

        feats = {STATE_KEY: vec(self.nq, [f"qpos_{i}" for i in range(self.nq)])}
        if self.nv:
            feats[VELOCITY_KEY] = vec(self.nv, [f"qvel_{i}" for i in range(self.nv)])
        act_names = COMMAND_NAMES if self.na == COMMAND_SIZE else [f"a_{i}" for i in range(self.na)]
        feats[ACTION_KEY] = vec(self.na, act_names)
        if self.command:
            feats[COMMAND_KEY] = vec(COMMAND_SIZE, COMMAND_NAMES)
        for key in (END_KEY, "next.done", "next.success"):
            feats[key] = scalar("bool")
        for cam, h, w in self.cameras:
            feats[CAMERA_PREFIX + cam] = {
                "dtype": "video",
                "shape": [h, w, 3],
                "names": ["height", "width", "channels"],
                "info": {
                    "video.height": h,
                    "video.width": w,
                    "video.codec": CODEC_NAMES[vcodec],
                    "video.pix_fmt": "yuv420p",
                    "video.is_depth_map": False,
                    "video.fps": fps_json(self.fps),
                    "video.channels": 3,
                    "has_audio": False,
                },
            }
        feats["timestamp"] = scalar("float32")
        for key in ("frame_index", "episode_index", "index", "task_index"):
            feats[key] = scalar("int64")
        return feats


def fps_json(fps: float) -> int | float:
    return int(fps) if float(fps).is_integer() else float(fps)


def check_layout(ep: EpisodeData, spec: Spec, where: str) -> None:
    got = Spec.of(ep)
    for f in dataclasses.fields(Spec):
        if getattr(got, f.name) != getattr(spec, f.name):
            raise ValueError(
                f"{where}: {f.name} is {getattr(got, f.name)}, the first episode's is "
                f"{getattr(spec, f.name)} (a LeRobotDataset has one layout)"
            )
    for cam, h, w in spec.cameras:
        if h % 2 or w % 2:  # yuv420p halves the chroma planes
            raise ValueError(f"{where}: camera {cam!r} is {h}x{w}; yuv420p video needs even sizes")


def frame_table(ep: EpisodeData, ep_idx: int, start: int, task_idx: int):
    """The data-parquet rows of one episode (fixed-size lists, as LeRobot writes them)."""
    import pyarrow as pa

    t = ep.length

    def vec(x):
        x = np.ascontiguousarray(x, np.float32)
        return pa.FixedSizeListArray.from_arrays(pa.array(x.reshape(-1)), x.shape[1])

    last = np.arange(t) == t - 1
    cols = {STATE_KEY: vec(ep.qpos)}
    if ep.qvel.shape[1]:
        cols[VELOCITY_KEY] = vec(ep.qvel)
    cols[ACTION_KEY] = vec(ep.action)
    if ep.command is not None:
        cols[COMMAND_KEY] = vec(ep.command)
    cols[END_KEY] = pa.array(ep.end.astype(bool))
    cols["next.done"] = pa.array(last)
    cols["next.success"] = pa.array(last & bool(ep.success))
    cols["timestamp"] = pa.array((np.arange(t) / ep.fps).astype(np.float32))
    cols["frame_index"] = pa.array(np.arange(t, dtype=np.int64))
    cols["episode_index"] = pa.array(np.full(t, ep_idx, np.int64))
    cols["index"] = pa.array(np.arange(start, start + t, dtype=np.int64))
    cols["task_index"] = pa.array(np.full(t, task_idx, np.int64))
    return pa.table(cols)


def episode_stats(table, ep: EpisodeData) -> dict:
    stats = {}
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        values = (col.flatten() if hasattr(col, "flatten") else col).to_numpy(zero_copy_only=False)
        stats[name] = vector_stats(np.asarray(values, np.float64).reshape(len(col), -1))
    for cam in ep.cameras:
        stats[CAMERA_PREFIX + cam] = image_stats(ep.images[cam])
    return stats


def episode_row(
    ep: EpisodeData,
    ep_idx: int,
    task: str,
    file: dict[str, int],
    start: int,
    file_start: int,
    stats: dict,
    video_keys: list[str],
) -> dict:
    """One episode's row of meta/episodes/*.parquet.

    Args:
      ep: the episode.
      ep_idx: its episode_index.
      task: its LeRobot task string.
      file: {"chunk_index", "file_index"} of the file group it is in (data, videos, metadata).
      start: index of its first frame in the dataset.
      file_start: frames before it in its group's files (its video span starts there).
      stats: its per-feature stats (`episode_stats`).
      video_keys: the video features.
    """
    c, f = file["chunk_index"], file["file_index"]
    row = {
        "episode_index": ep_idx,
        "tasks": [task],
        "length": ep.length,
        "data/chunk_index": c,
        "data/file_index": f,
        "dataset_from_index": start,
        "dataset_to_index": start + ep.length,
    }
    for key in video_keys:
        row[f"videos/{key}/chunk_index"], row[f"videos/{key}/file_index"] = c, f
        row[f"videos/{key}/from_timestamp"] = file_start / ep.fps
        row[f"videos/{key}/to_timestamp"] = (file_start + ep.length) / ep.fps
    row["meta/episodes/chunk_index"], row["meta/episodes/file_index"] = c, f
    for feat, st in stats.items():
        for name, value in st.items():
            row[f"stats/{feat}/{name}"] = np.asarray(value).tolist()
    row[OURS + "task"], row[OURS + "task_texts"] = ep.task, list(ep.task_texts)
    row[OURS + "split"], row[OURS + "seed"] = ep.split, int(ep.seed)
    row[OURS + "success"] = bool(ep.success)
    return row


def tasks_table(names: list[str], pa):
    """meta/tasks.parquet as pandas writes `DataFrame({"task_index": ...}, index=tasks)`, so
    LeRobot's `pd.read_parquet` gets the task strings back as the index."""
    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": None},
            {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0",
    }  # fmt: skip
    table = pa.table(
        {
            "task_index": pa.array(range(len(names)), pa.int64()),
            "__index_level_0__": pa.array(names, pa.string()),
        }
    )
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def split_ranges(splits: list[str]) -> dict[str, str]:
    """info.json's splits ({"train": "0:7", "val": "7:8"}) from the episodes' split names.

    LeRobot states a split as one range of episodes. When some split's episodes are not
    contiguous, no ranges can state them: info.json then lists every episode as "train" (each
    episode's own split stays in the episodes metadata, `wildlma/split`, which we read back).
    """
    ranges: dict[str, list[int]] = {}
    for i, s in enumerate(splits):
        ranges.setdefault(s, []).append(i)
    if all(idx == list(range(idx[0], idx[-1] + 1)) for idx in ranges.values()):
        return {s: f"{idx[0]}:{idx[-1] + 1}" for s, idx in ranges.items()}
    return {"train": f"0:{len(splits)}"}
