"""Relabelling: stored texts are rewritten from (task, split, seed), atomically, leaving every
other dataset and attribute as it was; right texts are not touched; a crash mid-write leaves the
original file."""

import dataclasses
import os

import h5py
import numpy as np
import pytest

from skills.data import relabel as rl
from skills.data.episodes import read_episode, write_episode
from skills.data.synthetic import make_synthetic_episode
from skills.data.texts import task_texts


def _old_episode(make_episode, task="tabletop_grasp", seed=3, split="id"):
    # the texts collect_demos wrote before: (instruction, label)
    ep = make_episode(t=6)
    return dataclasses.replace(
        ep, task=task, seed=seed, split=split, task_texts=("pick up the thing", "thing")
    )


def test_relabel_rewrites_only_the_texts(make_episode, tmp_path, capsys):
    eps = [_old_episode(make_episode, seed=3), _old_episode(make_episode, "door_open", 1, "ood")]
    for i, ep in enumerate(eps):
        write_episode(tmp_path / f"episode_{i}.hdf5", ep)
    write_episode(tmp_path / "episode_2.hdf5", make_synthetic_episode(0, length=4))  # no scene
    assert rl.main([str(tmp_path)]) == 1  # the synthetic one is reported, not relabelled
    out = capsys.readouterr().out
    assert "skipped" in out and "episode_2.hdf5" in out and "unknown scene 'reach'" in out
    for i, ep in enumerate(eps):
        back = read_episode(tmp_path / f"episode_{i}.hdf5")
        assert back.task_texts == task_texts(ep.task, ep.seed, ep.split)
        for name in ("qpos", "qvel", "action", "command", "end"):
            np.testing.assert_array_equal(getattr(back, name), getattr(ep, name))
        for cam in ep.images:
            np.testing.assert_array_equal(back.images[cam], ep.images[cam])
        assert (back.task, back.split, back.seed, back.success, back.fps) == (
            ep.task, ep.split, ep.seed, ep.success, ep.fps)  # fmt: skip
    assert read_episode(tmp_path / "episode_1.hdf5").task_texts == ("door",)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files left
    # A second run finds the texts right and writes nothing (a feature cache stays valid).
    before = [(tmp_path / f"episode_{i}.hdf5").stat().st_mtime_ns for i in range(2)]
    results = rl.relabel([tmp_path / "episode_0.hdf5", tmp_path / "episode_1.hdf5"])
    assert [r.status for r in results] == ["unchanged"] * 2
    assert [(tmp_path / f"episode_{i}.hdf5").stat().st_mtime_ns for i in range(2)] == before


def test_dry_run_and_bad_files(make_episode, tmp_path):
    path = tmp_path / "episode_0.hdf5"
    write_episode(path, _old_episode(make_episode))
    (r,) = rl.relabel([path], dry_run=True)
    assert r.status == "dry-run" and r.new == task_texts("tabletop_grasp", 3, "id")
    assert read_episode(path).task_texts == ("pick up the thing", "thing")
    bad = tmp_path / "episode_1.hdf5"
    bad.write_bytes(path.read_bytes()[:500])  # truncated
    (r,) = rl.relabel([bad])
    assert r.status == "skipped" and "cannot open" in r.reason
    unseeded = tmp_path / "episode_2.hdf5"
    write_episode(unseeded, dataclasses.replace(_old_episode(make_episode), seed=-1))
    (r,) = rl.relabel([unseeded])
    assert r.status == "skipped" and "seed -1" in r.reason


def test_a_crash_mid_write_keeps_the_original(make_episode, tmp_path, monkeypatch):
    path = tmp_path / "episode_0.hdf5"
    write_episode(path, _old_episode(make_episode))
    original = path.read_bytes()

    def crash(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="disk gone"):
        rl.relabel([path])
    assert path.read_bytes() == original
    assert [p.name for p in tmp_path.iterdir()] == ["episode_0.hdf5"]  # the temp copy is gone
    with h5py.File(path, "r") as f:  # still a complete, readable file
        assert tuple(f["task_texts"].asstr()[()]) == ("pick up the thing", "thing")
