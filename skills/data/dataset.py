"""Dataset: the episodes of one folder, read together, and a cheap fingerprint of their files."""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path

from skills.data.episodes import EpisodeData, EpisodeFormatError, read_episode

_EPISODE_RE = re.compile(r"^episode_(\d+)\.hdf5$")


def episode_paths(data_dir: str | os.PathLike) -> list[Path]:
    """`episode_{i}.hdf5` files of a folder, sorted by i (temp files of writers are ignored)."""
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise FileNotFoundError(f"dataset folder {data_dir} does not exist")
    found = [(int(m.group(1)), p) for p in data_dir.iterdir() if (m := _EPISODE_RE.match(p.name))]
    if not found:
        raise FileNotFoundError(f"no episode_<i>.hdf5 files in {data_dir}")
    return [p for _, p in sorted(found)]


@dataclasses.dataclass(frozen=True, eq=False)
class Dataset:
    """Episodes of one folder.

    Attributes:
      episodes: the readable episodes, in index order.
      paths: their files.
      skipped: (path, reason) of corrupt episodes left out (only with `skip_corrupt=True`).
    """

    episodes: tuple[EpisodeData, ...]
    paths: tuple[Path, ...]
    skipped: tuple[tuple[Path, str], ...] = ()

    def __len__(self) -> int:
        return len(self.episodes)

    @property
    def cameras(self) -> tuple[str, ...]:
        return self.episodes[0].cameras

    @property
    def fps(self) -> float:
        """The one frame rate of every episode (`recording_fps`)."""
        return recording_fps(self.episodes, self.paths)


def load_dataset(
    data_dir: str | os.PathLike, *, skip_corrupt: bool = False, images: bool = True
) -> Dataset:
    """Read every episode of a folder.

    Args:
      data_dir: folder of `episode_{i}.hdf5`.
      skip_corrupt: leave unreadable episodes out (each reported by a warning naming its path)
        instead of failing.
      images: False skips the image arrays (see `read_episode`).

    Returns:
      The dataset.

    Raises:
      EpisodeFormatError: listing every corrupt episode, unless `skip_corrupt`.
      FileNotFoundError: when the folder or its episodes are missing.
    """
    episodes, paths, bad = [], [], []
    for p in episode_paths(data_dir):
        try:
            episodes.append(read_episode(p, images=images))
            paths.append(p)
        except EpisodeFormatError as e:
            bad.append((p, str(e)))
    if bad and not skip_corrupt:
        lines = "\n  ".join(reason for _, reason in bad)
        raise EpisodeFormatError(
            f"{len(bad)} corrupt episode(s) in {data_dir} (pass skip_corrupt=True to leave them "
            f"out):\n  {lines}"
        )
    for _, reason in bad:
        warnings.warn(f"skipping corrupt episode: {reason}", stacklevel=2)
    if not episodes:
        raise EpisodeFormatError(f"no readable episodes in {data_dir}")
    return Dataset(tuple(episodes), tuple(paths), tuple(bad))


def recording_fps(
    episodes: Sequence[EpisodeData], paths: Sequence[str | os.PathLike] | None = None
) -> float:
    """The frame rate [Hz] all `episodes` were recorded at: one action per frame, so the policy
    trained on them acts at this rate.

    Raises:
      ValueError: no episodes, or episodes of different rates (naming a file of each rate).
    """
    if not episodes:
        raise ValueError("recording_fps: no episodes")
    names = (
        [str(p) for p in paths]
        if paths is not None
        else [f"episode {i}" for i in range(len(episodes))]
    )
    by_rate: dict[float, str] = {}
    for name, e in zip(names, episodes, strict=True):
        by_rate.setdefault(float(e.fps), name)
    if len(by_rate) > 1:
        seen = ", ".join(f"{fps:g} Hz ({name})" for fps, name in sorted(by_rate.items()))
        raise ValueError(
            f"episodes are recorded at different rates: {seen}; one policy acts at one rate"
        )
    return next(iter(by_rate))


def dataset_fingerprint(paths: Iterable[str | os.PathLike]) -> str:
    """Cheap identity of a set of episode files: sha256 over (name, size, mtime_ns).

    Used as part of the feature-cache key. Any rewrite of an episode (`write_episode` always
    creates a new file) changes it; copying without preserving mtimes only costs a cache miss.
    """
    h = hashlib.sha256()
    for p in sorted(Path(p) for p in paths):
        st = p.stat()
        h.update(f"{p.name}:{st.st_size}:{st.st_mtime_ns};".encode())
    return h.hexdigest()[:16]
