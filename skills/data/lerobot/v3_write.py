"""LeRobotDataset v3.0 writer: our episodes -> a folder that LeRobot's `LeRobotDataset` opens.

Episodes stream through one at a time (only one episode's frames are in memory): each group of
`episodes_per_file` episodes shares one data parquet, one episodes-metadata parquet and one mp4
per camera, whose frames are the episodes' frames one after another at the dataset's fps, so an
episode's video span is [from_timestamp, to_timestamp) = [offset, offset + T) / fps. The folder
is built beside `out` and renamed into place at the end, so a failed export leaves no dataset.
The mapping of our fields is in the package docstring (`skills.data.lerobot`).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from skills.data.episodes import EpisodeData
from skills.data.lerobot.common import (
    ACTION_KEY,
    CAMERA_PREFIX,
    COMMAND_KEY,
    END_KEY,
    STATE_KEY,
    VELOCITY_KEY,
)
from skills.data.lerobot.stats import aggregate_stats, image_stats, to_json, vector_stats
from skills.data.lerobot.v3_read import OURS
from wbc.command import COMMAND_SIZE

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
CODEC_NAMES = {"libsvtav1": "av1", "libx264": "h264", "libx265": "hevc"}
"""ffmpeg encoder -> the codec name LeRobot records in a video feature's info."""
COMMAND_NAMES = ("vx", "vy", "yaw_rate", "ee_x", "ee_y", "ee_z", "ee_qw", "ee_qx", "ee_qy", "ee_qz")
COMMAND_NAMES += ("gripper",)  # `wbc.command.Command.to_array`'s layout


@dataclasses.dataclass(frozen=True)
class ExportConfig:
    """How our demonstrations are written as a LeRobotDataset v3.0.

    Attributes:
      vcodec: ffmpeg video encoder: "libsvtav1" (AV1, LeRobot's default), "libx264", "libx265".
      crf: constant rate factor of the encoder (lower = closer to the frames, larger files).
      gop: keyframe interval [frames]; LeRobot uses 2 so that random frame access stays cheap.
      preset: encoder speed preset (libsvtav1: 0-13, higher is faster); None = encoder default.
      episodes_per_file: episodes sharing one data parquet / mp4 per camera.
      chunks_size: files per chunk folder (LeRobot's default 1000).
      robot_type: info.json's robot_type.
      overwrite: replace an existing LeRobotDataset at the destination.
    """

    vcodec: str = "libsvtav1"
    crf: int = 30
    gop: int = 2
    preset: int | None = None
    episodes_per_file: int = 100
    chunks_size: int = 1000
    robot_type: str = "wildlma_b1z1"
    overwrite: bool = False

    def __post_init__(self):
        if self.vcodec not in CODEC_NAMES:
            raise ValueError(
                f"ExportConfig.vcodec must be one of {sorted(CODEC_NAMES)}, got {self.vcodec!r}"
            )
        if not 0 <= self.crf <= 63:
            raise ValueError(f"ExportConfig.crf must be in [0, 63], got {self.crf}")
        for name in ("gop", "episodes_per_file", "chunks_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"ExportConfig.{name} must be >= 1, got {getattr(self, name)}")


def lerobot_task(ep: EpisodeData) -> str:
    """The task string a LeRobot policy is given: our policy's text, the object words
    (`task_texts`, comma-joined), or the task name when an episode has none."""
    return ", ".join(ep.task_texts) or ep.task


@dataclasses.dataclass(frozen=True)
class _Spec:
    """What every episode of one dataset must share."""

    fps: float
    nq: int
    nv: int
    na: int
    command: bool
    cameras: tuple[tuple[str, int, int], ...]  # (name, H, W)

    @classmethod
    def of(cls, ep: EpisodeData) -> _Spec:
        cams = tuple((c, *ep.images[c].shape[1:3]) for c in ep.cameras)
        return cls(
            float(ep.fps), ep.qpos.shape[1], ep.qvel.shape[1], ep.action.shape[1],
            ep.command is not None, cams,
        )  # fmt: skip

    def features(self, cfg: ExportConfig) -> dict:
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
                    "video.codec": CODEC_NAMES[cfg.vcodec],
                    "video.pix_fmt": "yuv420p",
                    "video.is_depth_map": False,
                    "video.fps": _fps_json(self.fps),
                    "video.channels": 3,
                    "has_audio": False,
                },
            }
        feats["timestamp"] = scalar("float32")
        for key in ("frame_index", "episode_index", "index", "task_index"):
            feats[key] = scalar("int64")
        return feats


def _fps_json(fps: float) -> int | float:
    return int(fps) if float(fps).is_integer() else float(fps)


def _check(ep: EpisodeData, spec: _Spec, where: str) -> None:
    got = _Spec.of(ep)
    for f in dataclasses.fields(_Spec):
        if getattr(got, f.name) != getattr(spec, f.name):
            raise ValueError(
                f"{where}: {f.name} is {getattr(got, f.name)}, the first episode's is "
                f"{getattr(spec, f.name)} (a LeRobotDataset has one layout)"
            )
    for cam, h, w in spec.cameras:
        if h % 2 or w % 2:  # yuv420p halves the chroma planes
            raise ValueError(f"{where}: camera {cam!r} is {h}x{w}; yuv420p video needs even sizes")


def _frame_table(ep: EpisodeData, ep_idx: int, start: int, task_idx: int):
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


def _episode_stats(table, ep: EpisodeData) -> dict:
    stats = {}
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        values = (col.flatten() if hasattr(col, "flatten") else col).to_numpy(zero_copy_only=False)
        stats[name] = vector_stats(np.asarray(values, np.float64).reshape(len(col), -1))
    for cam in ep.cameras:
        stats[CAMERA_PREFIX + cam] = image_stats(ep.images[cam])
    return stats


class _Writer:
    """State of one export: the open file group and everything info.json / stats need."""

    def __init__(self, root: Path, cfg: ExportConfig):
        self.root, self.cfg = root, cfg
        self.spec: _Spec | None = None
        self.tasks: dict[str, int] = {}
        self.ep_stats: list[dict] = []
        self.meta_rows: list[dict] = []
        self.splits: list[str] = []
        self.frames = 0
        self.group = -1
        self.data_writer = None
        self.videos: dict[str, object] = {}
        self.file_frames = 0

    def _paths(self, group: int) -> dict[str, int]:
        return {
            "chunk_index": group // self.cfg.chunks_size,
            "file_index": group % self.cfg.chunks_size,
        }

    def _open_group(self, group: int, table_schema) -> None:
        import imageio_ffmpeg
        import pyarrow.parquet as pq

        self._close_group()
        self.group, self.file_frames = group, 0
        idx = self._paths(group)
        path = self.root / DATA_PATH.format(**idx)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.data_writer = pq.ParquetWriter(path, table_schema, compression="snappy")
        assert self.spec is not None
        params = ["-g", str(self.cfg.gop), "-crf", str(self.cfg.crf)]
        if self.cfg.preset is not None:
            params += ["-preset", str(self.cfg.preset)]
        for cam, h, w in self.spec.cameras:
            vpath = self.root / VIDEO_PATH.format(video_key=CAMERA_PREFIX + cam, **idx)
            vpath.parent.mkdir(parents=True, exist_ok=True)
            gen = imageio_ffmpeg.write_frames(
                str(vpath), (w, h), fps=self.spec.fps, codec=self.cfg.vcodec, quality=None,
                pix_fmt_out="yuv420p", macro_block_size=2, output_params=params,
                ffmpeg_log_level="error",
            )  # fmt: skip
            gen.send(None)
            self.videos[cam] = gen

    def _close_group(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self.data_writer is not None:
            self.data_writer.close()
            self.data_writer = None
        for gen in self.videos.values():
            gen.close()  # type: ignore[attr-defined]
        self.videos = {}
        rows = [r for r in self.meta_rows if r["_group"] == self.group]
        if rows:
            path = self.root / EPISODES_PATH.format(**self._paths(self.group))
            path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(pa.Table.from_pylist([_meta_row(r) for r in rows]), path)

    def add(self, ep: EpisodeData, where: str) -> None:
        if self.spec is None:
            self.spec = _Spec.of(ep)
        _check(ep, self.spec, where)
        ep_idx = len(self.meta_rows)
        task = lerobot_task(ep)
        task_idx = self.tasks.setdefault(task, len(self.tasks))
        table = _frame_table(ep, ep_idx, self.frames, task_idx)
        group = ep_idx // self.cfg.episodes_per_file
        if group != self.group:
            self._open_group(group, table.schema)
        self.data_writer.write_table(table)  # type: ignore[union-attr]
        for cam, gen in self.videos.items():
            for frame in ep.images[cam]:
                gen.send(np.ascontiguousarray(frame))  # type: ignore[attr-defined]
        stats = _episode_stats(table, ep)
        self.ep_stats.append(stats)
        idx = self._paths(group)
        row = {
            "_group": group,
            "episode_index": ep_idx,
            "tasks": [task],
            "length": ep.length,
            "data/chunk_index": idx["chunk_index"],
            "data/file_index": idx["file_index"],
            "dataset_from_index": self.frames,
            "dataset_to_index": self.frames + ep.length,
        }
        for cam in self.videos:
            key = f"videos/{CAMERA_PREFIX + cam}/"
            row[key + "chunk_index"], row[key + "file_index"] = (
                idx["chunk_index"],
                idx["file_index"],
            )
            row[key + "from_timestamp"] = self.file_frames / ep.fps
            row[key + "to_timestamp"] = (self.file_frames + ep.length) / ep.fps
        row["meta/episodes/chunk_index"], row["meta/episodes/file_index"] = idx.values()
        for feat, st in stats.items():
            for name, value in st.items():
                row[f"stats/{feat}/{name}"] = np.asarray(value).tolist()
        row.update({OURS + "task": ep.task, OURS + "task_texts": list(ep.task_texts)})
        row.update({OURS + "split": ep.split, OURS + "seed": int(ep.seed)})
        row[OURS + "success"] = bool(ep.success)
        self.meta_rows.append(row)
        self.splits.append(ep.split)
        self.frames += ep.length
        self.file_frames += ep.length

    def finish(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self.spec is None:
            raise ValueError("no episodes to export")
        self._close_group()
        meta = self.root / "meta"
        names = list(self.tasks)
        pq.write_table(_tasks_table(names, pa), meta / "tasks.parquet")
        (meta / "stats.json").write_text(
            json.dumps(to_json(aggregate_stats(self.ep_stats)), indent=2)
        )
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": self.cfg.robot_type,
            "total_episodes": len(self.meta_rows),
            "total_frames": self.frames,
            "total_tasks": len(names),
            "chunks_size": self.cfg.chunks_size,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200,
            "fps": _fps_json(self.spec.fps),
            "splits": split_ranges(self.splits),
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if self.spec.cameras else None,
            "features": self.spec.features(self.cfg),
        }
        (meta / "info.json").write_text(json.dumps(info, indent=4, ensure_ascii=False))

    def abort(self) -> None:
        for gen in self.videos.values():
            try:
                gen.close()  # type: ignore[attr-defined]
            except Exception:  # noqa: BLE001 - the export failed already; its error is raised
                pass
        if self.data_writer is not None:
            self.data_writer.close()


def _meta_row(row: dict) -> dict:
    return {k: v for k, v in row.items() if k != "_group"}


def _tasks_table(names: list[str], pa):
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


def write_lerobot_v30(
    episodes: Iterable[tuple[str, EpisodeData]],
    out: str | os.PathLike,
    cfg: ExportConfig | None = None,
) -> Path:
    """Write episodes as a LeRobotDataset v3.0 folder.

    Args:
      episodes: (where, episode) pairs; `where` names the episode in errors (its file).
      out: the dataset folder to create (must not exist unless `cfg.overwrite`).
      cfg: codec and file grouping.

    Returns:
      `out`.

    Raises:
      ValueError: episodes of different layouts (naming the episode), odd image sizes, none.
      FileExistsError: `out` exists (and is not a LeRobotDataset to overwrite).
    """
    cfg = cfg or ExportConfig()
    out = Path(out)
    if out.exists():
        if not (cfg.overwrite and (out / "meta" / "info.json").is_file()):
            raise FileExistsError(
                f"{out} exists" + ("" if cfg.overwrite else " (overwrite=True replaces a dataset)")
            )
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    writer = _Writer(tmp, cfg)
    try:
        for where, ep in episodes:
            writer.add(ep, where)
        writer.finish()
    except BaseException:
        writer.abort()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)
    return out


def export_folder(
    data_dir: str | os.PathLike, out: str | os.PathLike, cfg: ExportConfig | None = None
) -> Path:
    """Write a folder of our `episode_<i>.hdf5` demonstrations as a LeRobotDataset v3.0.

    Episodes are read one at a time, in index order; episode i of the export is the i-th file.
    """
    from skills.data.dataset import episode_paths
    from skills.data.episodes import read_episode

    paths = episode_paths(data_dir)
    return write_lerobot_v30(((str(p), read_episode(p)) for p in paths), out, cfg)
