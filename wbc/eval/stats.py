"""Evaluation statistics: per-episode window means over a rollout trace, and the results.

Tracking errors are per-episode means over the last `measure_seconds` (after settling), over the
steps before any termination; the EE's world sway is, per reach episode, the RMS distance of the
world EE position from its mean over that window (the goal's frame moves with the trunk, so a
small frame error can hide a hand that wanders in the world, which is what a grasp feels). The
median / p90 are across episodes. A fallen episode counts in the fall rate, and in the tracking
statistics only with the steps before it fell.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from wbc.eval.grid import EvalConfig, EvalGrid


@dataclasses.dataclass(frozen=True)
class Stat:
    """Median and 90th percentile across episodes (NaN where no episode contributed)."""

    median: float
    p90: float
    n: int

    @classmethod
    def of(cls, values: np.ndarray, scale: float = 1.0) -> Stat:
        v = np.asarray(values, np.float64)
        v = v[np.isfinite(v)] * scale
        if v.size == 0:
            return cls(median=math.nan, p90=math.nan, n=0)
        return cls(median=float(np.median(v)), p90=float(np.percentile(v, 90)), n=int(v.size))


@dataclasses.dataclass(frozen=True)
class ModeResult:
    """Evaluation of one mode.

    Attributes:
      mode: the task mode.
      controller: what drove it (policy run and iteration, or the IK/standing baseline).
      episodes: episodes run (all sets, pushed included).
      ee_pos_err_cm: reach-set EE position error [cm].
      ee_ori_err_deg: reach-set EE orientation error [deg].
      vx_err: walk-set |vx error| [m/s]; None when the mode ran no walk set.
      yaw_rate_err: walk-set |yaw-rate error| [rad/s]; None likewise.
      fall_rate: fraction of unpushed episodes that fell.
      fall_rate_pushed: fraction of pushed episodes that fell; None without pushes.
      push_velocity: the task's push magnitude per axis [m/s].
      commanded_z: per unpushed reach episode, commanded EE world height [m].
      reached_z: per unpushed reach episode, mean EE world height over the window [m] (NaN if it
        terminated before the window).
      reach_err_cm: per unpushed reach episode, mean EE position error over the window [cm].
      wall_s: seconds to compile and run this mode.
      ee_sway_cm: reach-set RMS distance of the world EE position from its window mean [cm];
        None in results written before it was measured.
    """

    mode: str
    controller: str
    episodes: int
    ee_pos_err_cm: Stat
    ee_ori_err_deg: Stat
    vx_err: Stat | None
    yaw_rate_err: Stat | None
    fall_rate: float
    fall_rate_pushed: float | None
    push_velocity: float
    commanded_z: tuple[float, ...]
    reached_z: tuple[float, ...]
    reach_err_cm: tuple[float, ...]
    wall_s: float = math.nan
    ee_sway_cm: Stat | None = None


def _window_means(x: np.ndarray, alive: np.ndarray, window: int) -> np.ndarray:
    """(T, N) -> (N,) mean over the last `window` steps where alive; NaN where none."""
    x, a = x[-window:], alive[-window:]
    count = a.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, (x * a).sum(axis=0) / np.maximum(count, 1), np.nan)


def window_sway(pos: np.ndarray, alive: np.ndarray, window: int) -> np.ndarray:
    """(T, N, 3) -> (N,) RMS distance from the mean position over the last `window` alive steps."""
    mean = np.stack([_window_means(p, alive, window) for p in np.moveaxis(pos, -1, 0)], axis=-1)
    return np.sqrt(_window_means(np.sum(np.square(pos - mean), axis=-1), alive, window))


def summarize(
    trace: dict[str, np.ndarray],
    grid: EvalGrid,
    cfg: EvalConfig,
    *,
    ctrl_dt: float,
    mode: str,
    controller: str,
    push_velocity: float,
    wall_s: float = math.nan,
) -> ModeResult:
    """Statistics of one mode's trace (numpy, see the module docstring for the definitions)."""
    window = max(1, int(round(cfg.measure_seconds / ctrl_dt)))
    # A step counts while no termination happened at or before it.
    alive = (np.cumsum(trace["terminated"], axis=0) == 0).astype(np.float64)
    fell = trace["fall"].max(axis=0) > 0
    means = {
        k: _window_means(trace[k], alive, window)
        for k in ("ee_pos_err", "ee_ori_err_deg", "vx_err", "yaw_rate_err", "ee_world_z")
    }
    reach = grid.reach & ~grid.pushed
    walk = ~grid.reach & ~grid.pushed
    has_walk = bool(walk.any())
    return ModeResult(
        mode=mode,
        controller=controller,
        episodes=grid.size,
        ee_pos_err_cm=Stat.of(means["ee_pos_err"][reach], 100.0),
        ee_ori_err_deg=Stat.of(means["ee_ori_err_deg"][reach]),
        vx_err=Stat.of(means["vx_err"][walk]) if has_walk else None,
        yaw_rate_err=Stat.of(means["yaw_rate_err"][walk]) if has_walk else None,
        fall_rate=float(fell[~grid.pushed].mean()),
        fall_rate_pushed=float(fell[grid.pushed].mean()) if grid.pushed.any() else None,
        push_velocity=push_velocity,
        commanded_z=tuple(float(z) for z in grid.commanded_z[reach]),
        reached_z=tuple(float(z) for z in means["ee_world_z"][reach]),
        reach_err_cm=tuple(float(e) * 100.0 for e in means["ee_pos_err"][reach]),
        wall_s=wall_s,
        ee_sway_cm=Stat.of(window_sway(trace["ee_world_pos"], alive, window)[reach], 100.0),
    )


@dataclasses.dataclass(frozen=True)
class EvalResult:
    """A whole evaluation: the config, one `ModeResult` per mode, and where it came from."""

    config: EvalConfig
    modes: tuple[ModeResult, ...]
    run_dir: str = ""
    step: int = -1
    meta: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def mode(self, name: str) -> ModeResult:
        for m in self.modes:
            if m.mode == name:
                return m
        raise KeyError(f"mode {name!r} not evaluated; have {[m.mode for m in self.modes]}")
