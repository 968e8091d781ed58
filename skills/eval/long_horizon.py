"""Long-horizon trials (the paper's trash and shelf tasks): the per-stage table with the paper's
numbers beside ours, why each trial stopped, and the replanning it did.

`experiments/deploy_trials.py` writes one `trials.json` per instruction (`instruction`, `argv`,
`summary`, `records`); `docs/results/long_horizon_<task>.json` keeps a copy of each committed
run, and `notebooks/long_horizon.ipynb` reads them with `load_trials` and shows them with the
functions below, so no table logic lives in the notebook.
"""

from __future__ import annotations

import json
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from skills.eval.stats import wilson_interval

TASKS = ("trash", "shelf")
STAGES = ("find", "pick", "carry", "place")
# WildLMa (arXiv 2411.15131), long-horizon tasks over 10 trials: WildLMa's and ACT's task successes.
PAPER_TASK_SUCCESS: dict[str, dict[str, int]] = {
    "trash": {"WildLMa": 7, "ACT": 0},
    "shelf": {"WildLMa": 3, "ACT": 0},
}
PAPER_TRIALS = 10

# Why a trial stopped, from its reason and how it ended: first matching rule wins.
_CAUSES: tuple[tuple[str, str], ...] = (
    (r"detector never saw", "every call reported success, the task's detector did not"),
    (r"pick\(.*nothing in the gripper|pick\(.*not commanded closed", "learned pick: end signal with an empty hand"),
    (r"pick\(.*no end signal", "learned pick: no end signal (timeout)"),
    (r"place\(.*failed|place\(.*no end signal", "learned place failed"),
    (r"navigate.*stalled|stalled:", "navigation stalled"),
    (r"navigate.*timeout|timeout after", "navigation timed out"),
    (r"tilt", "safety stop: tilt (a fall)"),
    (r"over speed", "safety stop: joint over speed"),
    (r"trunk height", "safety stop: trunk too low"),
    (r"no artifact for skill", "a skill has no artifact"),
)  # fmt: skip


class TrialsFormatError(ValueError):
    """A trials file that is not what `deploy_trials.py` writes."""


def load_trials(path: str | Path) -> dict[str, Any]:
    """One `trials.json`, checked for the keys the tables read.

    Raises:
      TrialsFormatError: naming the file and the missing key.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise TrialsFormatError(f"{path}: cannot read trials: {e}") from e
    for key in ("instruction", "summary", "records"):
        if key not in data:
            raise TrialsFormatError(f"{path}: no {key!r} (not a deploy_trials.py trials.json)")
    for i, r in enumerate(data["records"]):
        for key in ("seed", "success", "stages", "reason", "calls"):
            if key not in r:
                raise TrialsFormatError(f"{path}: records[{i}] has no {key!r}")
    return data


def load_results(directory: str | Path) -> dict[str, dict[str, Any]]:
    """`long_horizon_<task>.json` of each task found in `directory` (task -> trials)."""
    directory = Path(directory)
    return {
        t: load_trials(directory / f"long_horizon_{t}.json")
        for t in TASKS
        if (directory / f"long_horizon_{t}.json").is_file()
    }


def _rate(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} ({lo:.2f}–{hi:.2f})"


def stage_table(results: Mapping[str, Mapping[str, Any]]) -> str:
    """Markdown: per task, the trials that reached each stage (house detectors) and the task
    success with its 95 % Wilson interval, beside the paper's WildLMa and ACT successes."""
    head = (
        "| task | instruction | "
        + " | ".join(STAGES)
        + " | task success (95 % CI) | paper WildLMa | paper ACT |"
    )
    lines = [head, "|" + "---|" * (len(STAGES) + 5)]
    for task, trials in results.items():
        records = trials["records"]
        n = len(records)
        # A stage the task does not have (the shelf has no carry) is "–", not a 0.
        has = [any(s in r["stages"] for r in records) for s in STAGES]
        reached = [sum(bool(r["stages"].get(s)) for r in records) for s in STAGES]
        wins = sum(bool(r["success"]) for r in records)
        paper = PAPER_TASK_SUCCESS.get(task, {})
        wildlma, act = (
            f"{paper[k]}/{PAPER_TRIALS}" if k in paper else "–" for k in ("WildLMa", "ACT")
        )
        lines.append(
            f"| {task} | {_instruction(trials)} | " + " | ".join(f"{k}/{n}" if h else "–" for k, h in zip(reached, has, strict=True))
            + f" | {_rate(wins, n)} | {wildlma} | {act} |"
        )  # fmt: skip
    return "\n".join(lines)


def _instruction(trials: Mapping[str, Any]) -> str:
    """The trials' instruction ("-": each house seed's own task sentence, deploy.py's HOUSE_TASK)."""
    text = trials["instruction"]
    return "each house seed's own task sentence" if text.strip() == "-" else text


def stop_cause(record: Mapping[str, Any]) -> str:
    """Why one trial ended, in words (see `_CAUSES`); "task done" for a success."""
    if record["success"]:
        return "task done"
    text = f"{record.get('stopped_by') or ''} {record['reason']}"
    for pattern, cause in _CAUSES:
        if re.search(pattern, text):
            return cause
    return "other: " + record["reason"][:80]


def cause_table(results: Mapping[str, Mapping[str, Any]]) -> str:
    """Markdown: per task, how many trials ended for each cause, with the seeds."""
    lines = ["| task | how the trial ended | trials | seeds |", "|---|---|---|---|"]
    for task, trials in results.items():
        seeds: dict[str, list[int]] = {}
        for r in trials["records"]:
            seeds.setdefault(stop_cause(r), []).append(int(r["seed"]))
        for cause, s in sorted(seeds.items(), key=lambda kv: -len(kv[1])):
            lines.append(f"| {task} | {cause} | {len(s)} | {', '.join(map(str, s))} |")
    return "\n".join(lines)


def call_table(results: Mapping[str, Mapping[str, Any]]) -> str:
    """Markdown: per task and skill, calls by status, and the replans the executor asked for."""
    lines = ["| task | skill | success | failure | timeout | other | replans (all trials) |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for task, trials in results.items():
        counts: dict[str, Counter] = {}
        for r in trials["records"]:
            for skill, status in r["calls"]:
                counts.setdefault(skill, Counter())[status] += 1
        replans = sum(int(r.get("replans", 0)) for r in trials["records"])
        for i, (skill, c) in enumerate(sorted(counts.items())):
            other = sum(v for k, v in c.items() if k not in ("success", "failure", "timeout"))
            lines.append(
                f"| {task} | {skill} | {c['success']} | {c['failure']} | {c['timeout']} | {other} | "
                + (f"{replans} |" if i == 0 else "|")
            )
    return "\n".join(lines)


def ordering_lines(results: Mapping[str, Mapping[str, Any]]) -> Sequence[str]:
    """Per task: whether ours reaches the paper's WildLMa success, with both numbers and the
    interval, and whether it is above the paper's ACT (0/10)."""
    out = []
    for task, trials in results.items():
        records = trials["records"]
        n, wins = len(records), sum(bool(r["success"]) for r in records)
        lo, hi = wilson_interval(wins, n)
        paper = PAPER_TASK_SUCCESS.get(task)
        if paper is None:
            continue
        ref = paper["WildLMa"] / PAPER_TRIALS
        verdict = "below" if hi < ref else "above" if lo > ref else "not resolved against"
        out.append(
            f"{task}: {wins}/{n} (95 % CI {lo:.2f}–{hi:.2f}) is {verdict} the paper's WildLMa "
            f"{paper['WildLMa']}/{PAPER_TRIALS}; the paper's ACT: {paper['ACT']}/{PAPER_TRIALS}"
        )
    return out
