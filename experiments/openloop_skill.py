"""Open-loop replay of a trained skill on recorded episodes: how far its actions are from the demos'.

    python experiments/openloop_skill.py checkpoints/skills/ground_grasp --data data/demos/ground_grasp_id_v6_neg
    python experiments/openloop_skill.py runs/skill/<run> --data DIR --episodes 4

The policy sees each recorded frame (images, qpos, the episode's text) as at deployment
(`skills.eval.openloop`): a chunk every frame, temporal ensembling. Its actions are scored against
the recorded ones in physical units: end-effector target [m], hand rotation [rad], twist, gripper;
over the whole episode and its last `--final-seconds` (the grasp of a demo that ends there). Where
`--data` is the run's own training folder, episodes are tagged "train" / "val" as the run split
them (the last `val_fraction` of the folder), and up to `--episodes` successful ones of each are
replayed: the fit and the generalisation side by side. Writes `openloop.json` and `OPENLOOP.md`
to `--out` (default `<run>/openloop/<data folder name>`); JSON is also the last stdout line.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

if not __package__:  # `python experiments/openloop_skill.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import tyro

from experiments.cli import REPO_ROOT, parse


@dataclasses.dataclass(frozen=True)
class OpenLoopConfig:
    """One open-loop replay.

    Attributes:
      run: a `train_skill.py` run folder (or a shipped `checkpoints/skills/<task>/`).
      data: a folder of recorded episodes (`episode_<i>.hdf5`).
      episodes: successful episodes replayed per split (evenly spread over it).
      final_seconds: the window at each episode's end reported apart.
      step: checkpoint step (default newest).
      out: output folder (default `<run>/openloop/<data folder name>`).
    """

    run: tyro.conf.Positional[Path]
    data: Path
    episodes: int = 8
    final_seconds: float = 3.0
    step: int | None = None
    out: Path | None = None

    def __post_init__(self):
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")
        if self.final_seconds <= 0:
            raise ValueError(f"--final-seconds must be > 0, got {self.final_seconds}")


def _trained_on(run: Path, data: Path) -> float | None:
    """The run's `val_fraction` when `data` is its training folder, else None."""
    cfg_path = run / "config.json"
    if not cfg_path.is_file():
        return None
    cfg = json.loads(cfg_path.read_text())
    trained = cfg.get("data")
    if not trained:
        return None
    trained_path = Path(trained) if Path(trained).is_absolute() else REPO_ROOT / trained
    if trained_path.resolve() != data.resolve():
        return None
    return float(cfg.get("train", {}).get("val_fraction", 0.1))


def _spread(indices: list[int], n: int) -> list[int]:
    if len(indices) <= n:
        return indices
    return [indices[i] for i in np.linspace(0, len(indices) - 1, n).round().astype(int)]


def replay(cfg: OpenLoopConfig) -> dict:
    """Run the replay; returns the summary written to openloop.json."""
    from skills.act.arrays import split_episodes
    from skills.act.policy import load_policy
    from skills.data.dataset import load_dataset
    from skills.data.episodes import read_episode
    from skills.data.privileged import with_target
    from skills.data.proprio import is_privileged
    from skills.eval.openloop import markdown, replay_episode, summarize

    run, data = Path(cfg.run), Path(cfg.data)
    if not data.is_dir():
        raise FileNotFoundError(f"--data {data}: no such folder")
    policy = load_policy(run, step=cfg.step)
    dataset = load_dataset(data, images=False, skip_corrupt=True)
    eps = dataset.episodes
    val_fraction = _trained_on(run, data)
    if val_fraction is not None:
        train, val = split_episodes(eps, val_fraction)
        seen = set(train)  # a one-episode folder validates on its training episode
        groups = {"train": train, "val": [i for i in val if i not in seen]}
    else:
        groups = {"": list(range(len(eps)))}
    picked = []
    for split, idx in groups.items():
        picked += [(split, i) for i in _spread([i for i in idx if eps[i].success], cfg.episodes)]
    if not picked:
        raise ValueError(f"--data {data}: no successful episode to replay")
    records = []
    for split, i in picked:
        path = dataset.paths[i]
        ep = read_episode(path)
        if is_privileged(policy.spec.proprio):  # the target's position, as training added it
            (ep,) = with_target([ep])
        rec = replay_episode(
            policy, ep, name=path.name, split=split, final_seconds=cfg.final_seconds
        )
        records.append(rec)
        e = rec.ensembled.get("ee_pos_m", rec.ensembled["abs_mean"])
        print(f"{path.name} ({split or 'data'}): deployed error {e[0]:.3f} (final {e[1]:.3f})",
              file=sys.stderr)  # fmt: skip
    summary = summarize(records)
    out = Path(cfg.out) if cfg.out else run / "openloop" / data.name
    out.mkdir(parents=True, exist_ok=True)
    doc = {"run": str(run), "data": str(data), "final_seconds": cfg.final_seconds,
           "trained_on_data": val_fraction is not None, "summary": summary,
           "episodes": [r.to_json() for r in records]}  # fmt: skip
    (out / "openloop.json").write_text(json.dumps(doc, indent=1))
    (out / "OPENLOOP.md").write_text(markdown(summary, f"{run.name} open loop on {data.name}"))
    return doc


def main(argv: list[str] | None = None) -> dict:
    doc = replay(parse(OpenLoopConfig, argv, description=__doc__))
    print(json.dumps({k: v for k, v in doc.items() if k != "episodes"}))
    return doc


if __name__ == "__main__":
    main()
