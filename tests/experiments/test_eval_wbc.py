"""The eval_wbc CLI: its argument checks on bad run folders, number lists and gains."""

import importlib
from pathlib import Path

import pytest


def _eval_script():
    return importlib.import_module("experiments.eval_wbc")


def test_cli_rejects_bad_run_dirs(tmp_path, capsys):
    script = _eval_script()
    assert script.main([str(tmp_path / "missing")]) == 2
    assert "is not a directory" in capsys.readouterr().err
    assert script.main([str(tmp_path)]) == 2
    assert "not a train_wbc run directory" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        script.parse_args([str(tmp_path), "--ee-heights", "0.3,high"])
    assert "not comma-separated numbers" in capsys.readouterr().err
    a = script.parse_args(
        [str(tmp_path), "--reach-orientation", "top_down", "--ee-heights", "0.3,0.6"]
    )
    assert a.grid.reach_orientation == "top_down" and a.grid.ee_heights == (0.3, 0.6)


def test_cli_rejects_a_negative_arm_residual_gain(capsys):
    """The shipped checkpoint folder is a run directory; a negative gain is named, not run."""
    shipped = Path(__file__).resolve().parents[2] / "checkpoints" / "wbc"
    assert _eval_script().main([str(shipped), "--arm-residual-gain", "-1"]) == 2
    assert "arm_residual_gain must be >= 0" in capsys.readouterr().err
