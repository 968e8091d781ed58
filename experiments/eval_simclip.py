"""Evaluate a pretrained sim CLIP beside a random-init CLIP of the same size.

    PYTHONPATH=$PWD python experiments/eval_simclip.py --checkpoint checkpoints/clip-sim \
        --heldout-dir runs/simclip/<run>/corpus/heldout
    PYTHONPATH=$PWD python experiments/eval_simclip.py --preset smoke --checkpoint DIR   # tests

On held-out renders only: the corpus's held-out colour-kind pairs (`--heldout-dir`, or rendered
here), fresh corpus renders of seen pairs in new scenes, and the six task scenes' own I.D. and
O.O.D. variants (head and wrist cameras). Reports text->image / image->text retrieval top-1/5,
zero-shot classification of the scenes' I.D. and O.O.D. objects (mask crops against every label
of the split's pools), MaskCLIP pointing (argmax pixel in the object's mask; argmax patch
touching it) and mIoU of the thresholded map. Writes `eval.json`, `EVAL.md` and `maps.png` to
`--out` (default: the checkpoint folder). All flags: `--help`.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Literal

if not __package__:  # `python experiments/eval_simclip.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax
import numpy as np

from experiments.cli import parse_with_preset
from skills.encoders.api import load_pretrained
from skills.encoders.simclip import shards
from skills.encoders.simclip.corpus import ALL_NAMES, CorpusConfig
from skills.encoders.simclip.evaluate import (
    Probe,
    Render,
    class_labels,
    crop,
    pointing,
    retrieval,
    scene_renders,
    zero_shot,
)
from skills.encoders.simclip.io import WEIGHTS_FILE, encoder_config_of
from skills.encoders.simclip.model import init_params
from skills.encoders.simclip.train import Batch, positives
from skills.encoders.simclip.vocab import KIND_NAMES

Preset = Literal["smoke", "cpu", "full"]


@dataclasses.dataclass(frozen=True)
class EvalSimclipConfig:
    """What to evaluate, on how much.

    Attributes:
      preset: which preset the defaults came from.
      checkpoint: folder holding `clip_sim.msgpack` and `config.json` (from train_simclip).
      heldout_dir: held-out-pair shards of the training run; rendered here when None.
      heldout_images: held-out-pair renders when rendering them here.
      fresh_images: fresh renders of training pairs in new scenes (seed never used in training).
      scene_variants: seeds per scene and split of the task-scene renders.
      random_seed: init seed of the random-init baseline.
      batch: images per encoder call.
      out: output folder (default: `checkpoint`).
    """

    preset: str = "cpu"
    checkpoint: Path = Path("checkpoints/clip-sim")
    heldout_dir: Path | None = None
    heldout_images: int = 400
    fresh_images: int = 400
    scene_variants: int = 12
    random_seed: int = 0
    batch: int = 32
    out: Path | None = None


def smoke() -> EvalSimclipConfig:
    return EvalSimclipConfig(preset="smoke", heldout_images=32, fresh_images=32, scene_variants=2)


def cpu() -> EvalSimclipConfig:
    return EvalSimclipConfig(preset="cpu", scene_variants=20)


def full() -> EvalSimclipConfig:
    return EvalSimclipConfig(
        preset="full", heldout_images=2000, fresh_images=2000, scene_variants=40
    )


PRESETS = {"smoke": smoke, "cpu": cpu, "full": full}


def get_config(preset: Preset = "cpu") -> EvalSimclipConfig:
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {list(PRESETS)}")
    return PRESETS[preset]()


def _corpus_sets(cfg: EvalSimclipConfig, image_size: int) -> dict[str, dict[str, np.ndarray]]:
    tmp = Path(tempfile.mkdtemp(prefix="simclip-eval-"))  # renders never land in the outputs
    sets = {}
    for name, split, n, seed in (("heldout_pairs", "heldout", cfg.heldout_images, 90_001),
                                 ("fresh", "train", cfg.fresh_images, 90_002)):  # fmt: skip
        folder = Path(cfg.heldout_dir) if (split == "heldout" and cfg.heldout_dir) else tmp / name
        if not (split == "heldout" and cfg.heldout_dir):
            ccfg = CorpusConfig(image_size=image_size, split=split)
            shards.render_corpus(folder, n, ccfg, seed, shard_size=max(n, 1))
        sets[name] = shards.read_corpus(folder)
    return sets


def _corpus_metrics(probe: Probe, d: dict[str, np.ndarray], rng: np.random.Generator) -> dict:
    """Retrieval over (image, one object caption) and pointing of every object caption."""
    n = d["images"].shape[0]
    images = d["images"].astype(np.float32) / 255.0
    objects = (d["name_id"] >= 0) & (d["name_id"] < len(KIND_NAMES))
    chosen = np.array([rng.choice(np.flatnonzero(o)) for o in objects], np.int32)
    texts = [str(d["captions"][i, c]) for i, c in enumerate(chosen)]
    batch = Batch(None, None, None, d["name_id"].astype(np.int32), d["color_id"].astype(np.int32),
                  d["named_color"], chosen)  # fmt: skip
    pos = np.asarray(positives(batch))
    out = retrieval(probe.pooled(images), probe.text(texts), pos)
    rows, slots = np.nonzero(objects)
    maps = probe.cosine_maps(
        images[rows], [str(d["captions"][r, s]) for r, s in zip(rows, slots, strict=True)]
    )
    masks = d["labels"][rows] == (slots + 1)[:, None, None]
    out.update(pointing(maps, masks))
    out["n_images"] = int(n)
    return out


def _scene_metrics(probe: Probe, renders: list[Render], split: str, size: int) -> dict:
    images = np.stack([r.image for r in renders]).astype(np.float32) / 255.0
    idx = [(i, k) for i, r in enumerate(renders) for k in range(len(r.labels))]
    labels = [renders[i].labels[k] for i, k in idx]
    maps = probe.cosine_maps(images[[i for i, _ in idx]], labels)
    out = pointing(maps, np.stack([renders[i].masks[k] for i, k in idx]))
    classes = list(class_labels(split))
    classes += [lab for lab in dict.fromkeys(labels) if lab not in classes]
    crops = np.stack([crop(renders[i].image, renders[i].masks[k], size) for i, k in idx])
    zs = zero_shot(probe.pooled(crops), probe.text([f"a photo of a {c}" for c in classes]),
                   np.array([classes.index(lab) for lab in labels]))  # fmt: skip
    out.update({f"zeroshot_{k}": v for k, v in zs.items()})
    out["n_classes"] = len(classes)
    return out


def _figure(path: Path, probes: dict[str, Probe], renders: list[Render], size: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    picks = renders[:: max(1, len(renders) // 6)][:6]
    fig, axes = plt.subplots(
        len(picks), 1 + len(probes), figsize=(3 * (1 + len(probes)), 3 * len(picks))
    )
    axes = np.atleast_2d(axes)
    for row, r in enumerate(picks):
        axes[row, 0].imshow(r.image)
        axes[row, 0].contour(r.masks[0], levels=[0.5], colors="w", linewidths=0.8)
        axes[row, 0].set_title(f"{r.scene} / {r.camera}\n'{r.labels[0]}'", fontsize=8)
        for col, (name, probe) in enumerate(probes.items(), start=1):
            m = probe.cosine_maps(r.image[None].astype(np.float32) / 255.0, [r.labels[0]])[0]
            axes[row, col].imshow(r.image)
            axes[row, col].imshow(
                np.kron(m, np.ones((size // m.shape[0],) * 2)), alpha=0.6, cmap="jet"
            )
            axes[row, col].set_title(name, fontsize=8)
    for ax in axes.ravel():
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _table(results: dict) -> str:
    cols = list(results)
    lines = ["| metric | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    first = results[cols[0]]
    for group, metrics in first.items():
        for key, value in metrics.items():
            if isinstance(value, float):
                cells = [f"{results[c][group][key]:.3f}" for c in cols]
                lines.append(f"| {group}/{key} | " + " | ".join(cells) + " |")
    counts = {g: {k: v for k, v in m.items() if isinstance(v, int)} for g, m in first.items()}
    return "\n".join(lines) + "\n\nCounts: " + json.dumps(counts) + "\n"


def main(cfg: EvalSimclipConfig) -> dict:
    t0 = time.time()
    enc = encoder_config_of(cfg.checkpoint)
    out_dir = Path(cfg.out or cfg.checkpoint)
    out_dir.mkdir(parents=True, exist_ok=True)
    trained = load_pretrained(enc, Path(cfg.checkpoint) / WEIGHTS_FILE)
    probes = {
        "sim CLIP": Probe(enc, trained, cfg.batch),
        "random init": Probe(enc, init_params(jax.random.key(cfg.random_seed), enc), cfg.batch),
    }
    sets = _corpus_sets(cfg, enc.image_size)
    renders = {s: scene_renders(s, cfg.scene_variants, enc.image_size) for s in ("id", "ood")}
    results = {}
    for name, probe in probes.items():
        res = {k: _corpus_metrics(probe, d, np.random.default_rng(0)) for k, d in sets.items()}
        for split, rs in renders.items():
            res[f"scenes_{split}"] = _scene_metrics(probe, rs, split, enc.image_size)
        results[name] = res
    _figure(out_dir / "maps.png", probes, renders["id"][:3] + renders["ood"][:3], enc.image_size)
    report = {
        "checkpoint": str(cfg.checkpoint),
        "encoder": dataclasses.asdict(enc),
        "eval_config": json.loads(json.dumps(dataclasses.asdict(cfg), default=str)),
        "names": len(ALL_NAMES),
        "results": results,
        "seconds": round(time.time() - t0, 1),
    }
    (out_dir / "eval.json").write_text(json.dumps(report, indent=2) + "\n")
    (out_dir / "EVAL.md").write_text(f"# sim CLIP eval ({cfg.preset} preset)\n\n" + _table(results))
    print(_table(results), flush=True)
    return report


def parse_args(argv: list[str] | None = None) -> EvalSimclipConfig:
    """tyro CLI over `EvalSimclipConfig`, starting from `--preset`'s defaults (`cpu` without one)."""
    return parse_with_preset(
        EvalSimclipConfig, PRESETS, argv, description=__doc__, default_preset="cpu"
    )


if __name__ == "__main__":
    main(parse_args())
