"""Pretrain the sim CLIP: render a captioned, segmented corpus, then train it contrastively.

    PYTHONPATH=$PWD python experiments/train_simclip.py --preset smoke    # CPU, about a minute
    nice -n 10 python experiments/train_simclip.py --preset cpu --out checkpoints/clip-sim
    python experiments/train_simclip.py --preset full --out $OUT/clip-sim   # one GPU (EGL)

The corpus (`skills.encoders.simclip.corpus`) is rendered into `<run>/corpus/train` and
`<run>/corpus/heldout` (held-out colour-kind pairs), or read from `--corpus-dir`. Training is
symmetric InfoNCE plus MaskCLIP grounding (`skills.encoders.simclip.loss`). Outputs in
`runs/simclip/<timestamp>-<preset>/`: `config.json`, `metrics.jsonl`, `tb/`, `loss.png` and
`checkpoint/` (the latest weights, every `--checkpoint-every` steps); `--out DIR` also writes the
final weights there (`clip_sim.msgpack`, float16, plus `config.json` and `command.txt`), which
`experiments/eval_simclip.py` evaluates and `EncoderConfig(backbone="clip", variant="sim")` loads
through `load_pretrained`. All flags: `--help`.
"""

from __future__ import annotations

import dataclasses
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Literal

if not __package__:  # `python experiments/train_simclip.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax

from experiments.cli import parse_with_preset
from skills.encoders.simclip import shards
from skills.encoders.simclip.corpus import CorpusConfig
from skills.encoders.simclip.io import save_checkpoint
from skills.encoders.simclip.model import encoder_config, init_params
from skills.encoders.simclip.train import TrainConfig, fit

Preset = Literal["smoke", "cpu", "full"]


@dataclasses.dataclass(frozen=True)
class TrainSimclipConfig:
    """One pretraining run.

    Attributes:
      preset: which preset the defaults came from (recorded in the outputs).
      variant: CLIP variant (`skills.encoders.clip.CLIP_VARIANTS`); "sim" is the shipped one.
      train_images: rendered training images.
      heldout_images: rendered images whose first object is a held-out colour-kind pair.
      shard_size: images per shard.
      workers: rendering processes.
      corpus_dir: read `train/` and `heldout/` shards from here instead of rendering.
      corpus: what the generator draws (image size, slots, viewpoints).
      train: optimiser and loss settings.
      checkpoint_every: steps between checkpoints in the run folder.
      runs_dir: parent of the run folder.
      out: also write the final weights, config and command here.
      seed: corpus seed (the train config has its own for init and batches).
    """

    preset: str = "cpu"
    variant: str = "sim"
    train_images: int = 8000
    heldout_images: int = 400
    shard_size: int = 500
    workers: int = 1
    corpus_dir: Path | None = None
    corpus: CorpusConfig = CorpusConfig()
    train: TrainConfig = TrainConfig(batch_size=32, steps=750, lr=1e-3, warmup=50)
    checkpoint_every: int = 100
    runs_dir: Path = Path("runs/simclip")
    out: Path | None = None
    seed: int = 0


def smoke() -> TrainSimclipConfig:
    """CPU, about a minute: the tiny variant at 64 px on a few hundred renders."""
    return TrainSimclipConfig(
        preset="smoke",
        variant="tiny",
        train_images=64,
        heldout_images=16,
        shard_size=32,
        corpus=CorpusConfig(image_size=64, max_objects=3, max_slots=4, samples_per_template=16),
        train=TrainConfig(batch_size=16, steps=200, lr=2e-3, warmup=10),
        checkpoint_every=0,
    )


def cpu() -> TrainSimclipConfig:
    """2 CPU cores, within an hour: the shipped sim variant at 128 px."""
    return TrainSimclipConfig(preset="cpu")


def full() -> TrainSimclipConfig:
    """One H100, within ten minutes including rendering (EGL, 16 rendering processes)."""
    return TrainSimclipConfig(
        preset="full",
        train_images=48_000,
        heldout_images=1000,
        shard_size=1000,
        workers=14,
        train=TrainConfig(batch_size=256, steps=4000, lr=1e-3, warmup=200),
        checkpoint_every=1000,
    )


PRESETS = {"smoke": smoke, "cpu": cpu, "full": full}


def get_config(preset: Preset = "cpu") -> TrainSimclipConfig:
    """The run config of a preset (CLI flags override it)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {list(PRESETS)}")
    return PRESETS[preset]()


def _to_json(cfg: TrainSimclipConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg), default=str))


def _render(cfg: TrainSimclipConfig, folder: Path, log) -> tuple[Path, Path]:
    if cfg.corpus_dir is not None:
        return Path(cfg.corpus_dir) / "train", Path(cfg.corpus_dir) / "heldout"
    train_dir, held_dir = folder / "train", folder / "heldout"
    for split, n, out, seed in (("train", cfg.train_images, train_dir, cfg.seed),
                                ("heldout", cfg.heldout_images, held_dir, cfg.seed + 1)):  # fmt: skip
        t0 = time.time()
        ccfg = dataclasses.replace(cfg.corpus, split=split)
        shards.render_corpus(out, n, ccfg, seed, cfg.shard_size, cfg.workers, on_shard=log)
        print(f"rendered {n} {split} images in {time.time() - t0:.0f} s", flush=True)
    return train_dir, held_dir


def main(cfg: TrainSimclipConfig, quiet: bool = False) -> dict:
    """Render (unless given), train, save; returns a summary (run folder, final metrics)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from skills.act.run_log import RunLogger

    run_dir = Path(cfg.runs_dir) / f"{time.strftime('%Y%m%d-%H%M%S')}-{cfg.preset}"
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(_to_json(cfg), indent=2) + "\n")
    command = "python " + " ".join(shlex.quote(a) for a in sys.argv)
    t_start = time.time()
    train_dir, held_dir = _render(cfg, run_dir / "corpus", lambda p: None)
    corpus = shards.read_corpus(train_dir)
    t_render = time.time() - t_start
    ecfg = encoder_config(cfg.variant, int(corpus["images"].shape[1]))
    params = init_params(jax.random.key(cfg.train.seed), ecfg)
    logger = RunLogger(run_dir)
    meta = {"preset": cfg.preset, "command": command, "run": str(run_dir), "train": _to_json(cfg)}
    last: dict[str, float] = {}
    progress = Progress(
        TextColumn("[bold]simclip"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
        TextColumn("{task.fields[info]}"), TimeRemainingColumn(), disable=quiet,
    )  # fmt: skip

    def on_step(step: int, metrics: dict[str, float]) -> None:
        last.update(metrics)
        logger.log(step, {f"train/{k}": v for k, v in metrics.items()})
        info = f"loss {metrics['loss']:.3f} acc {metrics['acc_i2t']:.2f} point {metrics['point_acc']:.2f}"
        progress.update(task, completed=step, info=info)

    def on_checkpoint(step: int, p) -> None:
        save_checkpoint(run_dir / "checkpoint", p, ecfg, {**meta, "step": step})

    with progress:
        task = progress.add_task("train", total=cfg.train.steps, info="compiling")
        params = fit(params, corpus, ecfg.spec, cfg.train, on_step, 10, on_checkpoint,
                     cfg.checkpoint_every)  # fmt: skip
    logger.close()
    summary = {
        "run": str(run_dir),
        "train_dir": str(train_dir),
        "heldout_dir": str(held_dir),
        "render_s": round(t_render, 1),
        "total_s": round(time.time() - t_start, 1),
        "final": last,
    }
    if cfg.out is not None:
        save_checkpoint(cfg.out, params, ecfg, {**meta, "step": cfg.train.steps, **summary})
        (Path(cfg.out) / "command.txt").write_text(command + "\n")
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary), flush=True)
    summary["params"] = params
    return summary


def parse_args(argv: list[str] | None = None) -> TrainSimclipConfig:
    """tyro CLI over `TrainSimclipConfig`, starting from `--preset`'s defaults (`cpu` without one)."""
    return parse_with_preset(
        TrainSimclipConfig, PRESETS, argv, description=__doc__, default_preset="cpu"
    )


if __name__ == "__main__":
    main(parse_args())
