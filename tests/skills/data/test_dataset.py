"""Corrupt and missing episodes: named errors, and `load_dataset(skip_corrupt=True)`."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from skills.data.dataset import load_dataset
from skills.data.episodes import EpisodeFormatError, read_episode, write_episode


def test_truncated_and_missing(tmp_path, make_episode):
    good, bad = tmp_path / "episode_0.hdf5", tmp_path / "episode_1.hdf5"
    write_episode(good, make_episode())
    write_episode(bad, make_episode(seed=1))
    size = bad.stat().st_size
    with open(bad, "rb+") as f:
        f.truncate(size // 2)
    with pytest.raises(EpisodeFormatError, match="episode_1.hdf5.*truncated or corrupt"):
        read_episode(bad)
    with pytest.raises(EpisodeFormatError, match="episode_1.hdf5"):
        load_dataset(tmp_path)
    with pytest.warns(UserWarning, match="episode_1.hdf5"):
        ds = load_dataset(tmp_path, skip_corrupt=True)
    assert len(ds) == 1 and ds.skipped[0][0] == bad

    with h5py.File(good, "a") as f:
        del f["action"]
    with pytest.raises(EpisodeFormatError, match="episode_0.hdf5: missing dataset '/action'"):
        read_episode(good)
    with h5py.File(good, "a") as f:
        f.create_dataset("action", data=np.zeros((14, 11), np.float32))
    with pytest.raises(EpisodeFormatError, match="'/action' has shape \\(14, 11\\)"):
        read_episode(good)
    with pytest.raises(EpisodeFormatError, match="no such episode"):
        read_episode(tmp_path / "episode_9.hdf5")
