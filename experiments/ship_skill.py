"""Ship a trained skill: a small, self-contained folder under `checkpoints/skills/<task>/`.

    python experiments/ship_skill.py runs/skill/<run> --out checkpoints/skills/tabletop_grasp \
        --eval runs/skill/<run>/eval/tabletop_grasp

Writes the newest (or `--step`) checkpoint with the policy params only (no optimiser state), its
meta with the backbone file recorded relative to the repository (the shipped sim CLIP), the run's
`config.json`, `metrics.jsonl` and `loss.png`, `demos.json` (task, image size, frame rate and the
(split, seed) of every training demonstration, which `eval_skill.py` reads to keep its seeds
disjoint), `golden_frames.npz` (4 frames of the first demonstration: `export.py skill` takes its
golden inputs from it, so the shipped skill exports without the dataset), `command.txt`, and, with `--eval`, that evaluation's `eval.json`, `EVAL.md` and
contact sheets. `eval_skill.py`, `export.py skill` and `load_policy` take the folder as a run.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
from pathlib import Path

if not __package__:  # `python experiments/ship_skill.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tyro

from experiments.cli import REPO_ROOT, parse

GOLDEN_FRAMES = 4  # frames of the first demonstration kept for a fresh checkout's export


@dataclasses.dataclass(frozen=True)
class ShipConfig:
    """What to ship.

    Attributes:
      run: a `train_skill.py` run folder.
      out: the shipped folder (replaced).
      step: checkpoint step (default newest).
      eval: an `eval_skill.py` output folder to include.
      command: the training command, for `command.txt` (default: rebuilt from the run's config).
    """

    run: tyro.conf.Positional[Path]
    out: Path
    step: int | None = None
    eval: Path | None = None
    command: str | None = None


def repo_relative(path: str | None) -> str | None:
    """`path` relative to the repository when it lies inside it (shipped files must not name
    the machine they were trained on)."""
    if path is None:
        return None
    try:
        return str(Path(path).resolve().relative_to(REPO_ROOT))
    except ValueError:
        return path


def ship(cfg: ShipConfig) -> dict:
    from experiments.eval_skill import demo_facts
    from experiments.export_skill import default_episode, spread_frames
    from skills.act.checkpoint import CheckpointWriter, load_checkpoint, load_meta
    from skills.data.episodes import read_episode
    from skills.export import GOLDEN_FRAMES_FILE, episode_frames, save_frames

    run, out = Path(cfg.run), Path(cfg.out)
    meta, step = load_meta(run, cfg.step)
    ckpt = load_checkpoint(run, step=step)
    facts = demo_facts(run)
    if facts.task is None:
        raise ValueError(f"{run}: its demonstrations are not readable; cannot record demos.json")
    meta = dict(
        meta, backbone={**meta["backbone"], "weights": repo_relative(meta["backbone"]["weights"])}
    )
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    writer = CheckpointWriter(tmp / "checkpoints", meta, max_to_keep=1)
    writer.save(step, ckpt.params, {}, backbone_params=ckpt.backbone_params)
    writer.close()
    for name in ("config.json", "metrics.jsonl", "loss.png"):
        if (run / name).is_file():
            shutil.copy2(run / name, tmp / name)
    demos = {
        "task": facts.task,
        "image_size": facts.image_size,
        "fps": facts.fps,
        "episodes": len(facts.seeds),
        "seeds": sorted([s, int(x)] for s, x in facts.seeds),
    }
    (tmp / "demos.json").write_text(json.dumps(demos, indent=1))
    # A few frames of the first demonstration: the export's golden inputs on a fresh checkout.
    first = default_episode(run)
    idx = spread_frames(read_episode(first, images=False).length, GOLDEN_FRAMES)
    save_frames(
        tmp / GOLDEN_FRAMES_FILE, episode_frames(first, meta["act"]["cameras"], idx.tolist())
    )
    if cfg.command:
        command = cfg.command
    else:
        saved = json.loads((run / "config.json").read_text())
        command = (f"python experiments/train_skill.py --preset {saved['preset']} "
                   f"--data {repo_relative(saved['data'])} --train.steps {saved['train']['steps']}")  # fmt: skip
    (tmp / "command.txt").write_text(command + "\n")
    if cfg.eval is not None:
        for f in sorted(Path(cfg.eval).glob("*")):
            if f.is_file() and (f.suffix in (".json", ".md", ".png")):
                shutil.copy2(f, tmp / f.name)
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    return {"out": str(out), "step": step, "task": facts.task, "size_mb": round(size / 2**20, 2)}


def main(argv: list[str] | None = None) -> dict:
    summary = ship(parse(ShipConfig, argv, description=__doc__))
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
