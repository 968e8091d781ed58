"""Export a trained CLIP-ACT skill run as a runtime artifact (`skills.export`).

    PYTHONPATH=$PWD python experiments/export_skill.py RUN --out DIR [--episode FILE]

RUN is a `train_skill.py` run folder or a shipped skill (`experiments/ship_skill.py`). The golden
pairs are frames of a recorded episode (default: the shipped folder's `golden_frames.npz`, else
the first episode of the run's dataset), whose camera resolution the artifact declares; deploy
must feed images of that size. The artifact is loaded back (`runtime.load`, golden pairs
re-checked) before the command reports success.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

if not __package__:  # `python experiments/export_skill.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import tyro

from experiments.cli import parse
from skills.act.policy import load_policy
from skills.data.dataset import episode_paths
from skills.data.episodes import read_episode
from skills.export import (
    GOLDEN_FRAMES_FILE,
    PLATFORMS,
    Frames,
    episode_frames,
    export_skill,
    load_frames,
)


@dataclasses.dataclass(frozen=True)
class ExportSkillArgs:
    """Attributes:
    run: the skill run folder (or its checkpoints/ folder).
    out: the artifact folder to write.
    episode: recorded episode for the golden pairs; default the run's first episode.
    golden_frames: how many frames of it, evenly spaced from first to last.
    step: checkpoint step (default the newest).
    name: the artifact's name (default the run folder's name).
    platforms: jax.export platforms.
    """

    run: tyro.conf.Positional[Path]
    out: Path
    episode: Path | None = None
    golden_frames: int = 4
    step: int | None = None
    name: str | None = None
    platforms: tuple[str, ...] = PLATFORMS

    def __post_init__(self):
        if self.golden_frames < 1:
            raise ValueError(f"--golden-frames must be >= 1, got {self.golden_frames}")


def default_episode(run: Path) -> Path:
    """The first episode of the dataset recorded in the run's `config.json`."""
    config = run / "config.json"
    if not config.is_file():
        raise FileNotFoundError(f"{config} missing: give --episode FILE")
    data = json.loads(config.read_text()).get("data")
    if not data:
        raise FileNotFoundError(f"{config} names no dataset: give --episode FILE")
    return episode_paths(data)[0]


def spread_frames(length: int, n: int) -> np.ndarray:
    """n frame indices evenly spaced from the first to the last (fewer when length < n)."""
    return np.unique(np.linspace(0, length - 1, n).round().astype(int))


def main(args: ExportSkillArgs) -> dict:
    """Export, reload and report the manifest's essentials (one JSON line on stdout)."""
    import runtime

    policy = load_policy(args.run, step=args.step)
    shipped = Path(args.run) / GOLDEN_FRAMES_FILE
    if args.episode is None and shipped.is_file():
        recorded = load_frames(shipped)
        idx = spread_frames(len(recorded.qpos), args.golden_frames)
        frames = Frames(images={c: recorded.images[c][idx] for c in policy.cfg.cameras},
                        qpos=recorded.qpos[idx], texts=recorded.texts)  # fmt: skip
    else:
        episode = args.episode or default_episode(args.run)
        idx = spread_frames(read_episode(episode, images=False).length, args.golden_frames)
        frames = episode_frames(episode, policy.cfg.cameras, idx.tolist())
    m = export_skill(
        policy,
        args.out,
        frames,
        name=args.name or args.run.resolve().name,
        platforms=tuple(args.platforms),
    )
    art = runtime.load(args.out)
    return {
        "out": str(args.out),
        "functions": sorted(art.functions),
        "cameras": [(c.name, c.height, c.width) for c in m.cameras],
        "chunking": dataclasses.asdict(m.chunking),
        "platforms": list(m.build.platforms),
        "golden_frames": idx.tolist(),
    }


def parse_args(argv: list[str] | None = None) -> ExportSkillArgs:
    return parse(ExportSkillArgs, argv, description=__doc__)


if __name__ == "__main__":
    print(json.dumps(main(parse_args(sys.argv[1:]))))
