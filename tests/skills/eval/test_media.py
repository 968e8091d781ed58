"""Media writers: a missing mp4 backend is reported before an evaluation runs."""

from __future__ import annotations

import pytest


def test_missing_video_writer_is_reported_before_any_episode(monkeypatch):
    import builtins

    from skills.eval.media import require_video_writer

    real = builtins.__import__

    def no_ffmpeg(name, *a, **k):
        if name == "imageio_ffmpeg":
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ffmpeg)
    with pytest.raises(RuntimeError, match="--videos writes mp4.*imageio-ffmpeg.*--videos 0"):
        require_video_writer("--videos")
