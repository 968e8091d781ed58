"""`experiments/train_wbc.py --reward NAME=VALUE` overrides reward scales, and rejects bad input."""

import importlib.util
import sys
from pathlib import Path

import pytest

from wbc.task import RewardScales

ROOT = Path(__file__).resolve().parents[1]


def _train_wbc():
    spec = importlib.util.spec_from_file_location("train_wbc", ROOT / "experiments/train_wbc.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve string annotations through it
    spec.loader.exec_module(module)
    return module


def test_reward_overrides_apply_and_reject_bad_items():
    override = _train_wbc().override_reward_scales
    base = RewardScales()
    out = override(base, ("tracking_ee_pos_fine=2.0", "alive=-1"))
    assert out.tracking_ee_pos_fine == 2.0 and out.alive == -1.0
    assert out.tracking_lin_vel == base.tracking_lin_vel
    assert override(base, ()) == base
    with pytest.raises(ValueError, match="NAME one of"):
        override(base, ("no_such_term=1",))
    with pytest.raises(ValueError, match="NAME=VALUE"):
        override(base, ("alive",))
    with pytest.raises(ValueError, match="not a number"):
        override(base, ("alive=abc",))
