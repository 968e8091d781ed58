"""The paper's skill tables from closed-loop evaluations: records, tables with the paper's numbers
beside ours, pooled confidence intervals, and whether the paper's ordering holds here.

A record is one (table cell, task, split) evaluation, read from an `eval_skill.py` `eval.json`.
`experiments/ablate.py` writes a table's records to `docs/results/<table>.json`; the notebooks
read them with `load_results` and show them with the functions below, so no table logic lives in
a notebook.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from skills.eval.stats import wilson_interval
from wbc.report import save_figure

RESULTS_VERSION = 1

# The seed paper's numbers (WildLMa, arXiv 2411.15131; skill tables in %, long horizon in trials).
# Ours are measured in simulation with the sim-pretrained CLIP and scripted demonstrators.
PAPER: dict[str, dict[str, float]] = {
    "skills_main": {"clip_xattn": 71.2, "act_e2e": 40.8},  # average success over skills
    "backbone_ood": {"clip_xattn": 69.4, "resnet18_frozen": 19.4, "dinov2_frozen": 77.8},
    "cross_attention": {"clip_xattn": 84.7, "clip_no_xattn": 76.4},
    "cameras_door": {"clip_xattn": 70.0, "clip_xattn_head": 30.0, "clip_xattn_wrist": 10.0},
}

# What each cell is, for table rows.
CELL_LABELS: dict[str, str] = {
    "clip_xattn": "WildLMa (CLIP-ACT, cross-attention, head + wrist)",
    "clip_no_xattn": "CLIP-ACT without cross-attention",
    "act_e2e": "ACT (ResNet-18 trained end to end, no text)",
    "resnet18_frozen": "frozen ResNet-18 features (no text)",
    "dinov2_frozen": "frozen DINOv2 features (no text)",
    "clip_xattn_head": "CLIP-ACT, head camera only",
    "clip_xattn_wrist": "CLIP-ACT, wrist camera only",
    "clip_xattn_target": "CLIP-ACT + training-only localisation head (`--act.target-weight`)",
    "clip_xattn_privileged": "CLIP-ACT given the target's position (privileged bound, sim only)",
}


class ResultsFormatError(ValueError):
    """A results file or eval.json that is missing a field or has a wrong value (names both)."""


@dataclasses.dataclass(frozen=True)
class SkillResult:
    """One cell's closed-loop evaluation of one task on one split.

    Attributes:
      cell: the method / ablation cell (`CELL_LABELS`).
      task: scene name.
      split: "id" or "ood".
      successes: successful episodes.
      episodes: evaluated episodes.
      completion_s: median completion time of the successes (None without successes).
      false_early_stops: episodes the end signal stopped before success.
      run: the run folder the evaluation read.
      preset: the training preset (e.g. "cpu").
      train_steps: optimisation steps of the evaluated checkpoint's run.
    """

    cell: str
    task: str
    split: str
    successes: int
    episodes: int
    completion_s: float | None = None
    false_early_stops: int = 0
    run: str = ""
    preset: str = ""
    train_steps: int = 0

    def __post_init__(self):
        if self.episodes < 1 or not 0 <= self.successes <= self.episodes:
            raise ResultsFormatError(
                f"{self.cell}/{self.task}/{self.split}: successes {self.successes} of "
                f"{self.episodes} episodes is not a binomial count"
            )

    @property
    def rate(self) -> float:
        return self.successes / self.episodes

    @property
    def ci95(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.episodes)


def results_from_eval(
    eval_json: Path | str, cell: str, *, preset: str = "", train_steps: int = 0
) -> list[SkillResult]:
    """The records of one `eval.json` (one per split it evaluated)."""
    path = Path(eval_json)
    try:
        d = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ResultsFormatError(f"{path}: not a readable eval.json ({e})") from e
    for key in ("task", "splits", "run"):
        if key not in d:
            raise ResultsFormatError(f"{path}: no field {key!r} (not an eval_skill.py eval.json)")
    out = []
    for split, s in d["splits"].items():
        for key in ("successes", "episodes"):
            if key not in s:
                raise ResultsFormatError(f"{path}: splits.{split} has no field {key!r}")
        out.append(
            SkillResult(
                cell=cell,
                task=d["task"],
                split=split,
                successes=int(s["successes"]),
                episodes=int(s["episodes"]),
                completion_s=s.get("completion_s_median"),
                false_early_stops=int(s.get("false_early_stops", 0)),
                run=str(d["run"]),
                preset=preset,
                train_steps=train_steps,
            )  # fmt: skip
        )
    return out


def write_results(
    path: Path | str, table: str, results: Sequence[SkillResult], **meta: Any
) -> Path:
    """Write a table's records atomically (a crash never leaves a half-written file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"version": RESULTS_VERSION, "table": table, **meta,
           "results": [dataclasses.asdict(r) for r in results]}  # fmt: skip
    return write_json_atomic(path, doc)


def write_json_atomic(path: Path, doc: dict[str, Any]) -> Path:
    """`doc` as indented JSON at `path`, through a temporary file: a crash never leaves a
    half-written file."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    tmp.replace(path)
    return path


def load_results(path: Path | str) -> tuple[dict[str, Any], list[SkillResult]]:
    """(meta, records) of a results file written by `write_results`."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ResultsFormatError(f"{path}: not a readable results file ({e})") from e
    if doc.get("version") != RESULTS_VERSION:
        raise ResultsFormatError(
            f"{path}: version {doc.get('version')!r}, this code reads {RESULTS_VERSION}"
        )
    fields = {f.name for f in dataclasses.fields(SkillResult)}
    records = []
    for i, r in enumerate(doc.get("results", [])):
        unknown = set(r) - fields
        if unknown:
            raise ResultsFormatError(f"{path}: results[{i}] has unknown fields {sorted(unknown)}")
        try:
            records.append(SkillResult(**r))
        except TypeError as e:
            raise ResultsFormatError(f"{path}: results[{i}]: {e}") from e
    meta = {k: v for k, v in doc.items() if k != "results"}
    return meta, records


def pooled(records: Iterable[SkillResult]) -> tuple[int, int]:
    """(successes, episodes) summed over records."""
    records = list(records)
    return sum(r.successes for r in records), sum(r.episodes for r in records)


def average_rate(records: Iterable[SkillResult]) -> float:
    """The paper's average: the mean of the per-(task, split) success rates."""
    records = list(records)
    if not records:
        raise ValueError("average_rate of no records")
    return sum(r.rate for r in records) / len(records)


def _cell(r: SkillResult | None) -> str:
    if r is None:
        return "not run"
    lo, hi = r.ci95
    return f"{r.successes}/{r.episodes} ({r.rate:.0%}; {lo:.2f}–{hi:.2f})"


def success_table(
    records: Sequence[SkillResult], cells: Sequence[str], paper: dict[str, float] | None = None
) -> str:
    """Markdown: a row per cell, a column per (task, split) with k/n, rate and 95 % CI, the
    average over the columns run (pooled Wilson CI), the training presets and steps behind the
    row, and the paper's number where it has one."""
    cols = sorted({(r.task, r.split) for r in records}, key=lambda c: (c[0], c[1] != "id", c[1]))
    head = ["method", *(f"{t} {'O.O.D.' if s == 'ood' else 'I.D.'}" for t, s in cols)]
    head += ["average (pooled 95 % CI)", "training", "paper"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for cell in cells:
        mine = [r for r in records if r.cell == cell]
        by_col = {(r.task, r.split): r for r in mine}
        row = [CELL_LABELS.get(cell, cell), *(_cell(by_col.get(c)) for c in cols)]
        if mine:
            k, n = pooled(mine)
            lo, hi = wilson_interval(k, n)
            row.append(f"{average_rate(mine):.1%} ({lo:.2f}–{hi:.2f}; {len(mine)} of {len(cols)})")
        else:
            row.append("not run")
        row.append(", ".join(sorted({f"{r.preset} {r.train_steps}" for r in mine})) or "–")
        row.append(f"{paper[cell]:.1f} %" if paper and cell in paper else "–")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def ordering(records: Sequence[SkillResult], better: str, worse: str) -> str:
    """Whether the paper's 'better > worse' holds on the columns both cells ran: 'holds' only
    where the pooled 95 % intervals are disjoint, 'reversed' where they are disjoint the other
    way, else 'not resolved'; with the numbers, so a reader sees the margin."""
    cols = {(r.task, r.split) for r in records if r.cell == better} & {
        (r.task, r.split) for r in records if r.cell == worse
    }
    if not cols:
        return f"{better} vs {worse}: not compared (no task and split evaluated for both)"
    a = [r for r in records if r.cell == better and (r.task, r.split) in cols]
    b = [r for r in records if r.cell == worse and (r.task, r.split) in cols]
    (ka, na), (kb, nb) = pooled(a), pooled(b)
    (alo, ahi), (blo, bhi) = wilson_interval(ka, na), wilson_interval(kb, nb)
    if alo > bhi:
        verdict = "holds"
    elif blo > ahi:
        verdict = "reversed"
    else:
        verdict = "not resolved (the 95 % intervals overlap)"
    return (
        f"{better} {ka}/{na} ({ka / na:.0%}, {alo:.2f}–{ahi:.2f}) vs {worse} {kb}/{nb} "
        f"({kb / nb:.0%}, {blo:.2f}–{bhi:.2f}) on {len(cols)} task-split(s): {verdict}"
    )


def success_plot(records: Sequence[SkillResult], cells: Sequence[str], path: Path | str) -> Path:
    """Bars of success per (task, split) and cell, with the 95 % Wilson interval as error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cols = sorted({(r.task, r.split) for r in records}, key=lambda c: (c[0], c[1] != "id", c[1]))
    cells = [c for c in cells if any(r.cell == c for r in records)]
    width = 0.8 / max(1, len(cells))
    fig, ax = plt.subplots(figsize=(2.5 + 1.2 * len(cols), 3.2))
    for i, cell in enumerate(cells):
        by_col = {(r.task, r.split): r for r in records if r.cell == cell}
        xs, ys, lo, hi = [], [], [], []
        for j, c in enumerate(cols):
            if c in by_col:
                r = by_col[c]
                a, b = r.ci95
                xs.append(j + (i - (len(cells) - 1) / 2) * width)
                ys.append(r.rate)
                lo.append(r.rate - a)
                hi.append(b - r.rate)
        ax.bar(xs, ys, width, yerr=np.array([lo, hi]), capsize=3, label=cell)
    ax.set_xticks(range(len(cols)))
    ax.set_xticklabels([f"{t}\n{'I.D.' if s == 'id' else 'O.O.D.'}" for t, s in cols], fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success (95 % CI)")
    ax.legend(fontsize=7)
    return save_figure(fig, path, dpi=100)
