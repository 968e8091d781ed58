"""LeRobotDataset v3.0: our export read back, a hand-built upstream-layout fixture, LeRobot's loader."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from skills.data.dataset import load_dataset
from skills.data.episodes import EpisodeFormatError, write_episode
from skills.data.lerobot import ExportConfig, export_folder, read_lerobot, write_lerobot_v30
from skills.data.lerobot.__main__ import main as cli
from skills.data.lerobot.stats import aggregate_stats, vector_stats
from skills.data.lerobot.v3_layout import lerobot_task
from skills.data.synthetic import make_synthetic_episode, write_synthetic_dataset

IMAGE_TOL = 6.0  # mean |error| [0..255] that lossy yuv420p coding of these flat images stays under
FPS = make_synthetic_episode(0).fps  # the synthetic demos' rate, whatever its default becomes


def _demos(tmp_path, n=3, length=20):
    """Synthetic demos whose last one differs in every per-episode field we carry."""
    data = tmp_path / "demos"
    write_synthetic_dataset(data, n_episodes=n - 1, length=length)
    odd = make_synthetic_episode(100, length=length + 3)
    odd = dataclasses.replace(
        odd, task_texts=("red cube", "ADA button"), split="val", seed=42, success=False
    )
    write_episode(data / f"episode_{n - 1}.hdf5", odd)
    return data


def _assert_same(a, b):
    for name in ("qpos", "qvel", "action", "command", "end"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("task", "task_texts", "split", "seed", "success", "fps"):
        assert getattr(a, name) == getattr(b, name), name
    assert a.cameras == b.cameras
    for cam in a.cameras:
        assert a.images[cam].shape == b.images[cam].shape
        err = np.abs(a.images[cam].astype(int) - b.images[cam].astype(int)).mean()
        assert err < IMAGE_TOL, (cam, err)


def test_round_trip_through_the_cli(tmp_path, capsys):
    data = _demos(tmp_path)
    out = tmp_path / "v3"
    # 2 episodes per file, 1 file per chunk: the third episode lands in chunk-001/file-000.
    summary = cli(["export", str(data), str(out), "--episodes-per-file", "2", "--chunks-size", "1"])
    assert summary["episodes"] == 3 and summary["frames"] == 20 + 20 + 23
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["episodes"] == 3
    for sub in ("data", "meta/episodes", "videos/observation.images.head"):
        ext = "mp4" if sub.startswith("videos") else "parquet"
        assert (out / sub / "chunk-001" / f"file-000.{ext}").is_file(), sub
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == FPS
    assert info["total_episodes"] == 3 and info["total_tasks"] == 3
    assert info["splits"] == {"train": "0:1", "val": "1:3"}
    assert info["features"]["observation.images.wrist"]["shape"] == [32, 32, 3]
    assert info["features"]["action"]["names"][-1] == "gripper"

    src = load_dataset(data).episodes
    back = read_lerobot(out)
    assert len(back) == 3
    for a, b in zip(src, back, strict=True):
        _assert_same(a, b)

    stats = json.loads((out / "meta" / "stats.json").read_text())
    actions = np.concatenate([e.action for e in src])
    np.testing.assert_allclose(stats["action"]["mean"], actions.mean(0), atol=1e-6)
    np.testing.assert_allclose(stats["action"]["std"], actions.std(0), atol=1e-6)
    np.testing.assert_allclose(stats["action"]["min"], actions.min(0), atol=1e-6)
    assert stats["action"]["count"] == [63]
    assert np.asarray(stats["observation.images.head"]["q99"]).shape == (3, 1, 1)

    again = tmp_path / "again"
    summary = cli(["import", str(out), str(again)])
    assert summary["episodes"] == 3
    for a, b in zip(src, load_dataset(again).episodes, strict=True):
        _assert_same(a, b)
    with pytest.raises(FileExistsError, match="already holds episode files"):
        cli(["import", str(out), str(again)])


def test_export_refuses_bad_input(tmp_path):
    data = write_synthetic_dataset(tmp_path / "demos", n_episodes=2, length=12)[0].parent
    out = tmp_path / "v3"
    export_folder(data, out, ExportConfig(vcodec="libx264", crf=18))
    with pytest.raises(FileExistsError, match="overwrite"):
        export_folder(data, out)
    export_folder(data, out, ExportConfig(overwrite=True))  # replaces a LeRobotDataset
    assert json.loads((out / "meta" / "info.json").read_text())["total_episodes"] == 2

    a = make_synthetic_episode(0, length=12)
    b = make_synthetic_episode(1, length=12, image_hw=(16, 16))
    with pytest.raises(ValueError, match="episode_1.hdf5: cameras"):
        write_lerobot_v30([("episode_0.hdf5", a), ("episode_1.hdf5", b)], tmp_path / "mixed")
    odd = make_synthetic_episode(0, length=12, image_hw=(15, 16))
    with pytest.raises(ValueError, match="even sizes"):
        write_lerobot_v30([("odd.hdf5", odd)], tmp_path / "odd")
    with pytest.raises(ValueError, match="vcodec"):
        ExportConfig(vcodec="mjpeg")
    # A failed export leaves neither the dataset nor its temporary folder.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos", "v3"]


def test_lerobot_task_string(make_episode):
    ep = make_episode()
    assert lerobot_task(ep) == "door handle, the red mug ☕"
    ep = dataclasses.replace(ep, task_texts=("pick up the blue block", "blue block", "bin"))
    assert lerobot_task(ep) == "pick up the blue block, bin"
    assert lerobot_task(dataclasses.replace(ep, task_texts=())) == "open_door"


def test_stats_aggregate_like_one_pass():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(7, 3)), rng.normal(2.0, 3.0, size=(11, 3))
    agg = aggregate_stats([{"f": vector_stats(x)}, {"f": vector_stats(y)}])["f"]
    whole = vector_stats(np.concatenate([x, y]))
    for k in ("min", "max", "mean", "std", "count"):
        np.testing.assert_allclose(agg[k], whole[k], rtol=1e-12, err_msg=k)


# --- a v3.0 dataset laid out as upstream LeRobot writes it, built here without our writer -------


def _encode(path, frames, fps):
    import imageio_ffmpeg

    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames.shape[1:3]
    gen = imageio_ffmpeg.write_frames(
        str(path), (w, h), fps=fps, codec="libsvtav1", macro_block_size=1, quality=None,
        output_params=["-crf", "10", "-g", "2"], ffmpeg_log_level="error",
    )  # fmt: skip
    gen.send(None)
    for f in frames:
        gen.send(np.ascontiguousarray(f))
    gen.close()


def _png(img):
    import cv2

    return cv2.imencode(".png", img[..., ::-1])[1].tobytes()


def _frames(n, seed):
    """Frames whose flat level changes with the frame index, so an off-by-one seek shows."""
    f = np.zeros((n, 32, 48, 3), np.uint8)
    for k in range(n):
        f[k] = (20 + 9 * k + 50 * seed) % 230
        f[k, :12, :20] = (200 - 9 * k) % 230
    return f


def _write_upstream_v3(root, lengths=(12, 9, 14), fps=30):
    """Episodes 0, 1 in data file-000 and 2 in file-001; the head video holds all three in one
    mp4 (episode 1's from_timestamp a little off, as float sums give); wrist is an image feature
    (PNG bytes in the parquet); rows shuffled; list (not fixed-size) columns; tasks indexed by a
    "task" column; per-episode stats columns present."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rng = np.random.default_rng(0)
    eps = []
    for i, n in enumerate(lengths):
        eps.append(
            dict(
                state=rng.normal(size=(n, 4)).astype(np.float32),
                action=rng.normal(size=(n, 3)).astype(np.float32),
                head=_frames(n, i),
                wrist=_frames(n, i + 3),
                task=["pick up the cup", "open the door", "pick up the cup"][i],
            )
        )
    tasks = ["pick up the cup", "open the door"]
    start = np.concatenate([[0], np.cumsum(lengths)])
    files = {0: [0, 1], 1: [2]}
    for file_idx, members in files.items():
        tables = []
        for i in members:
            e, n = eps[i], lengths[i]
            order = rng.permutation(n)
            tables.append(
                pa.table(
                    {
                        "observation.state": pa.array(
                            list(e["state"][order]), pa.list_(pa.float32())
                        ),
                        "action": pa.array(list(e["action"][order]), pa.list_(pa.float32())),
                        "observation.images.wrist": pa.array(
                            [{"bytes": _png(e["wrist"][k]), "path": None} for k in order],
                            pa.struct([("bytes", pa.binary()), ("path", pa.string())]),
                        ),
                        "next.success": pa.array((order == n - 1) & (i != 1)),
                        "timestamp": pa.array(order / fps, pa.float32()),
                        "frame_index": pa.array(order, pa.int64()),
                        "episode_index": pa.array([i] * n, pa.int64()),
                        "index": pa.array(start[i] + order, pa.int64()),
                        "task_index": pa.array([tasks.index(e["task"])] * n, pa.int64()),
                    }
                )
            )
        p = root / f"data/chunk-000/file-{file_idx:03d}.parquet"
        p.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.concat_tables(tables), p)
    _encode(
        root / "videos/observation.images.head/chunk-000/file-000.mp4",
        np.concatenate([e["head"] for e in eps]),
        fps,
    )
    rows = []
    for i, n in enumerate(lengths):
        rows.append(
            {
                "episode_index": i,
                "tasks": [eps[i]["task"]],
                "length": n,
                "data/chunk_index": 0,
                "data/file_index": 0 if i < 2 else 1,
                "dataset_from_index": int(start[i]),
                "dataset_to_index": int(start[i + 1]),
                "videos/observation.images.head/chunk_index": 0,
                "videos/observation.images.head/file_index": 0,
                "videos/observation.images.head/from_timestamp": start[i] / fps + 1e-5 * (i == 1),
                "videos/observation.images.head/to_timestamp": start[i + 1] / fps,
                "stats/action/mean": eps[i]["action"].mean(0).tolist(),
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
            }
        )
    p = root / "meta/episodes/chunk-000/file-000.parquet"
    p.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(rows), p)
    pq.write_table(pa.table({"task_index": [0, 1], "task": tasks}), root / "meta/tasks.parquet")
    vec = lambda n: {"dtype": "float32", "shape": [n], "names": None}  # noqa: E731
    info = {
        "codebase_version": "v3.0",
        "fps": fps,
        "chunks_size": 1000,
        "total_episodes": len(lengths),
        "splits": {"train": "0:2", "val": "2:3"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": {
            "observation.state": vec(4),
            "action": vec(3),
            "observation.images.head": {"dtype": "video", "shape": [32, 48, 3], "names": None},
            "observation.images.wrist": {"dtype": "image", "shape": [32, 48, 3], "names": None},
            "next.success": {"dtype": "bool", "shape": [1], "names": None},
        },
    }
    (root / "meta/info.json").write_text(json.dumps(info))
    return eps


def test_reads_upstream_v3_layout(tmp_path):
    root = tmp_path / "up"
    eps = _write_upstream_v3(root)
    got = read_lerobot(root)
    assert [e.length for e in got] == [12, 9, 14]
    for e, want in zip(got, eps, strict=True):
        np.testing.assert_array_equal(e.qpos, want["state"])
        np.testing.assert_array_equal(e.action, want["action"])
        np.testing.assert_array_equal(e.images["wrist"], want["wrist"])  # PNG: lossless
        head = e.images["head"].astype(int)
        # Every decoded frame is closest to its own source frame (the seek starts right).
        dist = np.abs(head[:, None] - want["head"][None].astype(int)).mean(axis=(2, 3, 4))
        np.testing.assert_array_equal(dist.argmin(1), np.arange(len(head)))
        assert dist.diagonal().mean() < 3.0
        assert e.task_texts == (want["task"],) and e.task == want["task"]
        assert e.command is None and e.qvel.shape == (e.length, 0) and e.fps == 30.0
        assert e.end.sum() == min(10, e.length) and e.end[-1] == 1
    assert [e.split for e in got] == ["train", "train", "val"]
    assert [e.success for e in got] == [True, False, True]
    assert [
        e.length
        for e in read_lerobot(root, episodes=[2], cameras={"observation.images.wrist": "w"})
    ] == [14]

    (root / "videos/observation.images.head/chunk-000/file-000.mp4").unlink()
    with pytest.raises(EpisodeFormatError, match="file-000.mp4: missing video"):
        read_lerobot(root)
    with pytest.raises(EpisodeFormatError, match="no episode 7"):
        read_lerobot(root, episodes=[7], cameras={"observation.images.wrist": "wrist"})
    info = json.loads((root / "meta/info.json").read_text())
    (root / "meta/info.json").write_text(json.dumps(dict(info, codebase_version="v4.0")))
    with pytest.raises(EpisodeFormatError, match="'v4.0' is not supported"):
        read_lerobot(root)


def test_lerobot_package_opens_our_export(tmp_path):
    """LeRobot's own loader on our export (runs where `lerobot` imports, e.g. a separate venv)."""
    le = pytest.importorskip("lerobot.datasets.lerobot_dataset")
    from lerobot.configs.types import FeatureType

    try:  # lerobot >= 0.5 moved it
        from lerobot.utils.feature_utils import dataset_to_policy_features
    except ImportError:
        from lerobot.datasets.utils import dataset_to_policy_features

    data = _demos(tmp_path)
    out = export_folder(data, tmp_path / "v3", ExportConfig(episodes_per_file=2))
    src = load_dataset(data).episodes
    ds = le.LeRobotDataset("wildlma/demos", root=out)
    assert ds.num_episodes == 3 and len(ds) == 63 and ds.fps == FPS
    assert ds.meta.video_keys == ["observation.images.head", "observation.images.wrist"]
    offsets = np.cumsum([0] + [e.length for e in src])
    for ep_idx, frame in ((0, 0), (1, 19), (2, 0), (2, 22)):
        item = ds[int(offsets[ep_idx] + frame)]
        ep = src[ep_idx]
        assert item["episode_index"].item() == ep_idx and item["frame_index"].item() == frame
        np.testing.assert_array_equal(item["observation.state"].numpy(), ep.qpos[frame])
        np.testing.assert_array_equal(item["action"].numpy(), ep.action[frame])
        assert item["task"] == lerobot_task(ep)
        for cam in ("head", "wrist"):
            img = item[f"observation.images.{cam}"].numpy()  # (3, H, W) float in [0, 1]
            err = np.abs(img.transpose(1, 2, 0) * 255.0 - ep.images[cam][frame]).mean()
            assert err < IMAGE_TOL, (ep_idx, frame, cam, err)
    chunked = le.LeRobotDataset(
        "wildlma/demos", root=out, delta_timestamps={"action": [i / FPS for i in range(5)]}
    )
    item = chunked[int(offsets[1] - 2)]  # two frames before episode 0 ends
    np.testing.assert_array_equal(item["action_is_pad"].numpy(), [0, 0, 1, 1, 1])
    np.testing.assert_array_equal(item["action"][:2].numpy(), src[0].action[-2:])
    assert ds.meta.stats["observation.images.head"]["mean"].shape == (3, 1, 1)
    feats = dataset_to_policy_features(ds.meta.features)
    assert feats["observation.state"].type == FeatureType.STATE
    assert feats["observation.images.head"].type == FeatureType.VISUAL
    assert feats["observation.images.head"].shape == (3, 32, 32)
    assert feats["action"].type == FeatureType.ACTION


def test_reads_a_dataset_lerobot_wrote(tmp_path):
    """LeRobot's own writer (`LeRobotDataset.create`, `add_frame`, `save_episode`) -> our reader."""
    le = pytest.importorskip("lerobot.datasets.lerobot_dataset")
    feats = {
        "observation.state": {"dtype": "float32", "shape": (4,), "names": None},
        "action": {"dtype": "float32", "shape": (3,), "names": None},
        "observation.images.head": {
            "dtype": "video",
            "shape": (32, 48, 3),
            "names": ["height", "width", "channels"],
        },
    }
    root = tmp_path / "le"
    ds = le.LeRobotDataset.create("test/le", fps=10, features=feats, root=root, use_videos=True)
    rng = np.random.default_rng(0)
    want = []
    for e, (n, task) in enumerate(((12, "pick up the cup"), (9, "open the door"))):
        state = rng.normal(size=(n, 4)).astype(np.float32)
        action = rng.normal(size=(n, 3)).astype(np.float32)
        frames = _frames(n, e)
        for k in range(n):
            ds.add_frame(
                {
                    "observation.state": state[k],
                    "action": action[k],
                    "observation.images.head": frames[k],
                    "task": task,
                }
            )
        ds.save_episode()
        want.append((state, action, frames, task))
    ds.finalize()

    got = read_lerobot(root)
    assert len(got) == 2
    for ep, (state, action, frames, task) in zip(got, want, strict=True):
        np.testing.assert_array_equal(ep.qpos, state)
        np.testing.assert_array_equal(ep.action, action)
        assert ep.task_texts == (task,) and ep.fps == 10.0 and ep.cameras == ("head",)
        head = ep.images["head"].astype(int)
        dist = np.abs(head[:, None] - frames[None].astype(int)).mean(axis=(2, 3, 4))
        np.testing.assert_array_equal(dist.argmin(1), np.arange(len(head)))
        assert dist.diagonal().mean() < IMAGE_TOL
