"""Corpus shards on disk: one `.npz` per shard (images, label maps, slots, captions, tokens).

Every shard is checked when read, and a malformed one raises `ShardError` naming the file and,
where the fault sits in one sample, its index: a corpus is never silently shortened. The
vocabulary a shard was written with is stored in it, so a shard from another vocabulary is
refused rather than mislabelled.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from skills.encoders.simclip import vocab
from skills.encoders.simclip.corpus import ALL_NAMES, Sample
from skills.encoders.tokenizer import default_tokenizer

FORMAT = "wildlma-simclip-shard"
VERSION = 1
TEXT_LENGTH = 16  # captions are short; the text tower pools at EOT, so padding is never read
_ARRAYS = ("images", "labels", "name_id", "color_id", "named_color", "tokens", "captions")


class ShardError(ValueError):
    """A malformed or truncated shard: the file, and the sample index when one is at fault."""

    def __init__(self, path: Path, reason: str, index: int | None = None):
        where = f"{path}" if index is None else f"{path} [sample {index}]"
        super().__init__(f"corpus shard {where}: {reason}")
        self.path, self.index, self.reason = path, index, reason


def _meta() -> dict:
    return {
        "format": FORMAT,
        "version": VERSION,
        "names": list(ALL_NAMES),
        "colors": list(vocab.COLOR_NAMES),
    }


def write_shard(path: str | Path, samples: Sequence[Sample]) -> Path:
    """Writes samples to `path` (.npz); returns the path."""
    if not samples:
        raise ValueError("write_shard needs at least one sample")
    tok = default_tokenizer(TEXT_LENGTH)
    caps = [c for s in samples for c in s.captions]
    tokens = np.zeros((len(caps), TEXT_LENGTH), np.int32)
    filled = [i for i, c in enumerate(caps) if c]
    tokens[filled] = tok([caps[i] for i in filled])
    k = len(samples[0].captions)
    arrays = {
        "images": np.stack([s.image for s in samples]),
        "labels": np.stack([s.labels for s in samples]),
        "name_id": np.stack([s.name_id for s in samples]),
        "color_id": np.stack([s.color_id for s in samples]),
        "named_color": np.stack([s.named_color for s in samples]),
        "tokens": tokens.reshape(len(samples), k, TEXT_LENGTH),
        "captions": np.asarray(caps, dtype=np.str_).reshape(len(samples), k),
        "cameras": np.asarray([s.camera for s in samples], dtype=np.str_),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, meta=np.asarray(json.dumps(_meta())), **arrays)
    tmp.replace(path)  # a crash mid-write leaves no half shard under the real name
    return path


def _first_bad(ok: np.ndarray) -> int | None:
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else None


def _check(path: Path, d: dict[str, np.ndarray]) -> None:
    meta = json.loads(str(d["meta"]))
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise ShardError(path, f"not a {FORMAT} v{VERSION} shard ({meta.get('format')})")
    if meta["names"] != list(ALL_NAMES) or meta["colors"] != list(vocab.COLOR_NAMES):
        raise ShardError(path, "written with another vocabulary; regenerate the corpus")
    n = d["images"].shape[0]
    for key in _ARRAYS + ("cameras",):
        if d[key].shape[0] != n:
            raise ShardError(
                path, f"{key} holds {d[key].shape[0]} samples, images {n}", min(n, d[key].shape[0])
            )
    if d["images"].dtype != np.uint8 or d["images"].ndim != 4 or d["images"].shape[-1] != 3:
        raise ShardError(path, f"images must be (N, S, S, 3) uint8, got {d['images'].shape}")
    if d["labels"].shape != d["images"].shape[:3]:
        raise ShardError(
            path, f"labels {d['labels'].shape} do not match images {d['images'].shape}"
        )
    k = d["name_id"].shape[1]
    checks = (
        ("label map names a slot beyond the slots", (d["labels"] <= k).all(axis=(1, 2))),
        ("name id out of the vocabulary", (d["name_id"] < len(ALL_NAMES)).all(axis=1)),
        ("colour id out of the vocabulary", (d["color_id"] < len(vocab.COLOR_NAMES)).all(axis=1)),
        ("no captioned object", d["name_id"][:, 0] >= 0),
        ("a filled slot has no caption tokens", ((d["name_id"] < 0) | (d["tokens"][..., 0] > 0)).all(axis=1)),
        ("caption tokens miss the end-of-text token", ((d["name_id"] < 0) | (d["tokens"].max(-1) == default_tokenizer(TEXT_LENGTH).eot_id)).all(axis=1)),
    )  # fmt: skip
    for reason, ok in checks:
        index = _first_bad(ok)
        if index is not None:
            raise ShardError(path, reason, index)


def read_shard(path: str | Path) -> dict[str, np.ndarray]:
    """Reads and checks one shard.

    Returns:
      {images (N, S, S, 3) uint8, labels (N, S, S) uint8, name_id / color_id (N, K) int16,
      named_color (N, K) bool, tokens (N, K, TEXT_LENGTH) int32, captions (N, K) str,
      cameras (N,) str}.

    Raises:
      ShardError: unreadable, truncated or inconsistent, naming the file (and sample index).
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("meta", *_ARRAYS, "cameras") if k not in z.files]
            if missing:
                raise ShardError(path, f"missing arrays {missing}")
            d = {k: z[k] for k in z.files}
    except ShardError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as e:
        raise ShardError(path, f"unreadable or truncated ({type(e).__name__}: {e})") from e
    _check(path, d)
    return d


def shard_paths(folder: str | Path) -> list[Path]:
    """The shards of a corpus folder, in order; an empty folder is an error."""
    paths = sorted(Path(folder).glob("shard-*.npz"))
    if not paths:
        raise FileNotFoundError(f"no shard-*.npz in {folder}")
    return paths


def read_corpus(folder: str | Path) -> dict[str, np.ndarray]:
    """All shards of a folder, concatenated (each checked; the first bad one raises)."""
    parts = [read_shard(p) for p in shard_paths(folder)]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k != "meta"}


def write_corpus(folder: str | Path, samples: Iterable[Sample], shard_size: int) -> list[Path]:
    """Writes samples as `shard-00000.npz, ...` of `shard_size` each; returns the paths."""
    out, buf = [], []
    for s in samples:
        buf.append(s)
        if len(buf) == shard_size:
            out.append(write_shard(Path(folder) / f"shard-{len(out):05d}.npz", buf))
            buf = []
    if buf:
        out.append(write_shard(Path(folder) / f"shard-{len(out):05d}.npz", buf))
    return out


def _render_shard(args: tuple) -> Path:
    folder, index, seed, n, cfg = args
    from skills.encoders.simclip.corpus import generate

    return write_shard(Path(folder) / f"shard-{index:05d}.npz", list(generate(seed, n, cfg)))


def render_corpus(
    folder: str | Path,
    n: int,
    cfg,
    seed: int,
    shard_size: int,
    workers: int = 1,
    on_shard=None,
) -> list[Path]:
    """Renders `n` samples into shards of `shard_size`; shard j is drawn from seed (seed, j), so
    the corpus is the same for any number of `workers` (processes, each with its own GL context).
    """
    sizes = [min(shard_size, n - s) for s in range(0, n, shard_size)]
    jobs = [(str(folder), j, seed * 100_003 + j, size, cfg) for j, size in enumerate(sizes)]
    out = []
    if workers <= 1:
        for job in jobs:
            out.append(_render_shard(job))
            if on_shard:
                on_shard(out[-1])
        return out
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(workers) as pool:
        for path in pool.imap(_render_shard, jobs):
            out.append(path)
            if on_shard:
                on_shard(path)
    return out
