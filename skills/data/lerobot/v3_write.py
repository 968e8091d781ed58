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
from skills.data.lerobot.common import CAMERA_PREFIX
from skills.data.lerobot.stats import aggregate_stats, to_json
from skills.data.lerobot.v3_layout import (
    CODEBASE_VERSION,
    CODEC_NAMES,
    DATA_PATH,
    EPISODES_PATH,
    VIDEO_PATH,
    Spec,
    check_layout,
    episode_row,
    episode_stats,
    fps_json,
    frame_table,
    lerobot_task,
    split_ranges,
    tasks_table,
)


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


class _Writer:
    """State of one export: the open file group and everything info.json / stats need."""

    def __init__(self, root: Path, cfg: ExportConfig):
        self.root, self.cfg = root, cfg
        self.spec: Spec | None = None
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
            self.spec = Spec.of(ep)
        check_layout(ep, self.spec, where)
        ep_idx = len(self.meta_rows)
        task = lerobot_task(ep)
        task_idx = self.tasks.setdefault(task, len(self.tasks))
        table = frame_table(ep, ep_idx, self.frames, task_idx)
        group = ep_idx // self.cfg.episodes_per_file
        if group != self.group:
            self._open_group(group, table.schema)
        self.data_writer.write_table(table)  # type: ignore[union-attr]
        for cam, gen in self.videos.items():
            for frame in ep.images[cam]:
                gen.send(np.ascontiguousarray(frame))  # type: ignore[attr-defined]
        stats = episode_stats(table, ep)
        self.ep_stats.append(stats)
        row = episode_row(
            ep, ep_idx, task, self._paths(group), self.frames, self.file_frames, stats,
            [CAMERA_PREFIX + c for c in self.videos],
        )  # fmt: skip
        row["_group"] = group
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
        pq.write_table(tasks_table(names, pa), meta / "tasks.parquet")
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
            "fps": fps_json(self.spec.fps),
            "splits": split_ranges(self.splits),
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if self.spec.cameras else None,
            "features": self.spec.features(self.cfg.vcodec),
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
