"""LeRobotDataset v2.1 reader on a small hand-built dataset (AV1 videos)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from skills.data.episodes import EpisodeFormatError, read_episode, write_episode
from skills.data.lerobot import read_lerobot, read_lerobot_v21


def _write_av1(path, frames, fps):
    import imageio_ffmpeg

    h, w = frames.shape[1:3]
    writer = imageio_ffmpeg.write_frames(
        str(path),
        (w, h),
        fps=fps,
        codec="libsvtav1",
        pix_fmt_out="yuv420p",
        macro_block_size=1,
        output_params=["-crf", "10"],
        ffmpeg_log_level="error",
    )
    writer.send(None)
    for f in frames:
        writer.send(np.ascontiguousarray(f))
    writer.close()


def test_lerobot_v21(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = tmp_path / "ds"
    (root / "meta").mkdir(parents=True)
    lengths = [12, 14]
    info = {
        "codebase_version": "v2.1",
        "fps": 30,
        "chunks_size": 1000,
        "total_episodes": 2,
        "splits": {"train": "0:1", "val": "1:2"},
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
        "features": {
            "observation.state": {"dtype": "float32", "shape": [4], "names": None},
            "action": {"dtype": "float32", "shape": [3], "names": None},
            "observation.images.head": {"dtype": "video", "shape": [3, 32, 48], "names": None},
            "observation.images.wrist": {"dtype": "video", "shape": [3, 32, 48], "names": None},
            "timestamp": {"dtype": "float32", "shape": [1], "names": None},
            "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        },
    }
    (root / "meta" / "info.json").write_text(json.dumps(info))
    (root / "meta" / "tasks.jsonl").write_text(
        json.dumps({"task_index": 0, "task": "pick up the cup"}) + "\n"
    )
    (root / "meta" / "episodes.jsonl").write_text(
        "".join(
            json.dumps({"episode_index": i, "tasks": ["pick up the cup"], "length": n}) + "\n"
            for i, n in enumerate(lengths)
        )
    )
    rng = np.random.default_rng(0)
    expected = []
    for i, n in enumerate(lengths):
        state = rng.normal(size=(n, 4)).astype(np.float32)
        action = rng.normal(size=(n, 3)).astype(np.float32)
        order = rng.permutation(n)  # rows out of order: the reader sorts by frame_index
        table = pa.table(
            {
                "observation.state": pa.array(list(state[order]), type=pa.list_(pa.float32())),
                "action": pa.array(list(action[order]), type=pa.list_(pa.float32())),
                "timestamp": pa.array(order / 30.0, type=pa.float32()),
                "frame_index": pa.array(order, type=pa.int64()),
                "episode_index": pa.array([i] * n, type=pa.int64()),
                "task_index": pa.array([0] * n, type=pa.int64()),
            }
        )
        p = root / "data" / "chunk-000" / f"episode_{i:06d}.parquet"
        p.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, p)
        frames = {}
        for cam, level in (("head", 60), ("wrist", 200)):
            f = np.full((n, 32, 48, 3), level, np.uint8)
            f[:, :16, :24] = 255 - level  # flat blocks survive lossy coding
            vp = (
                root / "videos" / "chunk-000" / f"observation.images.{cam}" / f"episode_{i:06d}.mp4"
            )
            vp.parent.mkdir(parents=True, exist_ok=True)
            _write_av1(vp, f, 30)
            frames[cam] = f
        expected.append((state, action, frames))

    eps = read_lerobot_v21(root)
    assert len(eps) == 2
    for ep, (state, action, frames), n in zip(eps, expected, lengths, strict=True):
        assert ep.length == n and ep.cameras == ("head", "wrist")
        np.testing.assert_array_equal(ep.qpos, state)
        np.testing.assert_array_equal(ep.action, action)
        assert ep.qvel.shape == (n, 0) and ep.command is None
        assert ep.task_texts == ("pick up the cup",) and ep.fps == 30.0
        assert ep.end.sum() == 10 and ep.end[-1] == 1
        for cam in ("head", "wrist"):
            assert ep.images[cam].shape == (n, 32, 48, 3)
            err = np.abs(ep.images[cam].astype(int) - frames[cam].astype(int)).mean()
            assert err < 6, (cam, err)
    assert [e.split for e in eps] == ["train", "val"]
    # Converted episodes are valid episodes of our format.
    write_episode(tmp_path / "out" / "episode_0.hdf5", eps[0])
    assert read_episode(tmp_path / "out" / "episode_0.hdf5").length == 12

    # The version-dispatching reader takes the v2.1 path for this folder.
    for a, b in zip(read_lerobot(root), eps, strict=True):
        np.testing.assert_array_equal(a.action, b.action)
        np.testing.assert_array_equal(a.images["head"], b.images["head"])

    os.remove(root / "videos" / "chunk-000" / "observation.images.wrist" / "episode_000001.mp4")
    with pytest.raises(EpisodeFormatError, match="episode_000001.mp4: missing video"):
        read_lerobot_v21(root)
    info["codebase_version"] = "v3.0"
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(EpisodeFormatError, match="v3.0"):
        read_lerobot_v21(root)
