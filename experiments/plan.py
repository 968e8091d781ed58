"""Plan an instruction on a scene graph with WildLMa-Planner; print the plan and the search trace.

    python experiments/plan.py "clean the trash in the hallway"                 # offline, sample home
    python experiments/plan.py "clean the trash in the hallway" --graph scene.json
    python experiments/plan.py "rearrange the shelf: put the book and the toy car from the living room bookshelf onto the office shelf"
    python experiments/plan.py "bring me something to drink" --llm http://127.0.0.1:8000/v1 --model qwen2.5-7b-instruct --beam-width 2
    python experiments/plan.py "clean the trash in the hallway" --json          # the plan as JSON
    python experiments/plan.py "clean the trash in the hallway" --simulate --start hallway/entrance

Without --llm the offline planner runs (rule grammar + all-MiniLM-L6-v2 node scoring, no network).
With --llm URL an OpenAI-compatible chat-completions server decomposes the instruction
(chain-of-thought prompt) and scores the nodes; the API key is read from $OPENAI_API_KEY (or
--api-key-env). The trace lists, per task query and per level of the hierarchy, every node scored
and its score; `*` marks expanded nodes. --simulate then executes the plan on a kinematic base:
navigation is the real PD skill along the graph's edges; the manipulation skills are stand-ins
that succeed at once (no learned policy is loaded), so only the navigation outcomes are meaningful.

Expected (offline, sample home graph): navigate @ hallway/middle, pick(trash), navigate @
kitchen/bin, place(trash, trash bin).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path

if not __package__:  # `python experiments/plan.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tyro

from experiments.cli import parse
from skills.interface import KinematicBase, SymbolicState
from skills.planner.executor import PlanExecutor
from skills.planner.fine import SearchError
from skills.planner.llm import LLMError
from skills.planner.openai_client import OpenAICompatibleClient, OpenAIConfig
from skills.planner.plan import PlanError
from skills.planner.planner import Planner, llm_planner, offline_planner
from skills.planner.samples import sample_graph_path
from skills.planner.scene_graph import SceneGraph, SceneGraphError
from skills.registry import default_registry


@dataclasses.dataclass(frozen=True)
class PlanExperimentConfig:
    """Options of one planning run.

    Attributes:
      instruction: the natural-language task.
      graph: scene-graph JSON path ("" = the sample home graph).
      llm: base URL of an OpenAI-compatible API ("" = offline planner).
      model: model name for --llm.
      api_key_env: environment variable with the API key for --llm.
      timeout_s: per-request timeout for --llm.
      beam_width: nodes expanded per level (0 = the backend's default).
      start: waypoint the robot starts at ("" = unknown; the plan starts with a navigation).
      json: print the plan and trace as JSON.
      simulate: execute on a kinematic base (navigation real, manipulation stand-ins).
    """

    instruction: tyro.conf.Positional[str]
    graph: str = ""
    llm: str = ""
    model: str = "gpt-4o-mini"
    api_key_env: str = "OPENAI_API_KEY"
    timeout_s: float = 60.0
    beam_width: int = 0
    start: str = ""
    json: bool = False
    simulate: bool = False

    def __post_init__(self):
        if not self.instruction.strip():
            raise ValueError("the instruction is empty")
        if self.beam_width < 0:
            raise ValueError(f"beam_width must be >= 0, got {self.beam_width}")
        if self.simulate and not self.start:
            raise ValueError("--simulate needs --start <waypoint id> (where the robot stands)")


def parse_args(argv: Sequence[str] | None = None) -> PlanExperimentConfig:
    return parse(PlanExperimentConfig, argv, description=__doc__)


def make_planner(cfg: PlanExperimentConfig) -> Planner:
    if cfg.llm:
        client = OpenAICompatibleClient(
            OpenAIConfig(
                base_url=cfg.llm,
                model=cfg.model,
                api_key_env=cfg.api_key_env,
                timeout_s=cfg.timeout_s,
            )
        )
        return llm_planner(client, beam_width=cfg.beam_width or 1)
    return offline_planner(beam_width=cfg.beam_width or 1)


def _stand_in(spec):
    """A manipulation stand-in for --simulate: holds still and signals 'end' at once."""
    import numpy as np

    from skills.learned import LearnedSkill
    from wbc.command import COMMAND_SIZE

    grip = 1.0 if spec.name == "pick" else 0.0

    def policy(obs, texts):
        a = np.zeros((1, COMMAND_SIZE), np.float32)
        a[0, 3:7] = (0.45, 0.0, 0.25, 1.0)
        a[0, 10] = grip
        return a, np.ones(1, np.float32)

    return LearnedSkill(spec, policy, should_stop=lambda p: p > 0.5)


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return run(parse_args(argv))
    except (SceneGraphError, PlanError, SearchError, LLMError, FileNotFoundError, ValueError) as e:
        print(f"plan.py: {type(e).__name__}: {e}", file=sys.stderr)
        return 2


def run(cfg: PlanExperimentConfig) -> int:
    """Plan (and optionally simulate) `cfg.instruction`; print the result."""
    graph = SceneGraph.load(cfg.graph or sample_graph_path("home"))
    if cfg.start and not graph.is_waypoint(cfg.start):
        raise ValueError(f"--start {cfg.start!r} is not a waypoint of the graph")
    start = SymbolicState(cfg.start or None)
    planner = make_planner(cfg)
    result = planner.plan(cfg.instruction, graph, start=start)
    report = None
    if cfg.simulate:
        reg = default_registry()
        skills = {
            n: reg.make(n) if n == reg.navigation_skill() else _stand_in(reg.spec(n))
            for n in reg.names
        }
        robot = KinematicBase(graph.waypoint(cfg.start).pose)
        report = PlanExecutor(planner, graph, skills, robot).execute(result.plan, start)
    if cfg.json:
        out = {
            "plan": result.plan.to_dict(),
            "reasoning": result.reasoning,
            "searches": [
                {
                    "query": s.query,
                    "node": s.node,
                    "score": s.score,
                    "levels": [
                        {
                            "depth": lv.depth,
                            "scored": [list(x) for x in lv.scored],
                            "expanded": list(lv.expanded),
                        }
                        for lv in s.levels
                    ],
                }
                for s in result.searches
            ],
        }
        if report is not None:
            out["simulation"] = {
                "success": report.success,
                "reason": report.reason,
                "steps": [
                    {
                        "call": str(s.call),
                        "status": s.outcome.status.value,
                        "reason": s.outcome.reason,
                        "duration_s": s.outcome.duration_s,
                    }
                    for s in report.steps
                ],
            }
        print(json.dumps(out, indent=2))
    else:
        print(result.format())
        if report is not None:
            print("simulation (navigation real, manipulation stand-ins):")
            print(report.format())
    return 0 if report is None or report.success else 1


if __name__ == "__main__":
    sys.exit(main())
