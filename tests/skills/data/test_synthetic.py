"""Synthetic dataset: splits, texts, and the fingerprint of its files."""

from __future__ import annotations

from skills.data.dataset import dataset_fingerprint, load_dataset
from skills.data.episodes import write_episode
from skills.data.synthetic import write_synthetic_dataset


def test_synthetic_dataset(tmp_path):
    paths = write_synthetic_dataset(tmp_path, n_episodes=3, length=12, image_hw=(16, 16))
    ds = load_dataset(tmp_path)
    assert len(ds) == 3 and ds.paths == tuple(paths)
    assert [e.split for e in ds.episodes] == ["train", "train", "val"]
    assert ds.episodes[0].task_texts in (("red ball",), ("blue box",))
    fp = dataset_fingerprint(paths)
    assert fp == dataset_fingerprint(paths[::-1])
    write_episode(paths[0], ds.episodes[1])
    assert dataset_fingerprint(paths) != fp
