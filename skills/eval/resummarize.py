"""Recompute an eval.json's split summaries from its per-episode records, with today's rules.

    python -m skills.eval.resummarize runs/skill/<run>/eval/<task>/eval.json [...]

Evaluations from before `SOLVED_AT_START` existed ran those episodes like any other: the
detector was first checked at decision 0, before the skill's first action, so an episode whose
`first_success_s` is 0 was solved when the robot had settled. This marks those episodes, drops
them from the rates (`skills.eval.stats.summarize`), and rewrites `eval.json` and the `EVAL.md`
beside it atomically (the old summaries are kept under `splits_before_resummarize`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from skills.eval.rollout import SOLVED_AT_START, ClosedLoopEpisode
from skills.eval.stats import markdown_table, summarize
from wbc.command import COMMAND_SIZE


def _pair(v) -> tuple[float, float] | None:
    return None if v is None else (float(v[0]), float(v[1]))


def episode_from_json(d: dict[str, Any]) -> ClosedLoopEpisode:
    """An episode of an eval.json (its per-step arrays are not stored: empty)."""
    solved = d["first_success_s"] == 0.0 or d["end_reason"] == SOLVED_AT_START
    return ClosedLoopEpisode(
        seed=int(d["seed"]),
        split=str(d["split"]),
        success=bool(d["success"]) and not solved,
        end_reason=SOLVED_AT_START if solved else str(d["end_reason"]),
        seconds=float(d["seconds"]),
        first_success_s=d["first_success_s"],
        decisions=int(d["decisions"]),
        end_prob=np.zeros(0, np.float32),
        actions=np.zeros((0, COMMAND_SIZE), np.float32),
        close_offset_m=None if d.get("close_offset_m") is None else tuple(d["close_offset_m"]),
        close_other_m=d.get("close_other_m"),
        close_ahead_m=None if d.get("close_ahead_m") is None else tuple(d["close_ahead_m"]),
        close_nearest_before=_pair(d.get("close_nearest_before")),
        close_nearest_after=_pair(d.get("close_nearest_after")),
    )


def resummarize(path: Path | str) -> dict[str, Any]:
    path = Path(path)
    doc = json.loads(path.read_text())
    if "episodes" not in doc or "splits" not in doc:
        raise ValueError(f"{path}: no 'episodes' / 'splits' (not an eval_skill.py eval.json)")
    eps = {s: [episode_from_json(e) for e in rows] for s, rows in doc["episodes"].items()}
    doc.setdefault("splits_before_resummarize", doc["splits"])
    doc["splits"] = {s: summarize(e) for s, e in eps.items()}
    for split, rows in doc["episodes"].items():  # the per-episode records, with the new verdict
        for row, e in zip(rows, eps[split], strict=True):
            row["end_reason"], row["success"] = e.end_reason, e.success
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(path)
    md = path.with_name("EVAL.md")
    if md.is_file():
        title = md.read_text().splitlines()[0].removeprefix("# ")
        md.write_text(markdown_table(doc["splits"], title))
    return doc


def main(argv: list[str] | None = None) -> None:
    for p in argv if argv is not None else sys.argv[1:]:
        doc = resummarize(p)
        print(
            p,
            {
                s: (v["successes"], v["episodes"], v["solved_at_start"])
                for s, v in doc["splits"].items()
            },
        )


if __name__ == "__main__":
    main()
