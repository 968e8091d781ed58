"""Run log of a training run: metrics.jsonl, tensorboard scalars and the loss plot."""

from __future__ import annotations

import json
import time
from pathlib import Path


class RunLogger:
    """metrics.jsonl + tensorboard + the loss plot of one run folder."""

    def __init__(self, run_dir: Path):
        from tensorboardX import SummaryWriter

        self.run_dir = run_dir
        self._jsonl = open(run_dir / "metrics.jsonl", "a")  # noqa: SIM115 (closed in close())
        self._tb = SummaryWriter(str(run_dir / "tb"))

    def log(self, step: int, metrics: dict[str, float]):
        row = {"step": int(step), "time": time.time(), **{k: float(v) for k, v in metrics.items()}}
        self._jsonl.write(json.dumps(row) + "\n")
        self._jsonl.flush()
        for k, v in metrics.items():
            self._tb.add_scalar(k, float(v), int(step))

    def close(self):
        self._jsonl.close()
        self._tb.close()
        plot_losses(self.run_dir / "metrics.jsonl", self.run_dir / "loss.png")


def plot_losses(metrics_path: Path, out: Path) -> None:
    """PNG of train/val losses from a metrics.jsonl."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for line in open(metrics_path) if line.strip()]
    fig, ax = plt.subplots(figsize=(7, 4))
    for key in ("train/loss", "train/l1", "train/kl", "train/end_bce", "val/l1", "val/end_bce"):
        pts = [(r["step"], r[key]) for r in rows if key in r]
        if pts:
            ax.plot(
                *zip(*pts, strict=True), label=key, marker="." if key.startswith("val") else None
            )
    ax.set_xlabel("step")
    ax.set_yscale("log")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
