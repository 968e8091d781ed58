"""Evaluate a trained WBC over the fixed command grid in whole_body, decoupled and arm_only modes.

    python experiments/eval_wbc.py runs/wbc/<run>                      # the full grid
    python experiments/eval_wbc.py runs/wbc/<run> --preset smoke       # tiny grid (CPU, tests)
    python experiments/eval_wbc.py runs/wbc/<run> --decoupled-run runs/wbc/<decoupled run>
    python experiments/eval_wbc.py runs/wbc/<run> --json --out $OUT/eval   # on the GPU machine
    python experiments/eval_wbc.py checkpoints/wbc --reach-orientation top_down \
        --ee-heights 0.3,0.45,0.6 --modes whole_body decoupled --out /tmp/eval_top_down
        # the tabletop grasp's hand pose

Writes `eval.json`, `eval.md` (the table) and `workspace.png` (reached vs commanded EE height)
into `RUN_DIR/eval/` (or `--out`) and prints the table (or, with `--json`, the JSON). The grid
flags (`--ee-heights --modes --envs-per-point --seed ...`) are `wbc.evaluate.EvalConfig`'s fields,
with the metric definitions in `wbc/evaluate.py`; `--preset smoke` starts them from
`EvalConfig().smoke()`. Without `--decoupled-run` the decoupled mode stands its legs (zero leg
actions) while the arm tracks by IK.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Annotated, Literal

if not __package__:  # `python experiments/eval_wbc.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tyro

from experiments.cli import Flat, parse_with_preset
from wbc.eval.grid import EvalConfig
from wbc.eval.report import markdown_table, result_to_dict, write_report
from wbc.eval.run import evaluate_run


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).resolve().parent,
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout.strip() or None


@dataclasses.dataclass(frozen=True)
class Args:
    """Command line of eval_wbc.

    Attributes:
      run_dir: a whole_body run directory of train_wbc (or the shipped checkpoints/wbc).
      preset: the grid's defaults: "default" (the reported evaluation) or "smoke" (tiny); read
        before the grid flags.
      decoupled_run: a decoupled-mode run for the decoupled mode (None: legs stand).
      json: print the result JSON, not the table.
      out: output folder (None: RUN_DIR/eval).
      arm_residual_gain: scale of the whole_body policy's arm residual on its IK prior (1: as
        trained).
      grid: the evaluation grid and rollout settings.
    """

    run_dir: tyro.conf.Positional[Path]
    preset: Literal["default", "smoke"] = "default"
    decoupled_run: Path | None = None
    json: bool = False
    out: Path | None = None
    arm_residual_gain: float = 1.0
    grid: Annotated[EvalConfig, Flat] = EvalConfig()


PRESETS = {
    "default": lambda: Args(run_dir=tyro.MISSING),
    "smoke": lambda: Args(run_dir=tyro.MISSING, grid=EvalConfig().smoke()),
}


def parse_args(argv: list[str] | None = None) -> Args:
    return parse_with_preset(Args, PRESETS, argv, description=__doc__)


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
    except ValueError as e:  # EvalConfig's own checks
        print(f"error: {e}", file=sys.stderr)
        return 2
    for name, d in (("RUN_DIR", args.run_dir), ("--decoupled-run", args.decoupled_run)):
        if d is None:
            continue
        if not d.is_dir():
            print(f"error: {name} {d} is not a directory", file=sys.stderr)
            return 2
        if not (d / "config.json").exists() or not (d / "checkpoints").is_dir():
            print(
                f"error: {name} {d} is not a train_wbc run directory "
                "(needs config.json and checkpoints/)",
                file=sys.stderr,
            )
            return 2
    try:
        result = evaluate_run(
            args.run_dir,
            args.grid,
            decoupled_run=args.decoupled_run,
            arm_residual_gain=args.arm_residual_gain,
        )
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    result = dataclasses.replace(
        result,
        meta=dict(result.meta)
        | {
            "git_commit": _git_commit(),
            "command": " ".join(["eval_wbc.py", *(argv or sys.argv[1:])]),
        },
    )
    paths = write_report(result, args.out or args.run_dir / "eval")
    if args.json:
        print(json.dumps(result_to_dict(result), indent=2))
    else:
        print(markdown_table(result))
        print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
