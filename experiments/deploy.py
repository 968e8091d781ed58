"""Deploy a long-horizon instruction in the sim house: planner -> skills -> WBC -> runtime -> robot.

    python experiments/deploy.py "clean the trash in the hallway" --scene house --artifacts checkpoints
    python experiments/deploy.py "put the book on the top shelf" --artifacts checkpoints --driver stub
    python experiments/deploy.py "clean the trash in the hallway" --llm http://127.0.0.1:8000/v1 --model qwen2.5-7b-instruct

The planner (offline by default, or any OpenAI-compatible endpoint as in experiments/plan.py)
turns the instruction into skill calls grounded in the house's scene graph. Navigation is the
analytical PD skill; its base twist goes to the WBC, which runs in the runtime's control loop
(safety FSM, clamps, watchdogs) on the house's C MuJoCo model with full collisions, through the
sim driver or over loopback UDP to the Unitree stub's fake robot (`--driver stub`). The WBC is
the exported artifact under `ARTIFACTS/wbc/artifact/` (or `ARTIFACTS/wbc/`) when one exists,
else (`--wbc auto`) the in-process `wbc.controller.WholeBodyPolicyController` of the training
checkpoint behind the same loop; outcome.json and the log say which ran. Learned skills run from
`ARTIFACTS/skills/<skill>/`; a skill without one stops the run with that outcome, naming the
skill and the path it looked for.

Writes runs/deploy/<UTC timestamp>/: outcome.json (plan, per-call table, replans, detector
latches, loop timing), detectors.jsonl (the house task's find/pick/carry/place states over
time), video.mp4 (a camera tracking the robot, a few fps) and deploy.log.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

if not __package__:  # `python experiments/deploy.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tyro

from experiments.cli import Flat, parse
from skills.deploy.world import SAFETY, WorldConfig, build_world

log = logging.getLogger("deploy")
HOUSE_TASK = "-"  # the instruction that stands for the house variant's own task sentence


@dataclasses.dataclass(frozen=True)
class DeployConfig:
    """Options of one deployment (the house's own in `skills.deploy.world.WorldConfig`).

    Attributes:
      instruction: the natural-language task; "-" is the house variant's own task sentence (per
        seed, e.g. "move the green book from the bottom shelf to the middle shelf"; needs
        `--task`), for trials over seeds whose objects differ.
      scene: the world (only "house" has a scene graph and per-step detectors).
      world: the house, its driver and WBC path, the recording (flags without prefix: `--driver`,
        `--artifacts`, `--task`, ...); an empty `--task` is "shelf" if the instruction mentions a
        shelf, else "trash".
      llm: base URL of an OpenAI-compatible API ("" = offline planner).
      model: model name for --llm.
      api_key_env: environment variable with the API key for --llm.
      llm_timeout_s: per-request timeout for --llm.
      beam_width: nodes expanded per level (0 = the backend's default).
      nav_timeout_s: time budget of one navigation call [s].
      skill_timeout_s: time budget of one learned skill call [s] (the scenes' episodes are 10-16 s).
      startup_s: time allowed to stand up and enter POLICY mode [s].
      out_dir: runs go to out_dir/<timestamp>/.
    """

    instruction: tyro.conf.Positional[str]
    scene: str = "house"
    world: Annotated[WorldConfig, Flat] = WorldConfig()
    llm: str = ""
    model: str = "gpt-4o-mini"
    api_key_env: str = "OPENAI_API_KEY"
    llm_timeout_s: float = 60.0
    beam_width: int = 0
    nav_timeout_s: float = 60.0
    skill_timeout_s: float = 60.0
    startup_s: float = 5.0
    out_dir: Path = Path("runs/deploy")

    def __post_init__(self):
        if not self.instruction.strip():
            raise ValueError("the instruction is empty")
        if self.instruction.strip() == HOUSE_TASK and not self.world.task:
            raise ValueError(
                f"the instruction {HOUSE_TASK!r} (the house's own task sentence) needs --task "
                "trash|shelf"
            )
        if self.scene != "house":
            raise ValueError(
                f"--scene must be 'house' (the world with a scene graph), got {self.scene!r}"
            )
        for f in ("nav_timeout_s", "skill_timeout_s", "startup_s"):
            if not getattr(self, f) > 0:
                raise ValueError(f"--{f.replace('_', '-')} must be > 0, got {getattr(self, f)}")
        if self.beam_width < 0:
            raise ValueError(f"--beam-width must be >= 0, got {self.beam_width}")

    @property
    def house(self) -> WorldConfig:
        """`world` with its task decided."""
        task = self.world.task or ("shelf" if "shelf" in self.instruction.lower() else "trash")
        return dataclasses.replace(self.world, task=task)


def parse_args(argv: Sequence[str] | None = None) -> DeployConfig:
    return parse(DeployConfig, argv, description=__doc__)


def make_planner(cfg: DeployConfig):
    from experiments.plan import PlanExperimentConfig
    from experiments.plan import make_planner as plan_planner

    return plan_planner(
        PlanExperimentConfig(
            instruction=cfg.instruction, llm=cfg.llm, model=cfg.model,
            api_key_env=cfg.api_key_env, timeout_s=cfg.llm_timeout_s, beam_width=cfg.beam_width,
        )
    )  # fmt: skip


def run_dir(cfg: DeployConfig) -> Path:
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d-%H%M%S-%f")
    out = Path(cfg.out_dir) / stamp
    out.mkdir(parents=True, exist_ok=False)
    return out


def _logging(out: Path) -> logging.Handler:
    handler = logging.FileHandler(out / "deploy.log")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    return handler


def outcome_table(rows: Sequence[dict[str, Any]]):
    """The per-call outcome table (rich)."""
    from rich.table import Table

    table = Table(title="skill calls")
    for col in ("#", "skill", "args", "waypoint", "status", "duration [s]", "reason"):
        table.add_column(col, overflow="fold")
    for i, r in enumerate(rows):
        args = ", ".join(f"{k}={v}" for k, v in r["args"].items())
        table.add_row(str(i), r["skill"], args, str(r["waypoint"]), r["status"],
                      f"{r['duration_s']:.2f}", r["reason"])  # fmt: skip
    return table


def main(argv: Sequence[str] | None = None) -> int:
    from skills.planner.fine import SearchError
    from skills.planner.llm import LLMError
    from skills.planner.plan import PlanError
    from skills.planner.scene_graph import SceneGraphError

    try:
        cfg = parse_args(argv)
        return run(cfg)["exit_code"]
    except (SceneGraphError, PlanError, SearchError, LLMError, FileNotFoundError, ValueError) as e:
        print(f"deploy.py: {type(e).__name__}: {e}", file=sys.stderr)
        return 2


def run(cfg: DeployConfig) -> dict[str, Any]:
    """Plan and execute `cfg.instruction`; write and return the outcome (see the docstring)."""
    from rich.console import Console

    from skills.deploy.calls import (
        ArtifactSkill,
        MissingSkillArtifact,
        RecordedSkill,
        RecordingPlanner,
        SafetyStop,
        UnsupportedSkillArtifact,
        learned_skill,
    )
    from skills.deploy.robot import StartupError
    from skills.interface import SymbolicState
    from skills.navigation import NavigationConfig
    from skills.planner.executor import PlanExecutor
    from skills.registry import default_registry

    out = run_dir(cfg)
    handler = _logging(out)
    console = Console(width=None if sys.stdout.isatty() else 140)  # logs keep whole rows
    try:
        world = build_world(cfg.house, out)
        if cfg.instruction.strip() == HOUSE_TASK:
            cfg = dataclasses.replace(cfg, instruction=world.variant.task_text)
        log.info(
            "run %s: %r, house task %s, driver %s",
            out,
            cfg.instruction,
            world.task,
            cfg.world.driver,
        )
        log.info("WBC path: %s (%s)", world.wbc_path, world.wbc_source)
        start = SymbolicState(at_node=world.graph.nearest_waypoint(world.robot.base_pose()))
        planner = make_planner(cfg)
        result = planner.plan(cfg.instruction, world.graph, start=start)
        log.info("plan:\n%s", result.format())
        records, replans = [], []
        reg = default_registry()
        nav = reg.navigation_skill()

        def wrap(skill):
            return RecordedSkill(
                skill, records, world.graph.nearest_waypoint, lambda: world.robot.fault
            )

        skills = {
            n: wrap(reg.make(n, cfg=NavigationConfig(timeout_s=cfg.nav_timeout_s)))
            if n == nav else wrap(learned_skill(reg.spec(n), cfg.world.artifacts, cfg.skill_timeout_s))
            for n in reg.names
        }  # fmt: skip
        executor = PlanExecutor(
            RecordingPlanner(planner, replans, world.robot.time), world.graph, skills, world.robot
        )
        success, reason, stopped_by = False, "", None
        try:
            startup = world.robot.start(cfg.startup_s, world.hold)
            log.info("standing, POLICY mode after %.2f s", startup)
            # The hand pose of stand-up is where every demonstration started: learned skills
            # return to it before they act (`ArtifactSkill.ready_command`).
            for s in skills.values():
                if isinstance(s.skill, ArtifactSkill):
                    s.skill.ready_command = world.robot.last_command
            report = executor.execute(result.plan, start)
            success, reason = report.success, report.reason
        except (MissingSkillArtifact, UnsupportedSkillArtifact, SafetyStop, StartupError) as e:
            reason, stopped_by = str(e), type(e).__name__
        # The executor's word is what the skills reported; the task is done only when the house's
        # own detector of its last stage saw it (a grasp that ended on its signal with nothing
        # lifted, then a "place", completes the plan but not the task).
        detectors = world.recorder.summary()
        plan_completed = success
        stages = detectors["stages"]
        task_done = bool(detectors["latched"][stages[-1]]) if stages else False
        success = plan_completed and task_done
        if plan_completed and not stages:
            reason = "every call reported success; this scene has no detector to confirm the task"
        elif plan_completed and not task_done:
            reason = (
                f"every call reported success, but the {stages[-1]!r} detector never "
                "saw the task done"
            )
        log.info("%s: %s", "success" if success else "stopped", reason or "all calls succeeded")
        rows = [r.to_dict() for r in records]
        outcome = {
            "instruction": cfg.instruction,
            "scene": cfg.scene,
            "task": world.task,
            "seed": cfg.world.seed,
            "split": cfg.world.split,
            "driver": cfg.world.driver,
            "wbc": {"path": world.wbc_path, "source": world.wbc_source},
            "plan": result.plan.to_dict(),
            "planning_replans": list(result.replans),
            "calls": rows,
            "replans": replans,
            "success": success,
            "plan_completed": plan_completed,
            "reason": reason,
            "stopped_by": stopped_by,
            "detectors": detectors,
            "loop": world.robot.loop.log.summary(),
            "safety_mode": world.robot.mode.name,
            "safety_overrides": {k: v for k, v in SAFETY.items()},
            "sim_seconds": round(world.robot.time(), 3),
            "video": world.recorder.video_name,
            "run_dir": str(out),
            "exit_code": 0 if success else 1,
        }
        (out / "outcome.json").write_text(json.dumps(outcome, indent=2, default=str))
        console.print(outcome_table(rows))
        console.print(f"[bold]{'success' if success else 'stopped'}[/]: {reason}  "
                      f"(WBC: {world.wbc_path}; detectors {outcome['detectors']['latched']}; {out})")  # fmt: skip
        return outcome
    finally:
        if "world" in locals():
            world.close()
        log.removeHandler(handler)
        handler.close()


if __name__ == "__main__":
    sys.exit(main())
