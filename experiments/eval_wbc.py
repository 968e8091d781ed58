"""Evaluate a trained WBC over the fixed command grid in whole_body, decoupled and arm_only modes.

    python experiments/eval_wbc.py runs/wbc/<run>                      # the full grid
    python experiments/eval_wbc.py runs/wbc/<run> --smoke              # tiny grid (CPU, tests)
    python experiments/eval_wbc.py runs/wbc/<run> --decoupled-run runs/wbc/<decoupled run>
    python experiments/eval_wbc.py runs/wbc/<run> --json --out $OUT/eval   # on the GPU machine
    python experiments/eval_wbc.py checkpoints/wbc --orientation top_down --ee-heights 0.3,0.45,0.6 \
        --modes whole_body decoupled --out /tmp/eval_top_down   # the tabletop grasp's hand pose

Writes `eval.json`, `eval.md` (the table) and `workspace.png` (reached vs commanded EE height)
into `RUN_DIR/eval/` (or `--out`) and prints the table (or, with `--json`, the JSON). The grid and
the metric definitions are in `wbc/evaluate.py`. Without `--decoupled-run` the decoupled mode
stands its legs (zero leg actions) while the arm tracks by IK.

Argparse rather than tyro: this runs on the GPU machine, which has no tyro.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

from wbc.eval.grid import REACH_ORIENTATIONS, EvalConfig
from wbc.eval.report import markdown_table, result_to_dict, write_report
from wbc.eval.run import evaluate_run
from wbc.task import MODES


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


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path, help="a whole_body run directory of train_wbc")
    p.add_argument("--decoupled-run", type=Path, default=None, help="a decoupled-mode run")
    p.add_argument("--smoke", action="store_true", help="tiny grid (EvalConfig().smoke())")
    p.add_argument("--json", action="store_true", help="print the result JSON, not the table")
    p.add_argument("--out", type=Path, default=None, help="output folder (default RUN_DIR/eval)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--envs-per-point", type=int, default=None)
    p.add_argument(
        "--orientation",
        choices=REACH_ORIENTATIONS,
        default=None,
        help="the reach set's EE orientation (EvalConfig.reach_orientation; default pointing)",
    )
    p.add_argument(
        "--ee-heights",
        type=_heights,
        default=None,
        help="comma-separated world heights [m] of the reach targets (default: the grid's)",
    )
    p.add_argument("--modes", nargs="+", choices=MODES, default=None, help="default: all three")
    p.add_argument(
        "--arm-residual-gain",
        type=float,
        default=1.0,
        help="scale of the whole_body policy's arm residual on its IK prior (1: as trained)",
    )
    return p.parse_args(argv)


def _heights(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not comma-separated numbers: {text!r}") from None


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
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
    cfg = EvalConfig().smoke() if args.smoke else EvalConfig()
    cfg = dataclasses.replace(cfg, seed=args.seed)
    overrides = {
        "envs_per_point": args.envs_per_point,
        "reach_orientation": args.orientation,
        "ee_heights": args.ee_heights,
        "modes": tuple(args.modes) if args.modes else None,
    }
    try:
        cfg = dataclasses.replace(cfg, **{k: v for k, v in overrides.items() if v is not None})
        result = evaluate_run(
            args.run_dir,
            cfg,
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
