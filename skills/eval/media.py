"""Contact sheets and videos of episodes (demonstrations or closed-loop rollouts)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

OK_RGB, FAIL_RGB = (40, 200, 40), (220, 40, 40)


def side_by_side(frames: Mapping[str, np.ndarray], i: int) -> np.ndarray:
    """(H, W * n_cam, 3): frame i of every camera, in the mapping's order."""
    return np.concatenate([frames[c][i] for c in frames], axis=1)


def contact_sheet(
    rows: Sequence[tuple[Mapping[str, np.ndarray], bool]], frames_per_row: int = 6
) -> np.ndarray:
    """(H, W, 3) grid: one row per episode (camera -> (T, h, w, 3) frames, success), with
    `frames_per_row` camera-pairs across time and a green / red bar under the row."""
    if not rows:
        raise ValueError("contact_sheet needs at least one episode")
    out = []
    for frames, success in rows:
        length = len(next(iter(frames.values())))
        idx = np.linspace(0, length - 1, frames_per_row).round().astype(int)
        row = np.concatenate([side_by_side(frames, i) for i in idx], axis=1)
        bar = np.zeros((4, row.shape[1], 3), np.uint8)
        bar[:] = OK_RGB if success else FAIL_RGB
        out.append(np.concatenate([row, bar], axis=0))
    width = max(r.shape[1] for r in out)
    out = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in out]
    return np.concatenate(out, axis=0)


def require_video_writer(flag: str) -> None:
    """Fail before a run rather than after it: without `imageio-ffmpeg` imageio falls back to
    another plugin and the first mp4 fails ("TiffWriter.write() got an unexpected keyword
    argument 'fps'"), which lost a whole evaluation shard on a GPU machine."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise RuntimeError(
            f"{flag} writes mp4 videos, which needs the imageio-ffmpeg package "
            f"(pip install imageio-ffmpeg); install it or pass {flag} 0"
        ) from None


def write_video(path: str | Path, frames: Mapping[str, np.ndarray], fps: float) -> Path:
    """An mp4 of the cameras side by side (H.264 through imageio's ffmpeg)."""
    import imageio.v2 as iio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    length = len(next(iter(frames.values())))
    with iio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
        for i in range(length):
            w.append_data(side_by_side(frames, i))
    return path
