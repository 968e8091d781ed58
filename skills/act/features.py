"""Frozen-backbone feature cache: every frame's dense map, computed once per dataset and backbone.

The backbone never trains, so its (h, w, C) map of each camera frame is computed once and stored
as float16 under `<cache_root>/<key>/`, where the key hashes the backbone, variant, image size,
the weights' fingerprint, the cameras and the dataset's fingerprint
(`skills.data.dataset.dataset_fingerprint`). Training then only touches the policy. A cache folder
is built under a temporary name and renamed into place when complete, so an interrupted build is
never read.

Layout: `features.npy` (N, n_cam, h, w, C) float16 over all frames of all episodes in order, and
`meta.json` (the key's parts, episode file names and lengths, and the episodes left out).

With `skip_corrupt`, an episode whose images cannot be read (a bit-flipped chunk passes the
metadata checks of `load_dataset(images=False)` and only fails here) is left out of the cache
and named in `FeatureCache.skipped`, instead of failing the build; `cached_episodes` gives the
episodes that the cache's rows belong to.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from skills.data.dataset import Dataset, dataset_fingerprint
from skills.data.episodes import EpisodeData, EpisodeFormatError, read_episode

CACHE_VERSION = 1


def preprocess_images(images: jax.Array, size: int) -> jax.Array:
    """uint8 RGB (B, H, W, 3) -> float32 (B, size, size, 3) in [0, 1] (bilinear, antialiased)."""
    return resize_unit(images.astype(jnp.float32) / 255.0, size)


def resize_unit(x: jax.Array, size: int) -> jax.Array:
    """float32 (B, H, W, 3) in [0, 1] -> (B, size, size, 3), the resize of `preprocess_images`."""
    if x.shape[1:3] != (size, size):
        x = jax.image.resize(x, (x.shape[0], size, size, 3), "bilinear", antialias=True)
    return x


def make_feature_fn(encoder: Any) -> Callable[[Any, jax.Array], jax.Array]:
    """uint8 images (B, H, W, 3) -> the backbone's (B, h, w, C) map; pure, jit it at the caller."""
    size = encoder.cfg.image_size

    def features(enc_params, images):
        return encoder(enc_params, preprocess_images(images, size))

    return features


@functools.lru_cache(maxsize=16)
def jitted_feature_fn(encoder: Any) -> Callable[[Any, jax.Array], jax.Array]:
    """`jax.jit(make_feature_fn(encoder))`, one per (hashable, frozen) encoder."""
    return jax.jit(make_feature_fn(encoder))


@dataclasses.dataclass(frozen=True, eq=False)
class FeatureCache:
    """A complete cache folder.

    Attributes:
      path: the folder.
      features: (N, n_cam, h, w, C) float16, memory-mapped.
      lengths: frames per episode, in episode order.
      episode_names: their file names.
      meta: the key's parts.
      skipped: (file name, reason) of unreadable episodes left out of the rows.
    """

    path: Path
    features: np.ndarray
    lengths: tuple[int, ...]
    episode_names: tuple[str, ...]
    meta: dict[str, Any]
    skipped: tuple[tuple[str, str], ...] = ()

    @property
    def offsets(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(np.int64)


def cache_key(
    encoder_cfg: dict[str, Any], fingerprint: str, dataset_fp: str, cameras: Sequence[str]
) -> tuple[str, dict[str, Any]]:
    """(folder name, its parts) of a cache entry.

    The encoder's `attention_impl` is left out: every impl computes the same features from the
    same params, so a cache built with one serves the others (and keys from before it existed
    stay valid).
    """
    parts = {
        "version": CACHE_VERSION,
        "encoder": {k: v for k, v in encoder_cfg.items() if k != "attention_impl"},
        "weights": fingerprint,
        "dataset": dataset_fp,
        "cameras": list(cameras),
        "dtype": "float16",
    }
    digest = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]
    enc = encoder_cfg
    name = f"{enc['backbone']}-{str(enc['variant']).replace('/', '')}-{enc['image_size']}-{digest}"
    return name, parts


def _open(path: Path, parts: dict[str, Any]) -> FeatureCache | None:
    meta_path = path / "meta.json"
    if not meta_path.is_file():
        return None
    meta = json.loads(meta_path.read_text())
    if meta.get("key") != parts:
        return None
    feats = np.load(path / "features.npy", mmap_mode="r")
    if feats.shape[0] != sum(meta["lengths"]):
        return None
    skipped = tuple((str(n), str(r)) for n, r in meta.get("skipped", ()))
    return FeatureCache(
        path, feats, tuple(meta["lengths"]), tuple(meta["episodes"]), meta["key"], skipped
    )


def build_feature_cache(
    episode_files: Sequence[str | os.PathLike],
    *,
    encoder: Any,
    enc_params: Any,
    encoder_cfg: dict[str, Any],
    fingerprint: str,
    cameras: Sequence[str],
    cache_root: str | os.PathLike,
    batch_size: int = 32,
    progress: Callable[[int, int], None] | None = None,
    skip_corrupt: bool = False,
) -> tuple[FeatureCache, bool]:
    """Load the cache for these episodes and backbone, building it if absent.

    Args:
      episode_files: the episodes, in training order.
      encoder: `skills.encoders` ImageEncoder (`cfg.image_size`, `__call__(params, images)`).
      enc_params: its (frozen) params.
      encoder_cfg: its EncoderConfig as a dict (part of the key).
      fingerprint: `params_fingerprint(enc_params)` (part of the key).
      cameras: cameras to encode, in token order.
      cache_root: folder holding cache entries.
      batch_size: frames per backbone call (the last batch is padded: one compile per camera
        image size).
      progress: called with (frames done, total) while building.
      skip_corrupt: leave episodes whose images cannot be read out of the cache (named in its
        `skipped`) instead of raising.

    Returns:
      (cache, built): `built` is False when an existing entry was reused.

    Raises:
      EpisodeFormatError: an unreadable episode (naming its file), unless `skip_corrupt`.
    """
    paths = [Path(p) for p in episode_files]
    name, parts = cache_key(encoder_cfg, fingerprint, dataset_fingerprint(paths), cameras)
    final = Path(cache_root) / name
    cache = _open(final, parts)
    if cache is not None:
        return cache, False

    episodes_meta = []
    for p in paths:
        ep = read_episode(p, images=False)
        missing = [c for c in cameras if c not in _camera_names(p)]
        if missing:
            raise EpisodeFormatError(f"{p}: has no camera(s) {missing} (cameras asked: {cameras})")
        episodes_meta.append((p, ep.length))
    total = sum(n for _, n in episodes_meta)
    kept: list[tuple[Path, int]] = []
    skipped: list[tuple[str, str]] = []
    h, w = encoder.grid
    c = encoder.feature_dim
    tmp = Path(cache_root) / f".{name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        out = np.lib.format.open_memmap(
            tmp / "features.npy", mode="w+", dtype=np.float16, shape=(total, len(cameras), h, w, c)
        )
        fn = jitted_feature_fn(encoder)
        row = 0
        for p, n in episodes_meta:
            try:
                ep = read_episode(p)
            except EpisodeFormatError as e:
                if not skip_corrupt:
                    raise
                skipped.append((p.name, str(e)))
                continue
            kept.append((p, n))
            for ci, cam in enumerate(cameras):
                imgs = ep.images[cam]
                for s in range(0, n, batch_size):
                    batch = imgs[s : s + batch_size]
                    m = batch.shape[0]
                    if m < batch_size:
                        pad = np.repeat(batch[-1:], batch_size - m, axis=0)
                        batch = np.concatenate([batch, pad])
                    feats = np.asarray(fn(enc_params, jnp.asarray(batch)))[:m]
                    out[row + s : row + s + m, ci] = feats.astype(np.float16)
                    if progress is not None:
                        progress(row * len(cameras) + ci * n + s + m, total * len(cameras))
            row += n
        out.flush()
        if row < total:  # episodes were left out: keep only the rows written
            if row == 0:
                raise EpisodeFormatError(f"no episode's images could be read: {skipped}")
            kept_rows = np.lib.format.open_memmap(
                tmp / "kept.npy", mode="w+", dtype=np.float16, shape=(row, *out.shape[1:])
            )
            for s in range(0, row, 1024):
                kept_rows[s : s + 1024] = out[s : min(s + 1024, row)]
            kept_rows.flush()
            del kept_rows
            os.replace(tmp / "kept.npy", tmp / "features.npy")
        del out
        meta = {
            "key": parts,
            "episodes": [p.name for p, _ in kept],
            "lengths": [n for _, n in kept],
            "grid": [h, w],
            "feature_dim": c,
            "skipped": skipped,
        }
        (tmp / "meta.json").write_text(json.dumps(meta, indent=1))
        try:
            os.rename(tmp, final)
        except OSError:  # built concurrently by another run: keep theirs
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    cache = _open(final, parts)
    if cache is None:
        raise RuntimeError(f"feature cache {final} is incomplete right after building it")
    return cache, True


def cached_episodes(dataset: Dataset, cache: FeatureCache) -> list[EpisodeData]:
    """The dataset's episodes whose frames the cache's rows hold, in row order.

    Raises:
      ValueError: the cache names an episode the dataset does not have (not this dataset's cache).
    """
    by_name = {p.name: e for p, e in zip(dataset.paths, dataset.episodes, strict=True)}
    missing = [n for n in cache.episode_names if n not in by_name]
    if missing:
        raise ValueError(f"feature cache {cache.path} holds episodes {missing} not in the dataset")
    return [by_name[n] for n in cache.episode_names]


def _camera_names(path: Path) -> tuple[str, ...]:
    import h5py

    with h5py.File(path, "r") as f:
        return tuple(f["observations/images"])
