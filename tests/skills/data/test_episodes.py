"""Episode format: round trip, validation, end labels, atomic writes."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from skills.data.dataset import load_dataset
from skills.data.episodes import EpisodeData, end_labels, read_episode, write_episode


def test_round_trip(tmp_path, make_episode):
    ep = make_episode()
    path = tmp_path / "episode_0.hdf5"
    write_episode(path, ep)
    back = read_episode(path)
    for name in ("qpos", "qvel", "action", "command", "end"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ep, name))
    assert back.cameras == ("head", "wrist")
    for c in ep.cameras:
        np.testing.assert_array_equal(back.images[c], ep.images[c])
    assert back.task_texts == ep.task_texts
    assert (back.task, back.split, back.seed, back.success, back.fps) == (
        "open_door",
        "val",
        7,
        False,
        30.0,
    )
    with h5py.File(path) as f:  # ACT's layout
        assert f["observations/images/head"].shape == (15, 8, 12, 3)
        assert f["end"][()].tolist() == [0] * 5 + [1] * 10
    no_img = read_episode(path, images=False)
    assert no_img.images == {} and no_img.length == 15


def test_end_labels():
    assert end_labels(12).tolist() == [0, 0] + [1] * 10
    assert end_labels(4).tolist() == [1] * 4
    assert end_labels(5, n=2).tolist() == [0, 0, 0, 1, 1]


def test_episode_validation(make_episode):
    ep = make_episode()
    with pytest.raises(ValueError, match="action"):
        EpisodeData(qpos=ep.qpos, qvel=ep.qvel, images=ep.images, action=ep.action[:-1])
    with pytest.raises(ValueError, match="images\\['head'\\]"):
        EpisodeData(
            qpos=ep.qpos,
            qvel=ep.qvel,
            images={"head": ep.images["head"].astype(np.float32)},
            action=ep.action,
        )
    with pytest.raises(ValueError, match="command"):
        EpisodeData(
            qpos=ep.qpos, qvel=ep.qvel, images=ep.images, action=ep.action, command=ep.action[:, :4]
        )


def test_atomic_write_exception_mid_write(tmp_path, monkeypatch, make_episode):
    path = tmp_path / "episode_0.hdf5"
    real = h5py.Group.create_dataset
    calls = {"n": 0}

    def failing(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 4:
            raise RuntimeError("simulated crash")
        return real(self, *a, **k)

    monkeypatch.setattr(h5py.Group, "create_dataset", failing)
    with pytest.raises(RuntimeError, match="simulated"):
        write_episode(path, make_episode())
    assert list(tmp_path.iterdir()) == []  # no episode, no temp file

    monkeypatch.setattr(h5py.Group, "create_dataset", real)
    old = make_episode(seed=1)
    write_episode(path, old)
    calls["n"] = 0
    monkeypatch.setattr(h5py.Group, "create_dataset", failing)
    with pytest.raises(RuntimeError):
        write_episode(path, make_episode(seed=2))
    monkeypatch.setattr(h5py.Group, "create_dataset", real)
    np.testing.assert_array_equal(read_episode(path).qpos, old.qpos)
    assert [p.name for p in tmp_path.iterdir()] == ["episode_0.hdf5"]


def test_atomic_write_hard_crash(tmp_path, make_episode):
    """A process killed mid-write (os._exit, no cleanup) leaves the old episode intact."""
    path = tmp_path / "episode_0.hdf5"
    old = make_episode(seed=3)
    write_episode(path, old)
    script = textwrap.dedent(
        f"""
        import os, h5py, numpy as np
        from skills.data.episodes import write_episode
        from skills.data.synthetic import make_synthetic_episode
        real = h5py.Group.create_dataset
        n = [0]
        def dying(self, *a, **k):
            n[0] += 1
            if n[0] == 4:
                os._exit(3)
            return real(self, *a, **k)
        h5py.Group.create_dataset = dying
        ep = make_synthetic_episode(0, length=15, image_hw=(8, 12))
        write_episode({str(path)!r}, ep)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr
    np.testing.assert_array_equal(read_episode(path).qpos, old.qpos)
    ds = load_dataset(tmp_path)  # the leftover hidden temp file is not an episode
    assert len(ds) == 1 and ds.skipped == ()
