"""LeRobotDataset interop: read v2.0 / v2.1 / v3.0 into `EpisodeData`, write ours as v3.0.

- `read_lerobot(root)` / `iter_lerobot(root)`: any supported version (`codebase_version` in
  meta/info.json); `read_lerobot_v21`, `read_lerobot_v30` / `iter_lerobot_v30` per version.
- `write_lerobot_v30(episodes, out)`, `export_folder(data_dir, out)`: ours -> v3.0.
- CLI: `python -m skills.data.lerobot export DATA_DIR OUT` and `... import SRC OUT`.

Mapping of our `EpisodeData` (skills/data/episodes.py) onto a v3.0 dataset:

| ours                      | LeRobot v3.0                                                         |
| ------------------------- | -------------------------------------------------------------------- |
| qpos (T, nq)              | `observation.state` float32 [nq] (names qpos_i)                      |
| qvel (T, nv), nv > 0      | `observation.velocity` float32 [nv]                                  |
| action (T, A)             | `action` float32 [A] (names vx ... gripper when A is the WBC command)|
| command (T, 11), optional | `command` float32 [11] (LeRobot policies ignore it)                  |
| end (T,)                  | `end` bool; also `next.done` (last frame) and `next.success`         |
| images[cam] (T, H, W, 3)  | `observation.images.<cam>` video, one mp4 per camera per file group, |
|                           | yuv420p (AV1 by default, crf 30, keyframe every 2 frames)            |
| task_texts / task         | the LeRobot task string: texts comma-joined (a text contained in     |
|                           | another left out), else the task name; meta/tasks.parquet + per-frame|
|                           | task_index                                                           |
| fps                       | info.json `fps`; timestamps = frame_index / fps                      |
| split                     | info.json `splits` ranges (when contiguous)                          |
| task, task_texts, split,  | episodes metadata columns `wildlma/task`, `wildlma/task_texts`,      |
| seed, success             | `wildlma/split`, `wildlma/seed`, `wildlma/success` (exact round trip)|

meta/stats.json and the episodes' `stats/<feature>/<stat>` columns hold LeRobot's statistics
(min, max, mean, std, count, q01 ... q99; images per channel in [0, 1]).

Reading a dataset that is not ours: the episode's tasks become `task_texts` and `task`, the end
labels are the last `end_frames` frames, `command` is None (a LeRobot action is not known to be a
WBC command), seed is -1, success is the last `next.success` (True if absent).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path

from skills.data.episodes import EpisodeData, EpisodeFormatError
from skills.data.lerobot.common import decode_video
from skills.data.lerobot.v2 import read_lerobot_v21
from skills.data.lerobot.v3_read import iter_lerobot_v30, read_lerobot_v30
from skills.data.lerobot.v3_write import ExportConfig, export_folder, write_lerobot_v30

__all__ = [
    "ExportConfig",
    "codebase_version",
    "decode_video",
    "export_folder",
    "iter_lerobot",
    "iter_lerobot_v30",
    "read_lerobot",
    "read_lerobot_v21",
    "read_lerobot_v30",
    "write_lerobot_v30",
]


def codebase_version(root: str | os.PathLike) -> str:
    """`codebase_version` of meta/info.json ("v2.1", "v3.0", ...)."""
    path = Path(root) / "meta" / "info.json"
    if not path.is_file():
        raise EpisodeFormatError(f"{path}: missing; {root} is not a LeRobotDataset")
    try:
        return str(json.loads(path.read_text()).get("codebase_version", ""))
    except json.JSONDecodeError as e:
        raise EpisodeFormatError(f"{path}: not valid JSON ({e})") from e


def iter_lerobot(root: str | os.PathLike, **kwargs) -> Iterator[EpisodeData]:
    """Episodes of a LeRobotDataset of any supported version (the readers' keyword arguments)."""
    version = codebase_version(root)
    if version.startswith("v3."):
        yield from iter_lerobot_v30(root, **kwargs)
    elif version.startswith("v2."):
        yield from read_lerobot_v21(root, **kwargs)
    else:
        raise EpisodeFormatError(
            f"{Path(root) / 'meta' / 'info.json'}: codebase_version {version!r} is not supported "
            "(v2.0, v2.1, v3.0)"
        )


def read_lerobot(root: str | os.PathLike, **kwargs) -> list[EpisodeData]:
    """Every episode of a LeRobotDataset of any supported version."""
    return list(iter_lerobot(root, **kwargs))
