"""LeRobotDataset v3.0 reader: many episodes per parquet / mp4 file -> `EpisodeData`.

Layout read (paths from `meta/info.json`'s `data_path` / `video_path` templates):

```
meta/info.json                       codebase_version "v3.0", fps, features, splits, path templates
meta/tasks.parquet                   task strings (the pandas index, or a "task" column) + task_index
meta/episodes/chunk-000/file-000.parquet
    one row per episode: episode_index, tasks (list of str), length,
    data/chunk_index, data/file_index, dataset_from_index, dataset_to_index,
    videos/<key>/chunk_index, videos/<key>/file_index, videos/<key>/from_timestamp,
    videos/<key>/to_timestamp, stats/... (ignored), wildlma/... (our exports only)
data/chunk-000/file-000.parquet      frames of many episodes (episode_index, frame_index, features)
videos/<key>/chunk-000/file-000.mp4  episodes one after another; one episode's frames start at
                                     its videos/<key>/from_timestamp
```
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from skills.data.episodes import END_FRAMES, EpisodeData, EpisodeFormatError
from skills.data.lerobot.common import (
    ACTION_KEY,
    OURS,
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
from skills.data.lerobot.v2 import parse_splits, split_of


def _read_parquets(folder: Path) -> list[dict]:
    """Rows of every `chunk-*/file-*.parquet` under `folder`, in path order (stats/ left out)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    paths = sorted(folder.glob("*/*.parquet"))
    if not paths:
        raise EpisodeFormatError(f"{folder}: no chunk-*/file-*.parquet (LeRobotDataset v3.0)")
    rows = []
    for p in paths:
        try:
            table = pq.read_table(p)
        except (OSError, pa.ArrowInvalid) as e:
            raise EpisodeFormatError(f"{p}: cannot read parquet ({e})") from e
        table = table.select([c for c in table.column_names if not c.startswith("stats/")])
        rows.extend(dict(r, _path=p) for r in table.to_pylist())
    return rows


def read_tasks(path: Path) -> dict[int, str]:
    """`meta/tasks.parquet` as task_index -> task string.

    LeRobot writes a pandas frame indexed by the task string (stored as the column its pandas
    metadata names, "__index_level_0__" or "task"); a plain "task" column is read too.
    """
    import json

    import pyarrow.parquet as pq

    if not path.is_file():
        raise EpisodeFormatError(f"{path}: missing (LeRobotDataset v3.0 task strings)")
    table = pq.read_table(path)
    if "task_index" not in table.column_names:
        raise EpisodeFormatError(f"{path}: no column 'task_index' ({table.column_names})")
    key = "task" if "task" in table.column_names else None
    meta = (table.schema.metadata or {}).get(b"pandas")
    if key is None and meta:
        names = [c for c in json.loads(meta).get("index_columns", []) if isinstance(c, str)]
        key = next((c for c in names if c in table.column_names), None)
    if key is None:
        raise EpisodeFormatError(
            f"{path}: no task strings (neither a 'task' column nor a pandas string index)"
        )
    idx = table.column("task_index").to_pylist()
    return {int(i): str(t) for i, t in zip(idx, table.column(key).to_pylist(), strict=True)}


class _FileCache:
    """The last data parquet read: episodes of one file are usually read one after another."""

    def __init__(self):
        self.path: Path | None = None
        self.table = None

    def get(self, path: Path):
        import pyarrow as pa
        import pyarrow.parquet as pq

        if path != self.path:
            if not path.is_file():
                raise EpisodeFormatError(f"{path}: missing data parquet")
            try:
                self.table = pq.read_table(path)
            except (OSError, pa.ArrowInvalid) as e:
                raise EpisodeFormatError(f"{path}: cannot read parquet ({e})") from e
            if "episode_index" not in self.table.column_names:
                raise EpisodeFormatError(f"{path}: no column 'episode_index'")
            self.path = path
        return self.table


def _field(ep: dict, name: str):
    """A column of one episodes-metadata row, or an error naming the file and episode."""
    if ep.get(name) is None:
        raise EpisodeFormatError(f"{ep['_path']}: episode {ep['episode_index']} has no {name!r}")
    return ep[name]


def _episode_rows(table, idx: int, path: Path):
    import pyarrow.compute as pc

    rows = table.filter(pc.equal(table.column("episode_index"), idx))
    if rows.num_rows == 0:
        raise EpisodeFormatError(f"{path}: no rows of episode {idx}")
    return sort_frames(rows)


def iter_lerobot_v30(
    root: str | os.PathLike,
    *,
    cameras: Mapping[str, str] | None = None,
    state_key: str = STATE_KEY,
    velocity_key: str = VELOCITY_KEY,
    action_key: str = ACTION_KEY,
    episodes: Sequence[int] | None = None,
    end_frames: int = END_FRAMES,
) -> Iterator[EpisodeData]:
    """The episodes of a LeRobotDataset v3.0 folder as `EpisodeData`, one at a time.

    Video features are decoded from their episode's span of the shared mp4, image features
    from the bytes in the data parquet. Our own exports carry task name, object texts, split,
    seed, success, end labels and the WBC command, so they read back unchanged; for other
    datasets the episode's tasks become `task_texts` (and `task`), the split comes from
    info.json's ranges, success from the last `next.success` (True if absent), the end labels
    are the last `end_frames` frames and `command` is None.

    Args:
      root: dataset folder.
      cameras: LeRobot feature key -> our camera name; None maps every
        "observation.images.<name>" (or "observation.image") feature to "<name>" (or "head").
      state_key: the qpos feature.
      velocity_key: the qvel feature, if present (otherwise qvel is (T, 0)).
      action_key: the action feature.
      episodes: episode indices to read (default all, in index order).
      end_frames: n of the end labels of datasets that have none.

    Yields:
      One `EpisodeData` per episode.
    """
    root = Path(root)
    info_path = root / "meta" / "info.json"
    info = read_info(root, ("v3.",))
    check_features(info, (state_key, action_key), info_path)
    cameras = camera_features(info, cameras, info_path)
    features = info["features"]
    for k in ("data_path", "fps"):
        if k not in info:
            raise EpisodeFormatError(f"{info_path}: missing {k!r}")
    if any(features[k]["dtype"] == "video" for k in cameras) and not info.get("video_path"):
        raise EpisodeFormatError(f"{info_path}: video features but no 'video_path'")
    fps = float(info["fps"])
    splits = parse_splits(info)
    tasks = read_tasks(root / "meta" / "tasks.parquet")
    meta = {int(r["episode_index"]): r for r in _read_parquets(root / "meta" / "episodes")}
    cache = _FileCache()

    for idx in sorted(meta) if episodes is None else episodes:
        if idx not in meta:
            raise EpisodeFormatError(f"{root / 'meta' / 'episodes'}: no episode {idx}")
        ep = meta[idx]
        data_path = root / info["data_path"].format(
            chunk_index=int(_field(ep, "data/chunk_index")),
            file_index=int(_field(ep, "data/file_index")),
        )
        table = _episode_rows(cache.get(data_path), idx, data_path)
        images = {}
        for key, cam in cameras.items():
            if features[key]["dtype"] == "image":
                images[cam] = decode_image_column(table, key, data_path)
                continue
            vpath = root / info["video_path"].format(
                video_key=key,
                chunk_index=int(_field(ep, f"videos/{key}/chunk_index")),
                file_index=int(_field(ep, f"videos/{key}/file_index")),
            )
            start = float(_field(ep, f"videos/{key}/from_timestamp"))
            images[cam] = decode_video(vpath, start_s=start, num_frames=table.num_rows, fps=fps)
        ep_tasks = list(ep.get("tasks") or [])
        if not ep_tasks and "task_index" in table.column_names:
            ti = int(table.column("task_index")[0].as_py())
            if ti not in tasks:
                raise EpisodeFormatError(f"{data_path}: task_index {ti} not in meta/tasks.parquet")
            ep_tasks = [tasks[ti]]
        texts = ep.get(OURS + "task_texts")
        success = ep.get(OURS + "success")
        if success is None:
            success = True
            if "next.success" in table.column_names:
                success = bool(np.asarray(table.column("next.success").to_numpy())[-1])
        attrs = dict(
            split=ep.get(OURS + "split") or split_of(splits, idx),
            seed=int(ep[OURS + "seed"]) if ep.get(OURS + "seed") is not None else -1,
            success=bool(success),
        )
        if ep.get(OURS + "task") is not None:
            attrs["task"] = str(ep[OURS + "task"])
        yield episode_from_table(
            table,
            images,
            path=data_path,
            state_key=state_key,
            velocity_key=velocity_key,
            action_key=action_key,
            tasks=tuple(texts) if texts is not None else tuple(ep_tasks),
            end_frames=end_frames,
            fps=fps,
            **attrs,
        )


def read_lerobot_v30(root: str | os.PathLike, **kwargs) -> list[EpisodeData]:
    """Every episode of a LeRobotDataset v3.0 folder (`iter_lerobot_v30`'s arguments)."""
    return list(iter_lerobot_v30(root, **kwargs))
