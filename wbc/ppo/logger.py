"""Training logs: `metrics.jsonl`, tensorboard events, a rich progress bar."""

from __future__ import annotations

import json
import time
from pathlib import Path


class RunLogger:
    """Appends every logged iteration to `metrics.jsonl` and tensorboard, and shows progress."""

    def __init__(self, run_dir: Path, total_steps: int, start_steps: int, progress: bool):
        from tensorboardX import SummaryWriter

        self.jsonl = (run_dir / "metrics.jsonl").open("a")
        self.writer = SummaryWriter(str(run_dir / "tb"))
        self.progress = None
        if progress:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self.progress = Progress(
                TextColumn("[bold]PPO"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("env steps  {task.fields[sps]} steps/s  reward {task.fields[reward]}"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
            )
            self.progress.start()
            self.task = self.progress.add_task(
                "train", total=total_steps, completed=start_steps, sps="-", reward="-"
            )

    def log(self, iteration: int, env_steps: int, metrics: dict[str, float]) -> None:
        row = {"iteration": iteration, "env_steps": env_steps, "time": time.time(), **metrics}
        self.jsonl.write(json.dumps(row) + "\n")
        self.jsonl.flush()
        for k, v in metrics.items():
            self.writer.add_scalar(k, v, env_steps)
        self.writer.flush()
        if self.progress is not None:
            sps = metrics.get("train/env_steps_per_s")
            self.progress.update(
                self.task,
                completed=env_steps,
                sps=f"{sps:,.0f}" if sps is not None else "-",
                reward=f"{metrics.get('train/episode_return', float('nan')):.3f}",
            )

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
        self.writer.close()
        self.jsonl.close()
