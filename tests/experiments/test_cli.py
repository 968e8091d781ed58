"""`experiments/cli.py`: the number-list parser, presets, `ControllerArgs`, and every script's
`--help` from another folder (repo-rooted defaults, `experiments.*` importable)."""

import dataclasses
import os
import subprocess
import sys
from pathlib import Path
from typing import Annotated

import pytest

from experiments.cli import (
    DEFAULT_WBC_CHECKPOINT,
    REPO_ROOT,
    ControllerArgs,
    Flat,
    parse,
    parse_numbers,
    parse_with_preset,
)

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = sorted(p.name for p in (ROOT / "experiments").glob("*.py") if p.name[0] != "_")
LIBRARY = ("cli.py", "timing.py", "skill_steps.py")  # modules shared by the scripts


@dataclasses.dataclass(frozen=True)
class _Args:
    heights: tuple[float, ...] = (0.3, 0.45)
    counts: tuple[int, ...] = (8,)
    preset: str = "default"
    control: Annotated[ControllerArgs, Flat] = ControllerArgs()

    def __post_init__(self):
        if min(self.heights) <= 0:
            raise ValueError("heights must be > 0")


def test_number_lists_take_commas_and_spaces(capsys):
    assert parse_numbers(["0.3,0.45", "0.6"]) == (0.3, 0.45, 0.6)
    assert parse_numbers(["1024,4096"], int) == (1024, 4096)
    with pytest.raises(ValueError, match="not comma-separated numbers: '0.3,high'"):
        parse_numbers(["0.3,high"])
    a = parse(_Args, ["--heights", "0.3,0.6", "--counts", "16", "32"])
    assert a.heights == (0.3, 0.6) and a.counts == (16, 32)
    assert parse(_Args, ["--heights", "0.3", "0.6"]).heights == (0.3, 0.6)
    assert parse(_Args, []) == _Args()
    with pytest.raises(SystemExit):
        parse(_Args, ["--counts", "1.5"])
    assert "not comma-separated numbers" in capsys.readouterr().err


def test_the_configs_own_errors_reach_the_caller():
    with pytest.raises(ValueError, match="heights must be > 0"):
        parse(_Args, ["--heights", "-1"])
    with pytest.raises(ValueError, match="--arm-residual-gain applies to --controller wbc only"):
        parse(_Args, ["--controller", "decoupled", "--arm-residual-gain", "0.5"])


def test_presets_set_the_defaults_that_flags_override():
    presets = {"default": _Args, "small": lambda: _Args(heights=(0.1,), counts=(2,))}
    a = parse_with_preset(_Args, presets, ["--preset", "small", "--counts", "4"])
    assert (a.preset, a.heights, a.counts) == ("small", (0.1,), (4,))
    assert parse_with_preset(_Args, presets, []) == _Args()
    with pytest.raises(SystemExit):
        parse_with_preset(_Args, presets, ["--preset", "huge"])


def test_controller_args_gain_and_checkpoint():
    from wbc.controller import DEMO_ARM_RESIDUAL_GAIN, DecoupledController

    assert DEFAULT_WBC_CHECKPOINT == ROOT / "checkpoints" / "wbc" and REPO_ROOT == ROOT
    assert DEFAULT_WBC_CHECKPOINT.is_absolute() and DEFAULT_WBC_CHECKPOINT.is_dir()
    wbc = ControllerArgs()
    assert wbc.gain(demo=True) == DEMO_ARM_RESIDUAL_GAIN and wbc.gain(demo=False) is None
    assert ControllerArgs(arm_residual_gain=0.5).gain(demo=True) == 0.5
    decoupled = ControllerArgs(controller="decoupled")
    assert decoupled.gain(demo=True) is None
    assert isinstance(decoupled.make(demo=True), DecoupledController)
    with pytest.raises(ValueError, match="applies to --controller wbc only, not 'decoupled'"):
        ControllerArgs(controller="decoupled", arm_residual_gain=1.0)


@pytest.mark.slow
@pytest.mark.parametrize("script", [s for s in SCRIPTS if s not in LIBRARY])
def test_every_script_answers_help_from_another_folder(script, tmp_path):
    """Run as `python experiments/<script>.py --help` outside the repo, without PYTHONPATH."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / script), "--help"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "usage:" in r.stdout
    # A WBC `--checkpoint` defaults to the repo's shipped WBC (the sim CLIP scripts' is a CLIP run).
    if "--checkpoint" in r.stdout and "simclip" not in script:
        assert str(ROOT / "checkpoints" / "wbc") in " ".join(r.stdout.split())
