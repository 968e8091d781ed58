"""Corrupt or truncated episodes are reported by file and never crash a training run: through
`experiments/train_skill.py`'s main path (smoke preset) with a truncated file, one missing a
dataset, and one whose image chunk is damaged (it only fails when the feature cache reads it)."""

from __future__ import annotations

import dataclasses

import h5py
import pytest

from skills.act import checkpoint as ckpt_lib
from skills.data.episodes import EpisodeFormatError
from skills.data.synthetic import write_synthetic_dataset


def _damage_image_chunk(path):
    """Overwrite the bytes of one stored (gzip) chunk of the wrist images: metadata stay valid."""
    with h5py.File(path, "r") as f:
        info = f["observations/images/wrist"].id.get_chunk_info(2)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset)
        fh.write(b"\xff" * info.size)


@pytest.fixture(scope="module")
def damaged(tmp_path_factory):
    root = tmp_path_factory.mktemp("corrupt")
    paths = write_synthetic_dataset(root / "data", n_episodes=6, length=16)
    data = paths[1].read_bytes()
    paths[1].write_bytes(data[: len(data) // 3])  # truncated
    with h5py.File(paths[2], "r+") as f:  # a missing dataset
        del f["action"]
    _damage_image_chunk(paths[3])
    return root, paths


def _cfg(train_skill, root, **kw):
    cfg = train_skill.get_config("smoke")
    return dataclasses.replace(
        cfg, data=root / "data", runs_dir=root / "runs", cache_dir=root / "cache", quiet=True,
        train=dataclasses.replace(cfg.train, steps=10, val_every=10, ckpt_every=10), **kw,
    )  # fmt: skip


def test_training_skips_and_reports_each_corrupt_episode(damaged, train_skill):
    root, paths = damaged
    with pytest.warns(UserWarning, match="skipping corrupt episode"):
        summary = train_skill.main(_cfg(train_skill, root))
    skipped = {s["path"]: s["reason"] for s in summary["skipped"]}
    assert set(skipped) == {str(paths[1]), str(paths[2]), str(paths[3])}
    assert "truncated or corrupt" in skipped[str(paths[1])]
    assert "missing dataset '/action'" in skipped[str(paths[2])]
    assert "images/wrist" in skipped[str(paths[3])]
    run = root / "runs" / summary["run_dir"].split("/")[-1]
    assert ckpt_lib.latest_step(run) == 10  # the run trained on the 3 readable episodes
    # The cache built without the damaged episode is reused, still leaving it out.
    with pytest.warns(UserWarning, match="skipping corrupt episode"):
        again = train_skill.main(_cfg(train_skill, root))
    assert {s["path"] for s in again["skipped"]} == set(skipped)


def test_without_skipping_the_error_names_every_file(damaged, train_skill):
    root, paths = damaged
    with pytest.raises(EpisodeFormatError) as e:
        train_skill.main(_cfg(train_skill, root, skip_corrupt=False))
    assert "2 corrupt episode(s)" in str(e.value)
    assert paths[1].name in str(e.value) and paths[2].name in str(e.value)
