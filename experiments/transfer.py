"""Closed-loop transfer check: does a WBC trained under cheap MJX physics keep its behaviour in
accurate C MuJoCo (MuJoCo's default solver, 2 ms, full collisions)?

    python experiments/transfer.py checkpoints/wbc                  # cpu preset: minutes
    python experiments/transfer.py checkpoints/wbc --preset full    # the recorded eval's grid
    python experiments/transfer.py runs/wbc/<run> --out /tmp/transfer

The policy runs through the deploy step (`wbc.controller.WholeBodyPolicyController`) on the
evaluation grid with its pushes (`wbc.eval.grid`); each C MuJoCo episode starts from the reset
draw, command and push of its MJX twin (`wbc.eval.transfer`). MJX side (`--mjx`): "run" rolls
the same grid in MJX in this process (the cpu preset: a 7-point grid); "recorded" reads
`RUN/eval/eval.json` (`experiments/eval_wbc.py`) and takes its grid. The holds are
`experiments/hold_targets.py`'s (world targets, zero twist): "standing" holds the walk set's EE
pose, "grasp" the top-down grasp heights; each runs in the reference physics and, as the
baseline, where hold_targets.py holds by default (the scenes' C MuJoCo: full collisions, the
scenes' 50 / 20 solver, 5 ms).

Passes when the C MuJoCo medians of EE position, vx and yaw-rate error are within `--tolerance`
(1.25) x MJX's, no episode falls (pushed or not), and every hold set keeps its median world EE
error within the tolerance of its baseline without a fall. Writes `transfer.json` and
`transfer.md` into `--out` (default RUN/transfer), prints the table; exit status 0 on a pass,
1 on a fail, 2 on bad input.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Annotated, Literal

if not __package__:  # `python experiments/transfer.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tyro

from experiments.cli import Flat, parse_with_preset
from wbc.eval.grid import EvalConfig
from wbc.eval.transfer import ReferencePhysics

HOLD_HEIGHTS = (0.3, 0.45, 0.6)  # hold_targets.py's grasp (table) heights [m]


@dataclasses.dataclass(frozen=True)
class Args:
    """Command line of the transfer check.

    Attributes:
      run_dir: a whole_body train_wbc run folder or the shipped checkpoints/wbc.
      preset: "cpu" (a 7-point grid rolled in MJX here, 3 grasp holds: minutes on 2 cores) or
        "full" (the recorded eval's grid and numbers, 18 grasp holds); read before other flags.
      mjx: where the MJX numbers come from: "run" (roll `grid` in MJX now) or "recorded"
        (`RUN/eval/eval.json`; its grid replaces `grid`).
      tolerance: the largest C MuJoCo / MJX ratio of a gated median.
      arm_residual_gain: the policy's arm residual scale (1: as trained).
      holds: also run the standing and grasp holds.
      hold_distances: grasp hold distances ahead of the arm base [m].
      hold_yaws: grasp hold directions [rad].
      out: output folder (None: RUN/transfer).
      physics: the reference C MuJoCo settings.
      grid: the evaluation grid (with `--mjx run`).
    """

    run_dir: tyro.conf.Positional[Path]
    preset: Literal["cpu", "full"] = "cpu"
    mjx: Literal["run", "recorded"] = "run"
    tolerance: float = 1.25
    arm_residual_gain: float = 1.0
    holds: bool = True
    hold_distances: tuple[float, ...] = (0.45,)
    hold_yaws: tuple[float, ...] = (0.0,)
    out: Path | None = None
    physics: ReferencePhysics = ReferencePhysics()
    grid: Annotated[EvalConfig, Flat] = EvalConfig()

    def __post_init__(self):
        if not self.tolerance >= 1.0:
            raise ValueError(f"--tolerance {self.tolerance} must be >= 1")


def cpu_grid() -> EvalConfig:
    """Ground-to-top reach targets and four walk twists, the eval's 6 s timing, with pushes."""
    return EvalConfig(
        ee_heights=(0.2, 0.6, 1.0),
        ee_distances=(0.55,),
        ee_yaws=(0.0,),
        vx=(0.3, 0.6),
        vy=(0.0,),
        yaw_rate=(0.0, 0.8),
        envs_per_point=1,
        modes=("whole_body",),
    )


PRESETS = {
    "cpu": lambda: Args(run_dir=tyro.MISSING, grid=cpu_grid()),
    "full": lambda: Args(
        run_dir=tyro.MISSING,
        mjx="recorded",
        hold_distances=(0.45, 0.65),
        hold_yaws=(-0.6, 0.0, 0.6),
    ),
}


def parse_args(argv: list[str] | None = None) -> Args:
    return parse_with_preset(Args, PRESETS, argv, description=__doc__, default_preset="cpu")


def mjx_side(args: Args, label: str):
    """(grid, MJX whole_body `ModeResult`, its backend, where it came from)."""
    import jax

    from wbc.eval.report import load_result
    from wbc.eval.run import evaluate_run

    if args.mjx == "recorded":
        path = args.run_dir / "eval" / "eval.json"
        rec = load_result(path)
        gain = float(rec.meta.get("arm_residual_gain", 1.0))
        if gain != args.arm_residual_gain:
            raise ValueError(
                f"{path} was evaluated with arm_residual_gain {gain}, not {args.arm_residual_gain}"
            )
        grid = dataclasses.replace(rec.config, modes=("whole_body",))
        source = f"recorded: {path} ({rec.meta.get('device', '?')}, {rec.meta.get('date', '?')})"
        return grid, rec.mode("whole_body"), str(rec.meta.get("jax_backend", "cpu")), source
    grid = dataclasses.replace(args.grid, modes=("whole_body",))
    res = evaluate_run(args.run_dir, grid, arm_residual_gain=args.arm_residual_gain)
    backend = jax.default_backend()
    return grid, res.mode("whole_body"), backend, f"run here ({backend})"


def hold_set(controller, model, targets, rotation, grid: EvalConfig) -> dict:
    """`hold_targets.py`'s holds of command-frame `targets` in `model`, summarised."""
    from experiments.hold_targets import hold_one, summary

    results = [
        hold_one(model, controller, controller.command_cfg, rotation(t), t, grid.episode_seconds,
                 grid.measure_seconds)
        for t in targets
    ]  # fmt: skip
    return summary(results) | {"per_target": [dataclasses.asdict(r) for r in results]}


def run_holds(args: Args, controller, physics, grid: EvalConfig) -> dict:
    """Standing and grasp holds under the reference physics and under hold_targets.py's own
    default physics (the baseline whose numbers they must keep)."""
    import numpy as np

    from experiments.hold_targets import target_rotation
    from wbc.eval.grid import reach_targets
    from wbc.eval.transfer import compare_holds
    from wbc.task.env import WholeBodyEnv

    task = controller.cfg
    env = WholeBodyEnv(task)
    hold_grid = dataclasses.replace(
        grid, ee_heights=HOLD_HEIGHTS, ee_distances=args.hold_distances, ee_yaws=args.hold_yaws
    )
    sets = {
        "standing": ([np.asarray(grid.walk_ee_pos)], "pointing"),
        "grasp": ([np.asarray(t) for t in reach_targets(hold_grid, task.command.frame_height)],
                  "top_down"),
    }  # fmt: skip
    out = {}
    for name, (targets, orientation) in sets.items():

        def rotation(t, o=orientation):
            return target_rotation(env, t, o)

        base = hold_set(controller, ReferencePhysics.scenes().build(task), targets,
                        rotation, grid)  # fmt: skip
        ref = hold_set(controller, physics.build(task), targets, rotation, grid)
        out[name] = {"orientation": orientation, "baseline": base, "mujoco": ref,
                     **compare_holds(base, ref, args.tolerance)}  # fmt: skip
    return out


def _cell(x, digits: int) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def markdown(result: dict) -> str:
    """The verdict as a markdown table (medians; ratio = C MuJoCo / MJX or / baseline)."""
    lines = [
        f"Transfer check of `{result['run_dir']}` (iteration {result['step']}): "
        f"**{'PASS' if result['pass'] else 'FAIL'}** (tolerance {result['tolerance']:g}x). "
        f"MJX: {result['mjx_source']}. C MuJoCo: {result['physics_text']}.",
        "",
        "| metric | MJX | C MuJoCo | ratio (median / p90) | pass |",
        "|---|---|---|---|---|",
    ]
    units = {"ee_pos_err_cm": ("EE position error [cm]", 2), "vx_err": ("vx error [m/s]", 3),
             "yaw_rate_err": ("yaw-rate error [rad/s]", 3)}  # fmt: skip
    checks = result["grid"]["checks"]
    for key, (name, d) in units.items():
        c = checks[key]
        lines.append(
            f"| {name} | {_cell(c['mjx'], d)} | {_cell(c['mujoco'], d)} | "
            f"{_cell(c['ratio'], 2)} / {_cell(c['ratio_p90'], 2)} | {'yes' if c['pass'] else 'NO'} |"
        )
    for key, name in (("fall_rate", "falls"), ("fall_rate_pushed", "falls, pushed")):
        c = checks[key]
        pct = [None if v is None else 100 * v for v in (c["mjx"], c["mujoco"])]
        lines.append(f"| {name} [%] | {_cell(pct[0], 1)} | {_cell(pct[1], 1)} | | "
                     f"{'yes' if c['pass'] else 'NO'} |")  # fmt: skip
    for name, h in result.get("holds", {}).items():
        for key, label in (("ee_err_cm", "world EE error"), ("sway_cm", "sway"),
                           ("base_drift_cm", "base drift")):  # fmt: skip
            gated = key == "ee_err_cm"
            lines.append(
                f"| {name} hold ({h['orientation']}, {h['baseline']['targets']}): {label} [cm], "
                f"baseline = hold_targets.py's physics | {h['baseline'][key]['median']:.2f} | "
                f"{h['mujoco'][key]['median']:.2f} | {h['ratios'][key]:.2f} | "
                f"{('yes' if h['ee_pass'] else 'NO') if gated else 'not gated'} |"
            )
        lines.append(f"| {name} hold: falls | {h['falls']['base']} | {h['falls']['mujoco']} | | "
                     f"{'yes' if h['falls_pass'] else 'NO'} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def run(args: Args, argv: list[str] | None) -> dict:
    import jax
    import mujoco

    from wbc.controller import WholeBodyPolicyController
    from wbc.eval.report import result_to_dict
    from wbc.eval.stats import EvalResult
    from wbc.eval.transfer import compare, reference_eval
    from wbc.export.artifact import git_commit

    t0 = time.time()
    physics = args.physics
    controller = WholeBodyPolicyController(args.run_dir, arm_residual_gain=args.arm_residual_gain)
    physics.build(controller.cfg)  # a bad timestep fails here, before any rollout
    label = f"policy {args.run_dir.name} (deploy step, C MuJoCo)"
    grid, mjx_mode, backend, source = mjx_side(args, label)
    ref = reference_eval(controller.cfg, controller, grid, physics, backend=backend, label=label)
    modes = result_to_dict(EvalResult(config=grid, modes=(mjx_mode, ref)))
    result = {
        "run_dir": str(args.run_dir),
        "step": controller_step(args.run_dir),
        "pass": False,
        "tolerance": args.tolerance,
        "mjx_source": source,
        "physics": dataclasses.asdict(physics),
        "physics_text": f"{physics.solver} solver, {1e3 * physics.timestep:g} ms, "
        f"{physics.collisions} collisions, mujoco {mujoco.__version__}",
        "grid_config": modes["config"],
        "mjx": modes["modes"][0],
        "mujoco": modes["modes"][1],
        "grid": compare(mjx_mode, ref, args.tolerance),
    }
    if args.holds:
        result["holds"] = run_holds(args, controller, physics, grid)
    result["pass"] = result["grid"]["pass"] and all(
        h["pass"] for h in result.get("holds", {}).values()
    )
    result["meta"] = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "git_commit": git_commit(),
        "jax": jax.__version__,
        "jax_backend": jax.default_backend(),
        "command": " ".join(["transfer.py", *(sys.argv[1:] if argv is None else argv)]),
        "wall_s": time.time() - t0,
    }
    return result


def controller_step(run_dir: Path) -> int:
    from wbc.checkpoint import load_policy

    return int(load_policy(run_dir).step)


def finite(x):
    """JSON-safe: NaN and inf (an undefined ratio) -> None."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite(v) for v in x]
    return x


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
        if not (args.run_dir / "config.json").exists():
            raise FileNotFoundError(
                f"{args.run_dir} is not a train_wbc run folder (no config.json)"
            )
        result = run(args, argv)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = args.out or args.run_dir / "transfer"
    out.mkdir(parents=True, exist_ok=True)
    (out / "transfer.json").write_text(json.dumps(finite(result), indent=2, allow_nan=False) + "\n")
    table = markdown(result)
    (out / "transfer.md").write_text(table)
    print(table + f"wrote {out / 'transfer.json'}, {out / 'transfer.md'}")
    return 0 if result["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
