"""Runtime benchmarks of the exported WBC: step latency on one CPU core, parity, sim2sim.

    python experiments/bench_runtime.py [--preset cpu|full] [--artifact DIR] [--out FILE]

- latency: the exported step (`runtime.Function`, batch 1, host arrays in and out, as the loop
  calls it) and the whole `ArtifactPolicy` call, pinned to one core with XLA's CPU thread pools
  at one thread; p50/p99 over `--steps` calls (the goal is p99 <= 1 ms at 50 Hz).
- parity: the artifact against the in-process `WholeBodyPolicyController` on `--parity-steps`
  steps recorded in the C MuJoCo sim (max |error| per output; the bar is 1e-5).
- sim2sim: the artifact holding reach-grid EE targets (`wbc.eval.grid`, pointing, zero twist)
  in the C MuJoCo sim driver with full collisions, through `ControlLoop` and safety, against the
  MJX grid of the checkpoint (`checkpoints/wbc/eval/eval.json`, same targets, same window): the
  C MuJoCo median EE error within 1.5x the MJX one, no falls. `cpu` runs one target per grid
  height (minutes on a laptop core); `full` the whole reach grid.

Writes the JSON to `--out`, else to `$OUT/bench_runtime.json` when `$OUT` is set, and prints it.
Exits 1 when parity misses 1e-5.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Literal

if not __package__:  # `python experiments/bench_runtime.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from experiments.cli import DEFAULT_WBC_CHECKPOINT, parse_with_preset

PARITY_TOL = 1e-5
SIM2SIM_RATIO = 1.5
# One reach target per grid height (ee_heights x ee_distances x ee_yaws order), straight ahead,
# alternating the two distances.
CPU_TARGETS = (1, 10, 13, 22, 25, 34, 37)


@dataclasses.dataclass(frozen=True)
class Args:
    """Command line of bench_runtime.

    Attributes:
      preset: "cpu" (= "default": a few sim2sim targets) or "full" (the whole reach grid).
      artifact: the exported WBC (`experiments/export.py wbc`).
      checkpoint: the run it was exported from (in-process parity, MJX grid numbers).
      out: JSON output file (None: $OUT/bench_runtime.json if $OUT is set, else print only).
      steps: timed step calls.
      parity_steps: recorded sim steps compared (0 skips).
      targets: reach-grid indices for sim2sim (() = all 42; the preset sets them).
      episode_seconds: policy time per sim2sim target (the MJX grid's episode length).
      measure_seconds: the EE error window at the episode's end (the MJX grid's).
      core: the CPU core to pin to (-1: no pinning).
    """

    preset: Literal["default", "cpu", "full"] = "default"
    artifact: Path = DEFAULT_WBC_CHECKPOINT / "artifact"
    checkpoint: Path = DEFAULT_WBC_CHECKPOINT
    out: Path | None = None
    steps: int = 10_000
    parity_steps: int = 1000
    targets: tuple[int, ...] = CPU_TARGETS
    episode_seconds: float = 6.0
    measure_seconds: float = 2.0
    core: int = 0


PRESETS = {"default": lambda: Args(), "cpu": lambda: Args(), "full": lambda: Args(targets=())}


def pin_one_core(core: int) -> None:
    """One core, one XLA thread: before the first jax computation creates the CPU client."""
    if core >= 0 and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {core})
    flags = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + flags).strip()


def percentiles(seconds: list[float]) -> dict[str, float]:
    ms = 1e3 * np.asarray(seconds)
    return {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
            "mean_ms": float(ms.mean()), "max_ms": float(ms.max()), "n": int(ms.size)}  # fmt: skip


def time_calls(call, args: list, steps: int, warmup: int = 100) -> dict[str, float]:
    for i in range(warmup):
        call(args[i % len(args)])
    times = []
    for i in range(steps):
        t0 = time.perf_counter()
        call(args[i % len(args)])
        times.append(time.perf_counter() - t0)
    return percentiles(times)


def bench_latency(art, steps: int) -> dict:
    from runtime.drivers.sim import MujocoDriver
    from runtime.policy import ArtifactPolicy

    spec = art.manifest.functions["step"]
    gold = np.load(art.directory / spec.golden)
    rows = gold["in/state/joint_pos"].shape[0]
    inputs = [{k[3:]: gold[k][i : i + 1] for k in gold.files if k.startswith("in/")}
              for i in range(rows)]  # fmt: skip
    policy = ArtifactPolicy(art)
    state = MujocoDriver().observe()
    cmd = {k[len("command/") :]: v[0] for k, v in inputs[0].items() if k.startswith("command/")}
    return {
        "step": time_calls(art.functions["step"], inputs, steps),
        "artifact_policy": time_calls(lambda _: policy(state, cmd), [None], steps),
    }


def bench_parity(art, checkpoint: Path, steps: int) -> dict:
    from wbc.controller import WholeBodyPolicyController
    from wbc.export import max_errors, mismatches, record

    rec = record(WholeBodyPolicyController(checkpoint), steps, seed=0)
    bad = mismatches(art, rec, atol=PARITY_TOL, rtol=PARITY_TOL)
    errs = max_errors(art, rec)
    ok = sum(bad.values()) == 0 and max(errs.values()) <= PARITY_TOL
    return {"steps": len(rec), "max_abs_err": errs, "elements_outside_atol_rtol_1e-5": bad,
            "pass": ok}  # fmt: skip


def bench_sim2sim(art, checkpoint: Path, args: Args) -> dict:
    from wbc.eval.grid import EvalConfig, reach_targets
    from wbc.export.sim2sim import DEPLOY_SAFETY, hold_target
    from wbc.policy import task_config_from_run
    from wbc.task import commands

    command_cfg = task_config_from_run(json.loads((checkpoint / "config.json").read_text())).command
    mjx = json.loads((checkpoint / "eval" / "eval.json").read_text())
    grid = EvalConfig(**{k: tuple(v) if isinstance(v, list) else v
                         for k, v in mjx["config"].items()})  # fmt: skip
    mode = next(m for m in mjx["modes"] if m["mode"] == "whole_body")
    targets = reach_targets(grid, command_cfg.frame_height)
    if len(targets) != len(mode["reach_err_cm"]):
        raise ValueError("eval.json's reach errors do not line up with its grid")
    rows = []
    for i in args.targets or range(len(targets)):
        pos = np.asarray(targets[i])
        quat = np.asarray(commands.pointing_quat(command_cfg, pos))
        ep = hold_target(art, command_cfg, pos, quat, seconds=args.episode_seconds,
                         measure_seconds=args.measure_seconds)  # fmt: skip
        rows.append({"target": i, "ee_pos": pos.tolist(), "commanded_z": mode["commanded_z"][i],
                     "mujoco_err_cm": 100 * ep.ee_err, "mjx_err_cm": mode["reach_err_cm"][i],
                     "mujoco_ee_z": ep.ee_world_z, "fell": ep.fell, "reasons": list(ep.reasons)})  # fmt: skip
        print(json.dumps(rows[-1]), flush=True)
    med = float(np.median([r["mujoco_err_cm"] for r in rows]))
    med_mjx = float(np.median([r["mjx_err_cm"] for r in rows]))
    falls = sum(r["fell"] for r in rows)
    return {
        "safety_overrides": DEPLOY_SAFETY,
        "targets": rows,
        "mujoco_median_err_cm": med,
        "mjx_median_err_cm": med_mjx,
        "ratio": med / med_mjx,
        "falls": falls,
        "pass": med <= SIM2SIM_RATIO * med_mjx and falls == 0,
    }


def main(argv: list[str] | None = None) -> int:
    args = parse_with_preset(Args, PRESETS, argv, description=__doc__)
    pin_one_core(args.core)
    import jax

    import runtime

    art = runtime.load(args.artifact, platform="cpu")
    result = {
        "artifact": str(args.artifact),
        "name": art.manifest.name,
        "host": {
            "machine": platform.machine(),
            "processor": platform.processor(),
            "cpus": os.cpu_count(),
            "pinned_core": args.core,
            "jax": jax.__version__,
        },  # fmt: skip
        "latency": bench_latency(art, args.steps),
    }
    print(json.dumps(result["latency"]), flush=True)
    if args.parity_steps:
        result["parity"] = bench_parity(art, args.checkpoint, args.parity_steps)
        print(json.dumps(result["parity"]), flush=True)
    result["sim2sim"] = bench_sim2sim(art, args.checkpoint, args)
    text = json.dumps(result, indent=2)
    out = args.out or (
        Path(os.environ["OUT"]) / "bench_runtime.json" if "OUT" in os.environ else None
    )
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    print(text)
    return 0 if result.get("parity", {"pass": True})["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
