"""Long-horizon trials as in the paper: one instruction deployed on N house seeds, per-step success.

    python experiments/deploy_trials.py "clean the trash in the hallway" --trials 10 --artifacts artifacts
    python experiments/deploy_trials.py "put the book on the top shelf" --trials 10 --artifacts artifacts

Each trial is one `experiments/deploy.py` run (its own run folder, outcome.json, video) on house
seed `--first-seed + i`; the deploy flags after the instruction are deploy.py's. Writes
`trials.json` (every trial's outcome essentials and the summary) and `TRIALS.md` (the table) in
`--out` (default `runs/deploy_trials/<timestamp>/`), and prints the summary: per house stage
(find / pick / carry / place, from the house's own detectors) the trials that reached it, task
successes, how each run stopped (a missing skill artifact, a safety stop, a failed call) and the
replans.
"""

from __future__ import annotations

import datetime
import json
import sys
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

if not __package__:  # `python experiments/deploy_trials.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from experiments import deploy
from skills.eval.stats import wilson_interval


def trial_record(outcome: dict[str, Any]) -> dict[str, Any]:
    """What the summary needs of one deploy outcome."""
    calls = outcome.get("calls", [])
    return {
        "seed": outcome["seed"],
        "success": bool(outcome["success"]),
        "plan_completed": bool(outcome.get("plan_completed", outcome["success"])),
        "stages": dict(outcome["detectors"]["latched"]),
        "stopped_by": outcome.get("stopped_by"),
        "reason": outcome.get("reason", ""),
        "calls": [(c["skill"], c["status"]) for c in calls],
        "replans": len(outcome.get("replans", [])),
        "sim_seconds": outcome.get("sim_seconds"),
        "run_dir": outcome.get("run_dir"),
    }


def summarize(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per-stage and task success over trials, with 95 % Wilson intervals, and how runs ended."""
    n = len(records)
    if n == 0:
        raise ValueError("no trials to summarize")
    stages = list(records[0]["stages"])
    reached = {s: sum(bool(r["stages"].get(s)) for r in records) for s in stages}
    wins = sum(r["success"] for r in records)
    ended = Counter(
        r["stopped_by"]
        or (
            "success"
            if r["success"]
            else "plan done, task not"
            if r.get("plan_completed")
            else "call failed"
        )
        for r in records
    )
    calls = Counter(f"{skill}:{status}" for r in records for skill, status in r["calls"])
    return {
        "trials": n,
        "task_success": wins,
        "task_success_ci95": list(wilson_interval(wins, n)),
        "stages": {
            s: {"reached": k, "ci95": list(wilson_interval(k, n))} for s, k in reached.items()
        },
        "ended": dict(ended),
        "calls": dict(sorted(calls.items())),
        "replans": sum(r["replans"] for r in records),
    }


def table(instruction: str, summary: dict[str, Any]) -> str:
    n = summary["trials"]
    lines = [f"# {instruction!r}: {n} trials", "", "| stage | reached | 95 % CI |", "|---|---|---|"]
    for s, v in summary["stages"].items():
        lo, hi = v["ci95"]
        lines.append(f"| {s} | {v['reached']}/{n} | {lo:.2f}–{hi:.2f} |")
    lo, hi = summary["task_success_ci95"]
    lines += [f"| task | {summary['task_success']}/{n} | {lo:.2f}–{hi:.2f} |", "",
              f"Ended: {summary['ended']}; calls: {summary['calls']}; replans: {summary['replans']}."]  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    argv = list(sys.argv[1:] if argv is None else argv)
    trials, first, out = 10, 0, None
    rest: list[str] = []
    it = iter(argv)
    for a in it:  # our three flags; everything else is deploy.py's
        if a == "--trials":
            trials = int(next(it))
        elif a == "--first-seed":
            first = int(next(it))
        elif a == "--out":
            out = Path(next(it))
        else:
            rest.append(a)
    if trials < 1:
        raise ValueError(f"--trials must be >= 1, got {trials}")
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d-%H%M%S")
    out = out or Path("runs/deploy_trials") / stamp
    out.mkdir(parents=True, exist_ok=True)
    records = []
    for i in range(trials):
        cfg = deploy.parse_args([*rest, "--seed", str(first + i), "--out-dir", str(out / "runs")])
        records.append(trial_record(deploy.run(cfg)))
        (out / "trials.json").write_text(json.dumps({"records": records}, indent=1))  # partial
    summary = summarize(records)
    result = {"instruction": cfg.instruction, "argv": argv, "summary": summary, "records": records}
    (out / "trials.json").write_text(json.dumps(result, indent=1))
    (out / "TRIALS.md").write_text(table(cfg.instruction, summary))
    print(json.dumps(summary))
    return result


if __name__ == "__main__":
    main()
