"""Evaluation reports on hand-made results (table, plot, JSON round trip)."""

import json
import math

import matplotlib.image
import numpy as np
import pytest

from wbc.eval.grid import EvalConfig
from wbc.eval.report import (
    load_result,
    markdown_table,
    result_from_dict,
    result_to_dict,
    workspace_plot,
    write_report,
)
from wbc.eval.stats import EvalResult, ModeResult, Stat


def _hand_made() -> EvalResult:
    z = (0.05, 0.05, 0.6, 0.6, 1.2, 1.2)

    def mode(name, reached, err, vx):
        return ModeResult(
            mode=name,
            controller=f"{name} controller",
            episodes=12,
            ee_pos_err_cm=Stat.of(np.asarray(err)),
            ee_ori_err_deg=Stat(median=10.0, p90=20.0, n=6),
            vx_err=None if vx is None else Stat(median=vx, p90=2 * vx, n=3),
            yaw_rate_err=None if vx is None else Stat(median=0.2, p90=0.3, n=3),
            fall_rate=0.0,
            fall_rate_pushed=0.25,
            push_velocity=0.5,
            commanded_z=z,
            reached_z=reached,
            reach_err_cm=err,
            ee_sway_cm=None if vx is None else Stat(median=1.5, p90=3.0, n=6),
        )

    modes = (
        mode(
            "whole_body", (0.07, 0.07, 0.6, 0.61, 1.18, 1.19), (2.0, 3.0, 1.0, 1.0, 2.0, 2.0), 0.05
        ),
        mode(
            "arm_only",
            (0.45, math.nan, 0.6, 0.6, 1.19, 1.2),
            (40.0, math.nan, 1.0, 1.0, 1.0, 1.0),
            None,
        ),
    )
    return EvalResult(config=EvalConfig().smoke(), modes=modes, run_dir="runs/x", step=7)


def test_markdown_table():
    md = markdown_table(_hand_made())
    lines = md.splitlines()
    wb = next(line for line in lines if line.startswith("| whole_body |"))
    arm = next(line for line in lines if line.startswith("| arm_only |"))
    assert "| 2.0 / 2.5 |" in wb  # median / p90 of (2, 3, 1, 1, 2, 2)
    assert "| 0.050 / 0.100 |" in wb and "25.0 %" in wb
    assert "| 1.5 / 3.0 |" in wb  # EE world sway
    assert arm.count("n/a") == 3  # no walk set (vx, yaw-rate); sway left out
    ground = next(line for line in lines if line.startswith("| 0.05 |"))
    assert "2.5 / 0.07" in ground and "40.0 / 0.45" in ground  # the NaN episode is left out
    assert "iteration 7" in md and "pushes ≤ 0.50 m/s" in md


def test_plot_and_json_roundtrip(tmp_path):
    result = _hand_made()
    png = workspace_plot(result, tmp_path / "ws.png")
    img = matplotlib.image.imread(png)
    assert img.shape[0] > 300 and img.shape[1] > 800
    assert img[..., :3].std() > 0.05  # not blank
    paths = write_report(result, tmp_path / "eval")
    assert all(p.exists() for p in paths.values())
    json.loads(paths["json"].read_text())  # strict JSON: NaN written as null
    assert "NaN" not in paths["json"].read_text()
    back = load_result(paths["json"])
    assert result_to_dict(back) == result_to_dict(result)
    assert math.isnan(back.mode("arm_only").reached_z[1])
    assert back.config == result.config
    assert result_from_dict(result_to_dict(result)).mode("whole_body").vx_err.median == 0.05
    with pytest.raises(FileNotFoundError, match="eval_wbc"):
        load_result(tmp_path / "missing.json")
