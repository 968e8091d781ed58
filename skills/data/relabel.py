"""Relabel episodes: rewrite the stored task texts of recorded episodes from (task, split, seed).

    python -m skills.data.relabel data/demos/tabletop_grasp_id [more folders or files] [--dry-run]

Demonstrations recorded before the texts became the planner's object words (`skills.data.texts`)
store (instruction, label, ...). Each episode's attributes name its scene, split and seed, so
the right texts are recomputed from the scene (`envs.scenes` `task_texts`) and written in place
of `/task_texts`, atomically: the file is copied to a hidden temp file in the same folder, the
copy is edited, flushed to disk and renamed over the original, so a crash (or a reader at any
moment) sees the old file or the new one, never a half-written one. Episodes whose texts are
already right are not touched (their feature cache stays valid); episodes of unknown scenes or
without a seed are reported and left alone. Prints one line per file and a JSON summary; exits 1
when any file could not be relabelled.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from skills.data.dataset import episode_paths
from skills.data.episodes import EpisodeFormatError
from skills.data.texts import task_texts


@dataclasses.dataclass(frozen=True)
class Relabel:
    """What happened to one file: status "relabelled" | "unchanged" | "skipped" | "dry-run"."""

    path: Path
    status: str
    old: tuple[str, ...] = ()
    new: tuple[str, ...] = ()
    reason: str = ""


def _read_key(path: Path) -> tuple[str, str, int, tuple[str, ...]]:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            attrs = dict(f.attrs)
            old = tuple(f["task_texts"].asstr()[()].tolist()) if "task_texts" in f else ()
    except OSError as e:
        raise EpisodeFormatError(f"{path}: cannot open as HDF5 ({e})") from e
    for name in ("task", "split", "seed"):
        if name not in attrs:
            raise EpisodeFormatError(f"{path}: no '{name}' attribute to recompute the texts from")
    seed = int(attrs["seed"])
    if seed < 0:
        raise EpisodeFormatError(f"{path}: seed {seed} is unknown (-1): texts cannot be recomputed")
    return str(attrs["task"]), str(attrs["split"]), seed, old


def write_texts(path: str | os.PathLike, texts: Sequence[str]) -> None:
    """Replace `/task_texts` of an episode file atomically (temp copy, edit, fsync, rename)."""
    import h5py

    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        shutil.copyfile(path, tmp)
        with h5py.File(tmp, "r+") as f:
            if "task_texts" in f:
                del f["task_texts"]
            f.create_dataset(
                "task_texts",
                data=np.array(list(texts), dtype=object),
                dtype=h5py.string_dtype(),
                shape=(len(texts),),
            )
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        shutil.copymode(path, tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def relabel_file(path: str | os.PathLike, *, dry_run: bool = False) -> Relabel:
    """Recompute one episode's texts from its (task, split, seed) and write them if they differ."""
    path = Path(path)
    try:
        task, split, seed, old = _read_key(path)
        new = task_texts(task, seed, split)
    except (EpisodeFormatError, ValueError) as e:
        return Relabel(path, "skipped", reason=str(e))
    if old == new:
        return Relabel(path, "unchanged", old, new)
    if dry_run:
        return Relabel(path, "dry-run", old, new)
    write_texts(path, new)
    return Relabel(path, "relabelled", old, new)


def relabel(targets: Iterable[str | os.PathLike], *, dry_run: bool = False) -> list[Relabel]:
    """`relabel_file` over episode files and folders of `episode_<i>.hdf5` (in index order)."""
    out = []
    for t in targets:
        t = Path(t)
        paths = episode_paths(t) if t.is_dir() else [t]
        out += [relabel_file(p, dry_run=dry_run) for p in paths]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("targets", nargs="+", help="episode folders or files")
    parser.add_argument("--dry-run", action="store_true", help="report, write nothing")
    args = parser.parse_args(argv)
    results = relabel(args.targets, dry_run=args.dry_run)
    for r in results:
        detail = r.reason if r.status == "skipped" else f"{list(r.old)} -> {list(r.new)}"
        print(f"{r.status:10s} {r.path}: {detail}")
    counts = {s: sum(r.status == s for r in results) for s in ("relabelled", "unchanged",
                                                                 "dry-run", "skipped")}  # fmt: skip
    print(json.dumps(counts))
    return 1 if counts["skipped"] else 0


if __name__ == "__main__":
    sys.exit(main())
