"""Summary statistics of closed-loop skill episodes: success with a binomial confidence interval,
completion time, how episodes ended, and the end signal's timeliness."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from skills.eval.closes import CLOSE_TIMINGS
from skills.eval.rollout import END_REASONS, SOLVED_AT_START, ClosedLoopEpisode

# The end signal is on time when it stops a successful episode within this long of the
# detector's first success (the target: >= 90 % of successful episodes).
STOP_WITHIN_S = 1.0


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial rate: unlike the normal approximation it stays inside
    [0, 1] and is not degenerate at 0 / n successes, which small evaluations hit often."""
    if n <= 0:
        raise ValueError(f"wilson_interval needs n >= 1 trials, got {n}")
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, {n}], got {successes}")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize(episodes: Sequence[ClosedLoopEpisode]) -> dict[str, Any]:
    """One split's numbers (JSON-able). Episodes solved before the skill acted are not trials:
    they are counted apart (`solved_at_start`) and left out of every rate."""
    if not episodes:
        raise ValueError("summarize needs at least one episode")
    free = sum(e.end_reason == SOLVED_AT_START for e in episodes)
    episodes = [e for e in episodes if e.end_reason != SOLVED_AT_START]
    n = len(episodes)
    if n == 0:
        raise ValueError(f"every one of the {free} episodes was solved before the skill acted")
    wins = [e for e in episodes if e.success]
    lo, hi = wilson_interval(len(wins), n)
    delays = [e.stop_delay_s for e in wins if e.stop_delay_s is not None]
    on_time = sum(d <= STOP_WITHIN_S for d in delays)
    times = [e.seconds for e in wins]
    return {
        "episodes": n,
        "solved_at_start": free,
        "successes": len(wins),
        "success_rate": round(len(wins) / n, 4),
        "success_ci95": [round(lo, 4), round(hi, 4)],
        "completion_s_median": round(float(np.median(times)), 3) if times else None,
        "end_reasons": {r: sum(e.end_reason == r for e in episodes) for r in END_REASONS},
        "false_early_stops": sum(e.false_early_stop for e in episodes),
        "false_early_stop_rate": round(sum(e.false_early_stop for e in episodes) / n, 4),
        "successes_signalled": len(delays),
        f"stopped_within_{STOP_WITHIN_S:g}s": on_time,
        f"stopped_within_{STOP_WITHIN_S:g}s_rate": round(on_time / len(wins), 4) if wins else None,
        "stop_delay_s_median": round(float(np.median(delays)), 3) if delays else None,
        "close_offset_m": close_offsets(episodes),
    }


def close_offsets(episodes: Sequence[ClosedLoopEpisode]) -> dict[str, Any] | None:
    """Where the hand was when the policy first closed the gripper, relative to the target:
    the median horizontal and vertical offsets [m] over the episodes that closed, of successes
    and of failures apart (with the median |forward| and |lateral| parts of the horizontal one
    where recorded, and how many closes were on time, late, early or missed, `close_timing`),
    and how many closes were nearer a distractor than the target (None: no episode recorded
    one)."""
    closed = [e for e in episodes if e.close_offset_m is not None]
    if not closed:
        return None

    def medians(eps):
        if not eps:
            return None
        xy, z = np.array([e.close_offset_m for e in eps]).T
        out = {"n": len(eps), "xy": round(float(np.median(xy)), 4),
               "z": round(float(np.median(z)), 4)}  # fmt: skip
        timings = [e.close_timing for e in eps if e.close_timing is not None]
        if timings:
            out["timing"] = {k: timings.count(k) for k in CLOSE_TIMINGS if k in timings}
        ahead = np.array([e.close_ahead_m for e in eps if e.close_ahead_m is not None])
        if len(ahead):
            out["forward_abs"] = round(float(np.median(np.abs(ahead[:, 0]))), 4)
            out["lateral_abs"] = round(float(np.median(np.abs(ahead[:, 1]))), 4)
        return out

    wrong = [
        e for e in closed if e.close_other_m is not None and e.close_other_m < e.close_offset_m[0]
    ]
    return {
        "closed": len(closed),
        "nearer_a_distractor": len(wrong),
        "success": medians([e for e in closed if e.success]),
        "failure": medians([e for e in closed if not e.success]),
    }


def markdown_table(summaries: dict[str, dict[str, Any]], title: str) -> str:
    """A table with a row per split."""
    lines = [
        f"# {title}",
        "",
        "| split | success | 95 % CI | median time (s) | end signal / timeout / fall / "
        "non-finite / diverged | false early stops | stopped within 1 s of success "
        "| solved before the skill acted (not counted) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for split, s in summaries.items():
        r = s["end_reasons"]
        within = s[f"stopped_within_{STOP_WITHIN_S:g}s"]
        lines.append(
            f"| {split} | {s['successes']}/{s['episodes']} ({s['success_rate']:.0%}) "
            f"| {s['success_ci95'][0]:.2f}–{s['success_ci95'][1]:.2f} "
            f"| {s['completion_s_median'] if s['completion_s_median'] is not None else '–'} "
            f"| {' / '.join(str(r[k]) for k in END_REASONS)} "
            f"| {s['false_early_stops']} | {within}/{s['successes']} "
            f"| {s.get('solved_at_start', 0)} |"
        )
    offsets = [
        (split, s["close_offset_m"]) for split, s in summaries.items() if s.get("close_offset_m")
    ]
    if offsets:
        lines += ["", "Hand offset from the target when the policy first closed the gripper "
                  "(median horizontal / vertical, m):", ""]  # fmt: skip
        for split, o in offsets:
            parts = [f"{label} {o[k]['xy']:.3f} / {o[k]['z']:+.3f} (n {o[k]['n']})"
                     for k, label in (("success", "successes"), ("failure", "failures"))
                     if o[k]]  # fmt: skip
            timing = (o["failure"] or {}).get("timing")
            if timing:  # `close_timing` of the failed closes
                parts.append("failed closes " + ", ".join(f"{n} {k}" for k, n in timing.items()))
            lines.append(f"- {split}: {o['closed']} closed ({o['nearer_a_distractor']} nearer a "
                         "distractor than the target); " + "; ".join(parts))  # fmt: skip
    return "\n".join(lines) + "\n"
