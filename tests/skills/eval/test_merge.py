"""Merging eval.json shards: the joined episodes' numbers, and shards that must not be joined."""

from __future__ import annotations

import json

import pytest

from skills.eval.merge import merge_evals, write_merged
from skills.eval.rollout import ClosedLoopEpisode
from skills.eval.stats import summarize


def _episode(seed: int, success: bool, reason: str = "end_signal") -> dict:
    import numpy as np

    ep = ClosedLoopEpisode(
        seed=seed,
        split="id",
        success=success,
        end_reason=reason,
        seconds=8.0,
        first_success_s=7.5 if success else None,
        decisions=200,
        end_prob=np.full(200, 0.9, np.float32),
        actions=np.zeros((200, 11), np.float32),
    )
    return ep.to_json()


def _shard(seeds_wins: list[tuple[int, bool]], **extra) -> dict:
    eps = [_episode(s, w) for s, w in seeds_wins]
    doc = {
        "run": "runs/skill/x",
        "task": "ground_grasp",
        "controller": "wbc",
        "arm_residual_gain": 0.0,
        "image_size": 128,
        "policy_hz": 25.0,
        "chunking": {"chunk_size": 100},
        "splits": {"id": {"episodes": len(eps)}},
        "episodes": {"id": eps},
        "wall_s": 10.0,
    }
    doc.update(extra)
    return doc


def test_merged_numbers_are_those_of_the_joined_episodes(tmp_path):
    a = _shard([(100, True), (101, False)])
    b = _shard([(102, True), (103, True), (104, False)], wall_s=12.0)
    merged = merge_evals([b, a], ["b", "a"])
    seeds = [e["seed"] for e in merged["episodes"]["id"]]
    assert seeds == [100, 101, 102, 103, 104]
    from skills.eval.resummarize import episode_from_json

    expect = summarize([episode_from_json(e) for e in a["episodes"]["id"] + b["episodes"]["id"]])
    assert merged["splits"]["id"] == expect
    assert merged["splits"]["id"]["successes"] == 3
    assert merged["splits"]["id"]["false_early_stops"] == 2
    assert merged["wall_s"] == 12.0

    paths = []
    for name, doc in (("a", a), ("b", b)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "eval.json").write_text(json.dumps(doc))
        paths.append(tmp_path / name / "eval.json")
    write_merged(tmp_path / "out", paths)
    on_disk = json.loads((tmp_path / "out" / "eval.json").read_text())
    assert on_disk["splits"] == merged["splits"]
    assert "3/5" in (tmp_path / "out" / "EVAL.md").read_text()


def test_overlapping_seeds_are_refused():
    with pytest.raises(ValueError, match="seed 101 is also in a"):
        merge_evals([_shard([(100, True), (101, False)]), _shard([(101, True)])], ["a", "b"])


def test_shards_of_different_runs_are_refused():
    other = _shard([(102, True)], run="runs/skill/y")
    with pytest.raises(ValueError, match="field 'run'"):
        merge_evals([_shard([(100, True)]), other], ["a", "b"])


def test_unreadable_shard_is_named(tmp_path):
    bad = tmp_path / "eval.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match=str(bad)):
        write_merged(tmp_path / "out", [bad])
    assert not (tmp_path / "out").exists()
