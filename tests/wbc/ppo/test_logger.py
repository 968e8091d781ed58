"""The training logger: metrics.jsonl rows, tensorboard events, the progress bar."""

import json

from wbc.ppo.logger import RunLogger


def test_logger_writes_jsonl_tensorboard_and_progress(tmp_path):
    logger = RunLogger(tmp_path, total_steps=2048, start_steps=0, progress=True)
    logger.log(
        1, 1024, {"train/loss": 0.5, "train/env_steps_per_s": 1e4, "train/episode_return": 3.0}
    )
    logger.log(2, 2048, {"train/loss": 0.25, "train/env_steps_per_s": 2e4})
    logger.close()
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [r["env_steps"] for r in rows] == [1024, 2048] and rows[1]["train/loss"] == 0.25
    assert any((tmp_path / "tb").iterdir())
