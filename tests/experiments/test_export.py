"""`experiments/export.py`: the subcommand dispatch and the `wbc` flags and checks, without
exporting (the export itself is tested in tests/wbc/test_export.py)."""

from pathlib import Path

import pytest

from experiments import export as script
from experiments.cli import DEFAULT_WBC_CHECKPOINT, parse
from wbc.export import ExportConfig


def test_wbc_flags_reach_the_export_config():
    args = parse(script.WBCArgs, ["runs/x", "--out", "/tmp/a", "--arm-residual-gain", "0",
                                  "--platforms", "cpu", "--golden-steps", "8"])  # fmt: skip
    assert args.run_dir == Path("runs/x") and args.out == Path("/tmp/a")
    assert args.export == ExportConfig(arm_residual_gain=0.0, platforms=("cpu",), golden_steps=8)


def test_defaults_export_cpu_and_cuda():
    args = parse(script.WBCArgs, [str(DEFAULT_WBC_CHECKPOINT), "--out", "a"])
    assert args.export.platforms == ("cpu", "cuda")


@pytest.mark.parametrize("argv", [[], ["skill-typo", "x"], ["--out", "a"]])
def test_unknown_or_missing_kind_is_a_usage_error(argv, capsys):
    assert script.main(argv) == 2
    assert "usage: export.py {wbc,skill,shipped}" in capsys.readouterr().err


def test_help_lists_the_kinds(capsys):
    assert script.main(["--help"]) == 0
    assert "wbc" in capsys.readouterr().out


def test_not_a_run_folder_is_an_error(tmp_path, capsys):
    assert script.main(["wbc", str(tmp_path), "--out", str(tmp_path / "a")]) == 2
    assert "not a train_wbc run directory" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()


def test_bad_export_config_is_an_error(capsys):
    argv = ["wbc", str(DEFAULT_WBC_CHECKPOINT), "--out", "a", "--golden-steps", "0"]
    assert script.main(argv) == 2
    assert "golden_steps" in capsys.readouterr().err


def test_skill_kind_reaches_the_skill_exporter(capsys):
    """`export.py skill ...` parses the skill exporter's own flags (its --help exits 0)."""
    with pytest.raises(SystemExit) as e:
        script.main(["skill", "--help"])
    assert e.value.code == 0
    assert "--golden-frames" in capsys.readouterr().out


def test_shipped_refuses_a_wbc_folder_that_is_not_a_run(tmp_path, capsys):
    argv = ["shipped", "--out", str(tmp_path / "a"), "--wbc", str(tmp_path)]
    assert script.main(argv) == 2
    assert "not a train_wbc run directory" in capsys.readouterr().err
    assert script.main(["shipped", "--out", str(tmp_path / "a"), "--skill", "pick=door_open"]) == 2
    assert "does not train 'pick'" in capsys.readouterr().err
