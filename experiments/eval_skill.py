"""Closed-loop evaluation of a trained skill: the policy drives the robot through the WBC in C MuJoCo.

    python experiments/eval_skill.py runs/skill/<run> --task tabletop_grasp --split id --episodes 20
    python experiments/eval_skill.py checkpoints/skills/tabletop_grasp --split both --episodes 20

Each episode builds a scene variant (seeds `--seed`, `--seed + 1`, ...; checked disjoint from the
training demonstrations' seeds), settles the robot as collection does, then steps the skill at the
demonstrations' frame rate (`skills.eval.rollout.run_closed_loop`): head and wrist cameras at the
demonstrations' image size, the planner's object words as the text, temporal ensembling and the
end rule of the policy's chunk spec, its commands through the same low-level controller as the
demonstrations (`--controller`, default the shipped WBC with the collection arm gain). The
scene's detector judges success. Writes to `--out` (default `<run>/eval/<task>`): `eval.json`
(per split: success rate with a 95 % Wilson interval, median completion time, end reasons, false
early stops, end-signal timeliness, and for picks the hand's offset from the target at the first
gripper close; per episode), `EVAL.md`, `contact_sheet_<split>.png` and
`videos/<split>_<seed>.mp4` for the first `--videos` episodes. JSON is also the last stdout line.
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

if not __package__:  # `python experiments/eval_skill.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tyro  # noqa: E402

from experiments.cli import ControllerArgs, Flat, parse  # noqa: E402


@dataclasses.dataclass(frozen=True)
class EvalSkillConfig:
    """One closed-loop evaluation.

    Attributes:
      run: a `train_skill.py` run folder (or a shipped `checkpoints/skills/<task>/`).
      task: scene (default: the task of the run's demonstrations).
      split: "id", "ood" or "both".
      episodes: episodes per split.
      seed: seed of the first episode (must not be a demonstration seed).
      step: checkpoint step (default newest).
      out: output folder (default `<run>/eval/<task>`).
      videos: episodes per split written as mp4.
      sheet_episodes: episodes per split in the contact sheet.
      image_size: rendered camera side (default: the demonstrations').
      policy_hz: decision rate (default: the demonstrations' frame rate).
      max_seconds: time limit per episode (default: the scene's).
      allow_demo_seeds: evaluate on the demonstrations' own scenes (an overfitting check, not
        a success rate).
      ensemble_coeff: override the policy's temporal-ensembling coefficient m (ACT's weights
        exp(-m i), i = 0 the oldest prediction; negative favours newer ones).
      no_ensemble: execute chunks without ensembling, `action_steps` actions per query.
      action_steps: actions executed per query with `--no-ensemble` (default the policy's).
      progress: show a progress bar.
      control: the low-level controller (as for collection).
    """

    run: tyro.conf.Positional[Path]
    task: str | None = None
    split: Literal["id", "ood", "both"] = "id"
    episodes: int = 20
    seed: int = 100_000
    step: int | None = None
    out: Path | None = None
    videos: int = 2
    sheet_episodes: int = 4
    image_size: int | None = None
    policy_hz: float | None = None
    max_seconds: float | None = None
    allow_demo_seeds: bool = False
    ensemble_coeff: float | None = None
    no_ensemble: bool = False
    action_steps: int | None = None
    progress: bool = True
    control: Annotated[ControllerArgs, Flat] = ControllerArgs()

    def __post_init__(self):
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")
        if self.videos < 0 or self.sheet_episodes < 0:
            raise ValueError("--videos and --sheet-episodes must be >= 0")
        if self.no_ensemble and self.ensemble_coeff is not None:
            raise ValueError("--no-ensemble and --ensemble-coeff exclude each other")
        if self.action_steps is not None and not self.no_ensemble:
            raise ValueError(
                "--action-steps applies with --no-ensemble (ensembling acts every step)"
            )
        if self.action_steps is not None and self.action_steps < 1:
            raise ValueError(f"--action-steps must be >= 1, got {self.action_steps}")

    def chunk_spec(self, spec):
        """The policy's `ChunkSpec` with this evaluation's overrides."""
        if self.no_ensemble:  # default: the policy's own steps, or the whole chunk (LeRobot's)
            steps = self.action_steps or (
                spec.action_steps if spec.ensemble_coeff is None else spec.chunk_size
            )
            return dataclasses.replace(spec, ensemble_coeff=None, action_steps=steps)
        if self.ensemble_coeff is not None:
            return dataclasses.replace(spec, ensemble_coeff=self.ensemble_coeff, action_steps=1)
        return spec

    @property
    def splits(self) -> tuple[str, ...]:
        return ("id", "ood") if self.split == "both" else (self.split,)


@dataclasses.dataclass(frozen=True)
class DemoFacts:
    """What the evaluation must copy from the training demonstrations."""

    task: str | None
    image_size: int | None
    fps: float | None
    seeds: frozenset[tuple[str, int]]


def demo_facts(run: Path) -> DemoFacts:
    """Task, image size, frame rate and (split, seed)s of the run's training data, read from its
    `config.json` data folder (empty facts where the folder is gone, e.g. a shipped skill: its
    `demos.json` holds them instead)."""
    shipped = run / "demos.json"
    if shipped.is_file():
        d = json.loads(shipped.read_text())
        seeds = frozenset((s, int(x)) for s, x in d.get("seeds", []))
        return DemoFacts(d.get("task"), d.get("image_size"), d.get("fps"), seeds)
    cfg_path = run / "config.json"
    data = json.loads(cfg_path.read_text()).get("data") if cfg_path.is_file() else None
    if not data or not Path(data).is_dir():
        return DemoFacts(None, None, None, frozenset())
    from skills.data.dataset import episode_paths
    from skills.data.episodes import read_episode

    paths = episode_paths(Path(data))
    first = read_episode(paths[0])
    seeds = set()
    for p in paths:
        ep = read_episode(p, images=False)
        seeds.add((ep.split, int(ep.seed)))
    size = first.images[first.cameras[0]].shape[1] if first.cameras else None
    return DemoFacts(first.task, size, float(first.fps), frozenset(seeds))


def evaluate(cfg: EvalSkillConfig) -> dict[str, Any]:
    """Run the evaluation; returns the summary written to eval.json."""
    import imageio.v3 as iio
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from envs.render import CameraConfig, CameraRenderer
    from envs.scenes import SCENES, make_scene
    from skills.act.policy import SkillRunner, load_policy
    from skills.data.proprio import is_privileged
    from skills.eval.media import contact_sheet, require_video_writer, write_video
    from skills.eval.rollout import ClosedLoopConfig, run_closed_loop
    from skills.eval.stats import markdown_table, summarize

    if cfg.videos:
        require_video_writer("--videos")
    run = Path(cfg.run)
    facts = demo_facts(run)
    task = cfg.task or facts.task
    if task is None:
        raise ValueError(f"{run}: no demonstrations recorded with the run; give --task")
    if task not in SCENES:
        raise ValueError(f"unknown task {task!r}; scenes: {', '.join(SCENES)}")
    policy = load_policy(run, step=cfg.step)
    size = cfg.image_size or facts.image_size or 224
    policy_hz = cfg.policy_hz or getattr(policy, "fps", None) or facts.fps or 25.0
    loop_cfg = ClosedLoopConfig(
        policy_hz=policy_hz, max_seconds=cfg.max_seconds,
        privileged_target=is_privileged(policy.spec.proprio),
    )  # fmt: skip
    spec = cfg.chunk_spec(policy.cfg.chunk_spec())
    out = Path(cfg.out) if cfg.out else run / "eval" / task
    out.mkdir(parents=True, exist_ok=True)
    scene = make_scene(task)
    controller = cfg.control.make(demo=True)
    cam_cfg = CameraConfig(width=size, height=size, rate_hz=policy_hz)

    results: dict[str, Any] = {
        "run": str(run),
        "task": task,
        "controller": cfg.control.controller,
        "arm_residual_gain": cfg.control.gain(demo=True),
        "image_size": size,
        "policy_hz": policy_hz,
        "chunking": dataclasses.asdict(spec),
        "splits": {},
        "episodes": {},
    }
    t0 = time.perf_counter()
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("success {task.fields[rate]}"))  # fmt: skip
    with Progress(*columns, disable=not cfg.progress) as bar:
        for split in cfg.splits:
            seeds = [cfg.seed + i for i in range(cfg.episodes)]
            clash = sorted(s for s in seeds if (split, s) in facts.seeds)
            if clash and not cfg.allow_demo_seeds:
                raise ValueError(
                    f"seeds {clash[:5]} of split {split!r} are training demonstrations of {run}; "
                    "choose --seed outside them"
                )
            job = bar.add_task(f"{task} {split}", total=len(seeds), rate="-")
            episodes, sheet_rows = [], []
            for i, seed in enumerate(seeds):
                variant = scene.sample(seed, split)
                model, data = scene.build(variant)
                keep = i < max(cfg.videos, cfg.sheet_episodes)
                runner = SkillRunner(policy, scene.task_texts(variant), spec)
                with CameraRenderer(model, cam_cfg) as renderer:
                    ep = run_closed_loop(
                        scene, variant, model, data, controller, runner, renderer,
                        dataclasses.replace(loop_cfg, record_frames=keep),
                    )  # fmt: skip
                episodes.append(ep)
                if keep and ep.frames:
                    frames = {c: ep.frames[c] for c in policy.cfg.cameras}
                    if i < cfg.videos:
                        write_video(out / "videos" / f"{split}_{seed}.mp4", frames, policy_hz)
                    if i < cfg.sheet_episodes:
                        sheet_rows.append((frames, ep.success))
                wins = sum(e.success for e in episodes)
                bar.update(job, advance=1, rate=f"{wins}/{len(episodes)}")
            if sheet_rows:
                iio.imwrite(out / f"contact_sheet_{split}.png", contact_sheet(sheet_rows))
            results["splits"][split] = summarize(episodes)
            results["episodes"][split] = [e.to_json() for e in episodes]
    results["wall_s"] = round(time.perf_counter() - t0, 1)
    (out / "eval.json").write_text(json.dumps(results, indent=1))
    title = f"{task}: {run.name} closed loop ({cfg.episodes} episodes per split)"
    (out / "EVAL.md").write_text(markdown_table(results["splits"], title))
    return results


def main(argv: list[str] | None = None) -> dict[str, Any]:
    cfg = parse(EvalSkillConfig, argv, description=__doc__)
    results = evaluate(cfg)
    for split, s in results["splits"].items():
        print(f"{results['task']} {split}: success {s['successes']}/{s['episodes']} "
              f"({s['success_rate']:.0%}, 95% CI {s['success_ci95'][0]:.2f}-"
              f"{s['success_ci95'][1]:.2f})  end reasons {s['end_reasons']}  "
              f"false early stops {s['false_early_stops']}")  # fmt: skip
    print(json.dumps({k: v for k, v in results.items() if k != "episodes"}))
    return results


if __name__ == "__main__":
    main()
