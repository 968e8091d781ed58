"""One command per paper table: train each cell's skill, evaluate it closed loop, write the table.

    python experiments/ablate.py skills_main --preset cpu --tasks button_press,tabletop_grasp
    python experiments/ablate.py skills_ablation --preset cpu --cells clip_no_xattn,clip_xattn_head
    python experiments/ablate.py skills_main --existing button_press:clip_xattn=checkpoints/skills/button_press
    python experiments/ablate.py skills_main --preset gpu --tasks tabletop_grasp,ground_grasp     # GPU

A cell (`CELLS`) is a change of `train_skill.py`'s config: the method (WildLMa's CLIP-ACT, ACT with
a ResNet-18 trained end to end, frozen ResNet-18 / DINOv2 features), cross-attention on or off,
cameras. For each requested task and cell, the demonstrations of `<data-root>/<task>_id` are
trained with the preset (`cpu`: `train_skill --preset cpu` / `cpu-e2e`, 2 cores; `gpu`: the
paper-size `default`; `smoke`: tiny, for the tests) into `<out>/<task>/<cell>/`, evaluated on
I.D. and O.O.D. scenes with seeds disjoint from the demonstrations (`eval_skill.py`, Wilson
intervals), and the records are merged into `--results` (default `docs/results/<table>.json`;
a record of the same cell, task and split is replaced). A cell whose `eval/eval.json` exists is
not rerun (`--force` reruns it); `--existing TASK:CELL=RUN` takes an already-evaluated run (e.g. a
shipped `checkpoints/skills/<task>/`). The notebooks read only the results files.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported (headless)

import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Annotated, Any, Literal  # noqa: E402

if not __package__:  # `python experiments/ablate.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tyro  # noqa: E402

from experiments import eval_skill, train_skill  # noqa: E402
from experiments.cli import REPO_ROOT, ControllerArgs, Flat, parse, short_commit  # noqa: E402
from skills.eval.results import SkillResult, load_results, results_from_eval, write_results  # noqa: E402

# train_skill config fields each cell sets (on top of the preset's).
CELLS: dict[str, dict[str, Any]] = {
    "clip_xattn": {"backbone": "clip", "cross_attention": True},
    "clip_no_xattn": {"backbone": "clip", "cross_attention": False},
    "act_e2e": {"backbone": "resnet18", "cross_attention": False, "train_backbone": True},
    "resnet18_frozen": {"backbone": "resnet18", "cross_attention": False},
    "dinov2_frozen": {"backbone": "dinov2", "cross_attention": False},
    "clip_xattn_head": {"cameras": "head"},
    "clip_xattn_wrist": {"cameras": "wrist"},
}
TABLES: dict[str, tuple[str, ...]] = {
    "skills_main": ("clip_xattn", "act_e2e", "clip_no_xattn"),
    "skills_ablation": (
        "clip_xattn",
        "clip_no_xattn",
        "resnet18_frozen",
        "dinov2_frozen",
        "clip_xattn_head",
        "clip_xattn_wrist",
    ),  # fmt: skip
}
# train_skill preset per ablate preset: (frozen-feature cells, the end-to-end ACT cell).
TRAIN_PRESETS = {
    "smoke": ("smoke", "smoke"),
    "cpu": ("cpu", "cpu-e2e"),
    "gpu": ("default", "default"),
}
# Frozen non-CLIP backbones on 2 cores: 128 px keeps their feature caching to minutes.
CPU_FROZEN_IMAGE_SIZE = 128


@dataclasses.dataclass(frozen=True)
class AblateConfig:
    """One table's runs.

    Attributes:
      table: which paper table (`TABLES`).
      preset: "cpu" (2 cores), "gpu" (paper-size policy) or "smoke" (tiny; the tests).
      tasks: comma-separated scenes; each needs demonstrations in `<data-root>/<task>_id`.
      cells: comma-separated cells (default: all of the table's).
      data_root: parent of the `<task>_id` demonstration folders.
      out: parent of the cells' run folders (`<out>/<task>/<cell>/`).
      results: the table's results file (default `docs/results/<table>.json`).
      existing: `TASK:CELL=RUN` entries: already-evaluated runs to take instead of training.
      steps: training steps (default: the preset's).
      episodes: evaluation episodes per split.
      seed: first evaluation seed (checked disjoint from the demonstrations').
      max_seconds: evaluation time limit per episode (default: the scene's).
      videos: videos per split and cell.
      force: retrain and re-evaluate cells that already have an evaluation.
      control: the low-level controller of the evaluation (as for collection).
    """

    table: tyro.conf.Positional[str] = "skills_main"
    preset: Literal["smoke", "cpu", "gpu"] = "cpu"
    tasks: str = "button_press"
    cells: str | None = None
    data_root: Path = Path("data/demos")
    out: Path = Path("runs/ablate")
    results: Path | None = None
    existing: tuple[str, ...] = ()
    steps: int | None = None
    episodes: int = 20
    seed: int = 100_000
    max_seconds: float | None = None
    videos: int = 1
    force: bool = False
    control: Annotated[ControllerArgs, Flat] = ControllerArgs()

    def __post_init__(self):
        if self.table not in TABLES:
            raise ValueError(f"unknown table {self.table!r}; tables: {', '.join(TABLES)}")
        unknown = [c for c in self.cell_tuple if c not in CELLS]
        if unknown:
            raise ValueError(f"--cells: unknown {unknown}; cells: {', '.join(CELLS)}")
        if not self.task_tuple:
            raise ValueError("--tasks must name at least one scene")
        self.existing_runs  # noqa: B018  (validates the entries)

    @property
    def task_tuple(self) -> tuple[str, ...]:
        return tuple(t.strip() for t in self.tasks.split(",") if t.strip())

    @property
    def cell_tuple(self) -> tuple[str, ...]:
        if self.cells is None:
            return TABLES.get(self.table, ())
        return tuple(c.strip() for c in self.cells.split(",") if c.strip())

    @property
    def results_path(self) -> Path:
        return self.results or REPO_ROOT / "docs" / "results" / f"{self.table}.json"

    @property
    def existing_runs(self) -> dict[tuple[str, str], Path]:
        out = {}
        for entry in self.existing:
            key, sep, run = entry.partition("=")
            task, colon, cell = key.partition(":")
            if not (sep and colon and task and cell and run):
                raise ValueError(f"--existing {entry!r}: expected TASK:CELL=RUN")
            if cell not in CELLS:
                raise ValueError(f"--existing {entry!r}: unknown cell {cell!r}")
            out[(task, cell)] = Path(run)
        return out


def train_config(cfg: AblateConfig, task: str, cell: str) -> train_skill.TrainSkillConfig:
    """The train_skill config of one cell (the preset's, the cell's changes, this table's paths)."""
    frozen, e2e = TRAIN_PRESETS[cfg.preset]
    overrides = dict(CELLS[cell])
    base = train_skill.get_config(e2e if overrides.get("train_backbone") else frozen)
    if cfg.preset == "cpu" and overrides.get("backbone") in ("resnet18", "dinov2"):
        overrides.setdefault("image_size", base.image_size or CPU_FROZEN_IMAGE_SIZE)
    train = base.train if cfg.steps is None else dataclasses.replace(base.train, steps=cfg.steps)
    if cfg.preset == "smoke":  # every pass of the loop once, in seconds
        train = dataclasses.replace(train, val_every=train.steps, ckpt_every=train.steps)
    folder = cfg.out / task / cell
    return dataclasses.replace(
        base, **overrides, data=cfg.data_root / f"{task}_id", synthetic=False,
        runs_dir=folder / "runs", cache_dir=cfg.out / "feature_cache", name=cell, quiet=True,
        train=train,
    )  # fmt: skip


def _run_facts(run: Path) -> tuple[str, int]:
    """(training preset, steps of the newest checkpoint) of a run folder: a resumed run's
    config.json keeps its first `train.steps`, its checkpoint folders say how far it went."""
    path = run / "config.json"
    if not path.is_file():
        return "", 0
    d = json.loads(path.read_text())
    ckpts = [int(p.name) for p in (run / "checkpoints").glob("*") if p.name.isdigit()]
    return str(d.get("preset", "")), max(ckpts, default=int(d.get("train", {}).get("steps", 0)))


def _eval_json(run: Path, task: str) -> Path | None:
    # eval_skill's default place, a shipped skill's, an ablate cell folder's
    for p in (run / "eval" / task / "eval.json", run / "eval.json", run / "eval" / "eval.json"):
        if p.is_file():
            return p
    return None


def run_cell(cfg: AblateConfig, task: str, cell: str, log) -> list[SkillResult]:
    """Train (unless done) and evaluate (unless done) one cell on one task; its records."""
    existing = cfg.existing_runs.get((task, cell))
    if existing is not None:
        path = _eval_json(existing, task)
        if path is None:
            raise FileNotFoundError(f"--existing {task}:{cell}={existing}: no eval.json there")
        preset, steps = _run_facts(existing)
        return results_from_eval(path, cell, preset=preset, train_steps=steps)
    folder = cfg.out / task / cell
    eval_path = folder / "eval" / "eval.json"
    if eval_path.is_file() and not cfg.force:
        log(f"{task}/{cell}: evaluated before ({eval_path})")
    else:
        tcfg = train_config(cfg, task, cell)
        log(f"{task}/{cell}: training ({tcfg.preset}, {tcfg.train.steps} steps)")
        t0 = time.time()
        run = Path(train_skill.main(tcfg)["run_dir"])
        log(f"{task}/{cell}: trained in {time.time() - t0:.0f} s; evaluating")
        ecfg = eval_skill.EvalSkillConfig(
            run=run, task=task, split="both", episodes=cfg.episodes, seed=cfg.seed,
            out=folder / "eval", videos=cfg.videos, sheet_episodes=min(4, cfg.episodes),
            max_seconds=cfg.max_seconds, progress=False, control=cfg.control,
        )  # fmt: skip
        eval_skill.evaluate(ecfg)
    ran = json.loads(eval_path.read_text())["run"]
    preset, steps = _run_facts(Path(ran))
    return results_from_eval(eval_path, cell, preset=preset, train_steps=steps)


def main(cfg: AblateConfig, log=None) -> Path:
    """Run the table's cells; returns the results file."""
    log = log or (lambda *a: print(*a, file=sys.stderr))
    fresh: list[SkillResult] = []
    for task in cfg.task_tuple:
        for cell in cfg.cell_tuple:
            fresh += run_cell(cfg, task, cell, log)
    path = cfg.results_path
    kept: list[SkillResult] = []
    if path.is_file():
        _, old = load_results(path)
        done = {(r.cell, r.task, r.split) for r in fresh}
        kept = [r for r in old if (r.cell, r.task, r.split) not in done]
    write_results(path, cfg.table, kept + fresh, preset=cfg.preset, commit=short_commit(),
                  date=time.strftime("%Y-%m-%d"), episodes_per_split=cfg.episodes)  # fmt: skip
    log(f"wrote {path} ({len(kept) + len(fresh)} records)")
    return path


if __name__ == "__main__":
    print(main(parse(AblateConfig, description=__doc__)))
