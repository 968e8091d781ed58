"""Teleoperation modes (paper Table A6): per-episode records of scripted demonstrations through
whole-body, decoupled and arm-only control, their per-cell summaries with Wilson intervals, the
table with the paper's numbers beside ours, and whether the paper's ordering holds.

`experiments/teleop_modes.py` runs the episodes and writes `docs/results/teleop_modes.json` with
`write_modes_results`; `notebooks/teleop_modes.ipynb` reads it with `load_modes_results` and shows
it with the functions below, so no table logic lives in the notebook. It sits beside
`skills.eval.results` because it reuses that module's intervals and ordering rule (a cell here is
a teleop mode, a column a target height), not because it concerns a learned skill.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from skills.eval.results import ResultsFormatError, SkillResult, ordering, write_json_atomic
from skills.eval.stats import wilson_interval
from wbc.report import save_figure

MODES_VERSION = 1
MODES = ("whole_body", "decoupled", "arm_only")
MODE_LABELS = {
    "whole_body": "whole-body (learned WBC)",
    "decoupled": "decoupled (body pose, then IK arm)",
    "arm_only": "arm-only (IK arm, standing)",
}
# The target height each scene stands for, as the table's columns name it.
TARGETS = {"ground_grasp": "ground", "tabletop_grasp": "table", "shelf_rearrange": "shelf"}

# WildLMa (arXiv 2411.15131) Table A6, ground grasping: success [%] and completion time [s] of
# human teleoperators (None: no time, the mode never succeeded).
PAPER_A6: dict[str, dict[str, tuple[float, float | None]]] = {
    "ground_grasp": {"whole_body": (95.0, 21.9), "decoupled": (80.0, 37.4), "arm_only": (0.0, None)}
}


@dataclasses.dataclass(frozen=True)
class ModeEpisode:
    """One scripted demonstration through one teleop mode.

    Attributes:
      mode: `MODES`.
      task: scene name (`TARGETS` names its target height).
      split: "id" or "ood".
      seed: the scene variant's and the expert's seed.
      target_height_m: the target object's centre above the floor [m] (None: a fixture).
      success: the scene's detector at the end (the rollout's rule).
      completion_s: when the detector first held [s from the operator's start], for successes
        (None otherwise).
      episode_s: the recorded episode's length [s] (to the script's end plus a tail, or the limit).
      body_pose: (height [m], pitch [rad]) the operator set first (decoupled mode; else None).
      arm_start_s: when the arm script started [s] (decoupled: after the body settled; else 0).
      retries: expert recoveries used.
      diverged: physics went non-finite.
      failed_in_phase: the phase a failed episode ended in ("" for successes).
    """

    mode: str
    task: str
    split: str
    seed: int
    target_height_m: float | None
    success: bool
    completion_s: float | None
    episode_s: float
    body_pose: tuple[float, float] | None = None
    arm_start_s: float = 0.0
    retries: int = 0
    diverged: bool = False
    failed_in_phase: str = ""

    def __post_init__(self):
        if self.mode not in MODES:
            raise ResultsFormatError(f"unknown mode {self.mode!r}; modes: {', '.join(MODES)}")
        if self.success != (self.completion_s is not None):
            raise ResultsFormatError(
                f"{self.mode}/{self.task} seed {self.seed}: completion_s={self.completion_s} "
                f"must be given exactly for successes (success={self.success})"
            )


def cells(episodes: Sequence[ModeEpisode]) -> list[tuple[str, str, str]]:
    """The (mode, task, split) cells present, modes in `MODES` order, tasks by target height."""
    order = {t: i for i, t in enumerate(TARGETS)}
    keys = {(e.mode, e.task, e.split) for e in episodes}
    return sorted(keys, key=lambda k: (MODES.index(k[0]), order.get(k[1], 99), k[1], k[2]))


def summarize_cell(episodes: Sequence[ModeEpisode]) -> dict[str, Any]:
    """Success k/n with its 95 % Wilson interval, and completion times of the successes."""
    if not episodes:
        raise ValueError("summarize_cell needs at least one episode")
    n = len(episodes)
    k = sum(e.success for e in episodes)
    lo, hi = wilson_interval(k, n)
    times = [e.completion_s for e in episodes if e.completion_s is not None]
    arm = [e.arm_start_s for e in episodes]
    return {
        "successes": k,
        "episodes": n,
        "success_rate": round(k / n, 4),
        "success_ci95": [round(lo, 4), round(hi, 4)],
        "completion_s_median": round(float(np.median(times)), 2) if times else None,
        "completion_s_quartiles": (
            [round(float(q), 2) for q in np.percentile(times, [25, 75])] if times else None
        ),
        "arm_start_s_median": round(float(np.median(arm)), 2),
        "episode_s_median": round(float(np.median([e.episode_s for e in episodes])), 2),
        "diverged": sum(e.diverged for e in episodes),
    }


def summaries(episodes: Sequence[ModeEpisode]) -> dict[str, dict[str, Any]]:
    """`summarize_cell` per cell, keyed "mode/task/split"."""
    return {
        "/".join(c): summarize_cell([e for e in episodes if (e.mode, e.task, e.split) == c])
        for c in cells(episodes)
    }


def write_modes_results(path: Path | str, episodes: Sequence[ModeEpisode], **meta: Any) -> Path:
    """Records and per-cell summaries, written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"version": MODES_VERSION, "table": "teleop_modes", **meta,
           "summaries": summaries(episodes),
           "episodes": [dataclasses.asdict(e) for e in episodes]}  # fmt: skip
    return write_json_atomic(path, doc)


def load_modes_results(path: Path | str) -> tuple[dict[str, Any], list[ModeEpisode]]:
    """(meta, episodes) of a file written by `write_modes_results` (summaries are recomputed from
    the episodes, so the stored ones are only for readers of the raw JSON)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ResultsFormatError(f"{path}: not a readable results file ({e})") from e
    if doc.get("version") != MODES_VERSION or doc.get("table") != "teleop_modes":
        raise ResultsFormatError(
            f"{path}: table {doc.get('table')!r} version {doc.get('version')!r}; this code reads "
            f"teleop_modes version {MODES_VERSION}"
        )
    fields = {f.name for f in dataclasses.fields(ModeEpisode)}
    out = []
    for i, e in enumerate(doc.get("episodes", [])):
        unknown = set(e) - fields
        if unknown:
            raise ResultsFormatError(f"{path}: episodes[{i}] has unknown fields {sorted(unknown)}")
        if e.get("body_pose") is not None:
            e = {**e, "body_pose": tuple(e["body_pose"])}
        try:
            out.append(ModeEpisode(**e))
        except TypeError as err:
            raise ResultsFormatError(f"{path}: episodes[{i}]: {err}") from err
    meta = {k: v for k, v in doc.items() if k not in ("episodes", "summaries")}
    return meta, out


def as_skill_results(episodes: Sequence[ModeEpisode]) -> list[SkillResult]:
    """One `SkillResult` per cell (cell = mode), so `skills.eval.results.ordering` applies."""
    out = []
    for mode, task, split in cells(episodes):
        s = summarize_cell(
            [e for e in episodes if (e.mode, e.task, e.split) == (mode, task, split)]
        )
        out.append(SkillResult(cell=mode, task=task, split=split, successes=s["successes"],
                               episodes=s["episodes"], completion_s=s["completion_s_median"]))  # fmt: skip
    return out


def _entry(s: dict[str, Any] | None) -> str:
    if s is None:
        return "not run"
    lo, hi = s["success_ci95"]
    t = s["completion_s_median"]
    time = f"{t:.1f} s" if t is not None else "–"
    return f"{s['successes']}/{s['episodes']} ({s['success_rate']:.0%}; {lo:.2f}–{hi:.2f}), {time}"


def modes_table(episodes: Sequence[ModeEpisode]) -> str:
    """Markdown: a row per mode, a column per target height (task, split) with success k/n, rate,
    95 % Wilson interval and median completion time of the successes; then the paper's ground
    grasp (success, time) for the row."""
    sums = summaries(episodes)
    cols = sorted({(t, s) for _, t, s in cells(episodes)},
                  key=lambda c: (list(TARGETS).index(c[0]) if c[0] in TARGETS else 99, c[1]))  # fmt: skip
    head = ["mode"]
    for t, s in cols:
        split = "O.O.D." if s == "ood" else "I.D."
        head.append(f"{TARGETS.get(t, t)} ({t}, {split})")
    head.append("paper: ground grasp")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for mode in MODES:
        if not any(e.mode == mode for e in episodes):
            continue
        row = [MODE_LABELS[mode], *(_entry(sums.get(f"{mode}/{t}/{s}")) for t, s in cols)]
        rate, t = PAPER_A6["ground_grasp"][mode]
        row.append(f"{rate:.0f} %" + (f", {t} s" if t is not None else ""))
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def timing_table(episodes: Sequence[ModeEpisode]) -> str:
    """Markdown: where each mode's time goes, medians over its successes per target: when the arm
    script started (the decoupled operator's body phase before it), the completion time, and the
    arm script's part of it."""
    lines = ["| mode | target | successes | arm script starts [s] | completion [s] | arm part [s] |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for mode, task, split in cells(episodes):
        wins = [e for e in episodes if (e.mode, e.task, e.split) == (mode, task, split)
                and e.completion_s is not None]  # fmt: skip
        if not wins:
            lines.append(f"| {mode} | {TARGETS.get(task, task)} ({split}) | 0 | – | – | – |")
            continue
        start = float(np.median([e.arm_start_s for e in wins]))
        done = float(np.median([e.completion_s for e in wins]))
        arm = float(np.median([e.completion_s - e.arm_start_s for e in wins]))  # type: ignore[operator]
        lines.append(f"| {mode} | {TARGETS.get(task, task)} ({split}) | {len(wins)} | "
                     f"{start:.1f} | {done:.1f} | {arm:.1f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def time_ordering(episodes: Sequence[ModeEpisode], faster: str, slower: str, task: str) -> str:
    """Whether `faster` completes `task` sooner than `slower`: 'holds' where the interquartile
    ranges of the successes' completion times are disjoint in that direction, 'reversed' where
    they are disjoint the other way, else 'not resolved'."""

    def times(mode):
        return [e.completion_s for e in episodes
                if e.mode == mode and e.task == task and e.completion_s is not None]  # fmt: skip

    a, b = times(faster), times(slower)
    if not a or not b:
        return f"{faster} vs {slower} on {task}: time not compared (no successes for both)"
    (a25, a75), (b25, b75) = np.percentile(a, [25, 75]), np.percentile(b, [25, 75])
    verdict = "holds" if a75 < b25 else "reversed" if b75 < a25 else "not resolved (IQRs overlap)"
    return (
        f"{faster} {np.median(a):.1f} s (IQR {a25:.1f}–{a75:.1f}, {len(a)} successes) vs {slower} "
        f"{np.median(b):.1f} s (IQR {b25:.1f}–{b75:.1f}, {len(b)}) on {task}: faster {verdict}"
    )


def paper_orderings(episodes: Sequence[ModeEpisode], task: str = "ground_grasp") -> list[str]:
    """The paper's claims on `task` checked here: success whole-body > decoupled > arm-only
    (`skills.eval.results.ordering`: disjoint pooled Wilson intervals) and whole-body faster than
    decoupled (`time_ordering`)."""
    recs = [r for r in as_skill_results(episodes) if r.task == task]
    return [
        f"success: {ordering(recs, 'whole_body', 'decoupled')}",
        f"success: {ordering(recs, 'decoupled', 'arm_only')}",
        f"time: {time_ordering(episodes, 'whole_body', 'decoupled', task)}",
    ]


def modes_plot(episodes: Sequence[ModeEpisode], path: Path | str) -> Path:
    """Two panels per target height: success with 95 % Wilson error bars, and the successes'
    completion times (dots, median bar), per mode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = [t for t in TARGETS if any(e.task == t for e in episodes)]
    tasks += sorted({e.task for e in episodes} - set(tasks))
    modes = [m for m in MODES if any(e.mode == m for e in episodes)]
    fig, (ax_s, ax_t) = plt.subplots(1, 2, figsize=(3 + 2.2 * len(tasks), 3.2))
    width = 0.8 / max(1, len(modes))
    for i, mode in enumerate(modes):
        for j, task in enumerate(tasks):
            eps = [e for e in episodes if e.mode == mode and e.task == task]
            if not eps:
                continue
            x = j + (i - (len(modes) - 1) / 2) * width
            k, n = sum(e.success for e in eps), len(eps)
            lo, hi = wilson_interval(k, n)
            ax_s.bar(x, k / n, width, yerr=[[k / n - lo], [hi - k / n]], capsize=3,
                     color=f"C{i}", label=mode if j == 0 else None)  # fmt: skip
            times = [e.completion_s for e in eps if e.completion_s is not None]
            if times:
                ax_t.scatter([x] * len(times), times, s=10, color=f"C{i}", alpha=0.6,
                             label=mode if j == 0 else None)  # fmt: skip
                ax_t.hlines(np.median(times), x - width / 2, x + width / 2, color=f"C{i}")
    for ax in (ax_s, ax_t):
        ax.set_xticks(range(len(tasks)))
        ax.set_xticklabels([TARGETS.get(t, t) for t in tasks])
    ax_s.set_ylim(0, 1.05)
    ax_s.set_ylabel("success (95 % Wilson CI)")
    ax_t.set_ylabel("completion time of successes [s]")
    ax_s.legend(fontsize=7)
    return save_figure(fig, path, dpi=100)
