"""Demonstration episode: `EpisodeData` and its on-disk format (one ACT-layout hdf5 per demo).

One `episode_{i}.hdf5` per demonstration, in ACT's layout plus the WBC command and the end signal:

```
/observations/qpos            (T, nq)        float32  robot joint positions (the policy's proprio)
/observations/qvel            (T, nv)        float32  joint velocities (nv may be 0)
/observations/images/<cam>    (T, H, W, 3)   uint8    RGB, one dataset per camera (head, wrist)
/action                       (T, A)         float32  what the operator sent: the WBC command
                                                      vector (`wbc.command`, A = COMMAND_SIZE = 11)
/command                      (T, 11)        float32  the WBC command (optional: datasets whose
                                                      action is not a WBC command omit it)
/end                          (T,)           uint8    1 on the last `END_FRAMES` frames
/task_texts                   (N,)           str      the planner's object words for the skill
                                                      (`skills.data.texts`; rewrite old ones with
                                                      `python -m skills.data.relabel DIR`)
attrs: task (str), split (str), seed (int), success (bool), fps (float), format_version (int)
```

Episodes are written atomically (temp file in the same folder, fsync, `os.replace`), so a crash
leaves either no file or the previous one, never a half-written episode. Reading checks every
dataset's presence and shape and names the file and dataset when something is wrong.

h5py is imported where files are read or written, so code that only needs `NormStats` or the
chunking helpers (the deployed policy, benchmarks) runs without it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from wbc.command import COMMAND_SIZE

FORMAT_VERSION = 1
END_FRAMES = 10
"""Frames at the end of each demo labelled 'end' (the paper's n = 10)."""
CAMERAS = ("head", "wrist")


class EpisodeFormatError(ValueError):
    """An episode file is missing, unreadable, or has a missing / ill-shaped dataset."""


def end_labels(length: int, n: int = END_FRAMES) -> np.ndarray:
    """End-signal labels of one demo: 1 on the last `n` frames (all frames if shorter).

    Args:
      length: T, frames in the demo.
      n: frames to mark.

    Returns:
      (T,) uint8.
    """
    if length < 0 or n < 0:
        raise ValueError(f"end_labels needs length >= 0 and n >= 0, got length={length}, n={n}")
    end = np.zeros(length, np.uint8)
    end[max(length - n, 0) :] = 1
    return end


@dataclasses.dataclass(frozen=True, eq=False)
class EpisodeData:
    """One demonstration, all arrays on the leading time axis T.

    Attributes:
      qpos: (T, nq) float32 joint positions.
      qvel: (T, nv) float32 joint velocities (nv may be 0).
      images: camera name -> (T, H, W, 3) uint8 RGB. May be empty when read with `images=False`.
      action: (T, A) float32 action the operator sent (the WBC command vector for our robot).
      task_texts: the skill's text arguments for the image-text cross-attention: the planner's
        object words ("red cube"), one source with deploy (`skills.data.texts`).
      command: (T, 11) float32 WBC command, or None for datasets whose action is something else.
      end: (T,) uint8 end labels; None fills `end_labels(T)`.
      task: task name.
      split: "train", "val", ...
      seed: scene seed of the demo (-1 when unknown).
      success: whether the operator completed the task.
      fps: frame rate of the recording [Hz]: one action per frame, so the policy trained on it
        acts at this rate (`skills.data.dataset.recording_fps`).
    """

    qpos: np.ndarray
    qvel: np.ndarray
    images: Mapping[str, np.ndarray]
    action: np.ndarray
    task_texts: tuple[str, ...] = ()
    command: np.ndarray | None = None
    end: np.ndarray | None = None
    task: str = ""
    split: str = "train"
    seed: int = -1
    success: bool = True
    fps: float = 50.0

    def __post_init__(self):
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        set_("qpos", np.asarray(self.qpos, np.float32))
        set_("qvel", np.asarray(self.qvel, np.float32))
        set_("action", np.asarray(self.action, np.float32))
        set_("images", {k: np.asarray(v) for k, v in self.images.items()})
        set_("task_texts", tuple(str(t) for t in self.task_texts))
        if self.qpos.ndim != 2:
            raise ValueError(f"EpisodeData.qpos must be (T, nq), got shape {self.qpos.shape}")
        t = self.qpos.shape[0]
        if self.end is None:
            set_("end", end_labels(t))
        set_("end", np.asarray(self.end, np.uint8))
        if self.command is not None:
            set_("command", np.asarray(self.command, np.float32))
        checks = {
            "qvel": (self.qvel, 2),
            "action": (self.action, 2),
            "end": (self.end, 1),
        }
        if self.command is not None:
            checks["command"] = (self.command, 2)
        for name, (arr, ndim) in checks.items():
            if arr.ndim != ndim or arr.shape[0] != t:
                raise ValueError(
                    f"EpisodeData.{name} must have {ndim} dims and T={t} frames (from qpos), "
                    f"got shape {arr.shape}"
                )
        if self.command is not None and self.command.shape[1] != COMMAND_SIZE:
            raise ValueError(
                f"EpisodeData.command must be (T, {COMMAND_SIZE}) (wbc.command layout), "
                f"got {self.command.shape}"
            )
        for cam, img in self.images.items():
            if img.dtype != np.uint8 or img.ndim != 4 or img.shape[0] != t or img.shape[-1] != 3:
                raise ValueError(
                    f"EpisodeData.images[{cam!r}] must be (T={t}, H, W, 3) uint8, "
                    f"got {img.shape} {img.dtype}"
                )
        if not np.all(np.isfinite(self.qpos)) or not np.all(np.isfinite(self.action)):
            raise ValueError("EpisodeData.qpos / action contain NaN or inf")

    @property
    def length(self) -> int:
        """T, frames in the episode."""
        return int(self.qpos.shape[0])

    @property
    def cameras(self) -> tuple[str, ...]:
        return tuple(self.images)


def write_episode(path: str | os.PathLike, ep: EpisodeData, *, compression: str | None = "gzip"):
    """Write one episode atomically.

    The file is written to a hidden temp file in the same folder, flushed to disk, then renamed
    over `path`, so readers (and a crash at any point) see either the old file or the new one.

    Args:
      path: destination, conventionally `<dir>/episode_{i}.hdf5`.
      ep: the episode.
      compression: h5py compression for the image datasets ("gzip", "lzf" or None).
    """
    import h5py

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        with h5py.File(tmp, "w") as f:
            obs = f.create_group("observations")
            obs.create_dataset("qpos", data=ep.qpos)
            obs.create_dataset("qvel", data=ep.qvel)
            imgs = obs.create_group("images")
            for cam, img in ep.images.items():
                imgs.create_dataset(
                    cam, data=img, chunks=(1, *img.shape[1:]), compression=compression
                )
            f.create_dataset("action", data=ep.action)
            if ep.command is not None:
                f.create_dataset("command", data=ep.command)
            f.create_dataset("end", data=ep.end)
            f.create_dataset(
                "task_texts",
                data=np.array(ep.task_texts, dtype=object),
                dtype=h5py.string_dtype(),
                shape=(len(ep.task_texts),),
            )
            f.attrs.update(
                task=ep.task,
                split=ep.split,
                seed=int(ep.seed),
                success=bool(ep.success),
                fps=float(ep.fps),
                format_version=FORMAT_VERSION,
            )
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    with contextlib.suppress(OSError):  # directory fsync makes the rename durable (POSIX only)
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def _dataset(f, name: str, path: Path, ndim: int, length: int | None) -> np.ndarray:
    if name not in f:
        raise EpisodeFormatError(f"{path}: missing dataset '/{name}'")
    obj = f[name]
    if not hasattr(obj, "dtype"):
        raise EpisodeFormatError(f"{path}: '/{name}' is a group, expected a dataset")
    if obj.ndim != ndim or (length is not None and obj.shape[0] != length):
        want = f"{ndim} dims" + (f" with T={length} frames" if length is not None else "")
        raise EpisodeFormatError(f"{path}: '/{name}' has shape {obj.shape}, expected {want}")
    try:
        return obj[()]
    except (OSError, RuntimeError) as e:
        raise EpisodeFormatError(
            f"{path}: cannot read '/{name}' (truncated or corrupt?): {e}"
        ) from e


def read_episode(path: str | os.PathLike, *, images: bool = True) -> EpisodeData:
    """Read and validate one episode.

    Args:
      path: an `episode_{i}.hdf5` file.
      images: False skips the image datasets (their shapes are still checked).

    Returns:
      The episode.

    Raises:
      EpisodeFormatError: naming the file and the missing / ill-shaped dataset, or saying that the
        file is not readable HDF5 (truncated, corrupt).
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise EpisodeFormatError(f"{path}: no such episode file")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise EpisodeFormatError(
            f"{path}: cannot open as HDF5, the file is truncated or corrupt ({e})"
        ) from e
    with f:
        qpos = _dataset(f, "observations/qpos", path, 2, None)
        t = qpos.shape[0]
        qvel = _dataset(f, "observations/qvel", path, 2, t)
        action = _dataset(f, "action", path, 2, t)
        end = _dataset(f, "end", path, 1, t)
        command = _dataset(f, "command", path, 2, t) if "command" in f else None
        if command is not None and command.shape[1] != COMMAND_SIZE:
            raise EpisodeFormatError(
                f"{path}: '/command' has shape {command.shape}, expected (T, {COMMAND_SIZE})"
            )
        if "observations/images" not in f or not len(f["observations/images"]):
            raise EpisodeFormatError(f"{path}: missing group '/observations/images' (no cameras)")
        imgs = {}
        for cam in f["observations/images"]:
            name = f"observations/images/{cam}"
            ds = f[name]
            if ds.ndim != 4 or ds.shape[0] != t or ds.shape[-1] != 3 or ds.dtype != np.uint8:
                raise EpisodeFormatError(
                    f"{path}: '/{name}' has shape {ds.shape} {ds.dtype}, "
                    f"expected (T={t}, H, W, 3) uint8"
                )
            if images:
                imgs[cam] = _dataset(f, name, path, 4, t)
        if "task_texts" not in f:
            raise EpisodeFormatError(f"{path}: missing dataset '/task_texts'")
        try:
            texts = tuple(f["task_texts"].asstr()[()].tolist())
        except (OSError, RuntimeError, TypeError) as e:
            raise EpisodeFormatError(f"{path}: cannot read '/task_texts' as strings: {e}") from e
        attrs = dict(f.attrs)
    try:
        return EpisodeData(
            qpos=qpos,
            qvel=qvel,
            images=imgs,
            action=action,
            task_texts=texts,
            command=command,
            end=end,
            task=str(attrs.get("task", "")),
            split=str(attrs.get("split", "train")),
            seed=int(attrs.get("seed", -1)),
            success=bool(attrs.get("success", True)),
            fps=float(attrs.get("fps", 50.0)),
        )
    except ValueError as e:
        raise EpisodeFormatError(f"{path}: {e}") from e
