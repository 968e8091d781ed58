"""Evaluation reports: `eval.json` (read back with `load_result`), the markdown table, the
workspace plot, and `write_report` for all three."""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wbc.eval.grid import EvalConfig
from wbc.eval.stats import EvalResult, ModeResult, Stat
from wbc.report import save_figure

# ----- serialisation -----------------------------------------------------------------------------


def _clean(x: Any) -> Any:
    """JSON-safe: NaN/inf -> None, tuples -> lists."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def _nan(x: Any) -> float:
    return math.nan if x is None else float(x)


def result_to_dict(result: EvalResult) -> dict[str, Any]:
    """A JSON-ready dict (NaN written as null)."""
    return _clean(dataclasses.asdict(result) | {"meta": dict(result.meta)})


def result_from_dict(d: Mapping[str, Any]) -> EvalResult:
    """Inverse of `result_to_dict`."""

    def stat(s):
        return None if s is None else Stat(median=_nan(s["median"]), p90=_nan(s["p90"]), n=s["n"])

    def tuple_fields(cls, raw):
        out = dict(raw)
        for f in dataclasses.fields(cls):
            if f.name in out and isinstance(out[f.name], list):
                out[f.name] = tuple(tuple(v) if isinstance(v, list) else v for v in out[f.name])
        return out

    modes = []
    for m in d["modes"]:
        m = dict(m)
        for k in ("ee_pos_err_cm", "ee_ori_err_deg", "vx_err", "yaw_rate_err"):
            m[k] = stat(m[k])
        m["ee_sway_cm"] = stat(m.get("ee_sway_cm"))  # absent in results written before it
        for k in ("commanded_z", "reached_z", "reach_err_cm"):
            m[k] = tuple(_nan(v) for v in m[k])
        m["wall_s"] = _nan(m.get("wall_s"))
        modes.append(ModeResult(**m))
    return EvalResult(
        config=EvalConfig(**tuple_fields(EvalConfig, d["config"])),
        modes=tuple(modes),
        run_dir=d.get("run_dir", ""),
        step=d.get("step", -1),
        meta=d.get("meta", {}),
    )


def load_result(path: str | Path) -> EvalResult:
    """Read an `eval.json`."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist (run experiments/eval_wbc.py first)")
    return result_from_dict(json.loads(path.read_text()))


# ----- report ------------------------------------------------------------------------------------


def _fmt(x: float | None, digits: int = 1) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x:.{digits}f}"


def _fmt_stat(s: Stat | None, digits: int) -> str:
    if s is None or s.n == 0:
        return "n/a"
    return f"{_fmt(s.median, digits)} / {_fmt(s.p90, digits)}"


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100.0 * x:.1f} %"


def height_table(modes: Sequence[ModeResult]) -> list[tuple[float, dict[str, tuple[float, float]]]]:
    """Per commanded height: `{mode: (median EE error [cm], median reached height [m])}`."""
    heights = sorted({round(z, 4) for m in modes for z in m.commanded_z})
    rows = []
    for h in heights:
        cells = {}
        for m in modes:
            z = np.asarray(m.commanded_z)
            sel = np.isclose(z, h, atol=1e-4)
            err = np.asarray(m.reach_err_cm)[sel]
            reached = np.asarray(m.reached_z)[sel]
            ok = np.isfinite(err)
            cells[m.mode] = (
                float(np.median(err[ok])) if ok.any() else math.nan,
                float(np.median(reached[ok])) if ok.any() else math.nan,
            )
        rows.append((h, cells))
    return rows


def markdown_table(result: EvalResult | Sequence[ModeResult]) -> str:
    """The evaluation as markdown: the summary table per mode, then EE error by target height."""
    modes = result.modes if isinstance(result, EvalResult) else tuple(result)
    lines = []
    if isinstance(result, EvalResult):
        c = result.config
        lines += [
            f"Run `{result.run_dir}` (iteration {result.step}); "
            f"{len(c.ee_heights) * len(c.ee_distances) * len(c.ee_yaws)} EE targets "
            f"(world z {min(c.ee_heights):.2f}-{max(c.ee_heights):.2f} m) and "
            f"{len(c.twists)} base twists, {c.envs_per_point} episode(s) each, "
            f"{c.episode_seconds:g} s episodes, errors over the last {c.measure_seconds:g} s.",
            "",
        ]
    push = next((m.push_velocity for m in modes), math.nan)
    lines += [
        "| mode | controller | EE pos err median / p90 [cm] | EE ori err median / p90 [deg] "
        "| EE world sway median / p90 [cm] "
        "| vx err median / p90 [m/s] | yaw-rate err median / p90 [rad/s] | falls "
        f"| falls, pushes ≤ {_fmt(push, 2)} m/s | episodes |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in modes:
        lines.append(
            f"| {m.mode} | {m.controller} | {_fmt_stat(m.ee_pos_err_cm, 1)} "
            f"| {_fmt_stat(m.ee_ori_err_deg, 1)} | {_fmt_stat(m.ee_sway_cm, 1)} "
            f"| {_fmt_stat(m.vx_err, 3)} "
            f"| {_fmt_stat(m.yaw_rate_err, 3)} | {_pct(m.fall_rate)} "
            f"| {_pct(m.fall_rate_pushed)} | {m.episodes} |"
        )
    rows = height_table(modes)
    if rows:
        lines += [
            "",
            "EE position error [cm] / reached EE height [m] (medians) by commanded height:",
            "",
            "| commanded z [m] | " + " | ".join(m.mode for m in modes) + " |",
            "|---|" + "---|" * len(modes),
        ]
        for h, cells in rows:
            lines.append(
                f"| {h:.2f} | "
                + " | ".join(
                    f"{_fmt(cells[m.mode][0])} / {_fmt(cells[m.mode][1], 2)}" for m in modes
                )
                + " |"
            )
    return "\n".join(lines) + "\n"


_MODE_STYLE = {
    "whole_body": ("tab:blue", "o"),
    "decoupled": ("tab:orange", "s"),
    "arm_only": ("tab:green", "^"),
}


def workspace_plot(result: EvalResult | Sequence[ModeResult], path: str | Path) -> Path:
    """Reached vs commanded EE world height per mode, and EE error vs commanded height (PNG).

    Dots are episodes, lines the per-height medians; the dashed diagonal is perfect reaching.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    modes = result.modes if isinstance(result, EvalResult) else tuple(result)
    rows = height_table(modes)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.5))
    top = max([h for h, _ in rows] + [1.2]) + 0.1
    ax0.plot([0, top], [0, top], "k--", lw=1, label="commanded")
    ax0.axhline(0.0, color="0.5", lw=0.8)
    for i, m in enumerate(modes):
        color, marker = _MODE_STYLE.get(m.mode, (f"C{i}", "o"))
        # Small horizontal offsets per mode so overlapping episodes stay visible.
        dx = 0.012 * (i - (len(modes) - 1) / 2)
        z = np.asarray(m.commanded_z) + dx
        ax0.scatter(z, m.reached_z, s=12, alpha=0.35, color=color, marker=marker)
        ax1.scatter(z, m.reach_err_cm, s=12, alpha=0.35, color=color, marker=marker)
        hs = np.asarray([h for h, _ in rows]) + dx
        ax0.plot(hs, [c[m.mode][1] for _, c in rows], "-", marker=marker, color=color, label=m.mode)
        ax1.plot(hs, [c[m.mode][0] for _, c in rows], "-", marker=marker, color=color, label=m.mode)
    ax0.set_xlabel("commanded EE height above ground [m]")
    ax0.set_ylabel("reached EE height [m]")
    ax0.set_title("workspace: reached vs commanded height")
    ax0.set_xlim(0, top)
    ax0.set_ylim(-0.05, top)
    ax1.set_xlabel("commanded EE height above ground [m]")
    ax1.set_ylabel("EE position error [cm]")
    ax1.set_title("EE position error by target height")
    ax1.set_ylim(bottom=0)
    for a in (ax0, ax1):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    return save_figure(fig, path)


def write_report(result: EvalResult, out_dir: str | Path) -> dict[str, Path]:
    """Write `eval.json`, `eval.md` and `workspace.png` into `out_dir`; return their paths.

    Without matplotlib the plot is skipped with a warning (`workspace_plot` redraws it from the
    JSON: `workspace_plot(load_result(".../eval.json"), path)`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": out / "eval.json",
        "markdown": out / "eval.md",
        "workspace": out / "workspace.png",
    }
    paths["json"].write_text(json.dumps(result_to_dict(result), indent=2) + "\n")
    paths["markdown"].write_text(markdown_table(result))
    try:
        workspace_plot(result, paths["workspace"])
    except ImportError as e:  # a machine without matplotlib still gets the JSON and the table
        warnings.warn(f"workspace.png not written ({e}); replot from eval.json", stacklevel=2)
        del paths["workspace"]
    return paths
