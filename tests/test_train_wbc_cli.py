"""`experiments/train_wbc.py --reward / --command NAME=VALUE` override config numbers, and reject
bad input."""

import pytest

from experiments.train_wbc import override_scalars
from wbc.task import CommandConfig, RewardScales


def test_reward_overrides_apply_and_reject_bad_items():
    base = RewardScales()
    out = override_scalars(base, ("tracking_ee_pos_fine=1.5", "alive=-1"), "--reward")
    assert out.tracking_ee_pos_fine == 1.5 and out.alive == -1.0
    assert out.tracking_lin_vel == base.tracking_lin_vel
    assert override_scalars(base, (), "--reward") == base
    with pytest.raises(ValueError, match="--reward .*NAME one of"):
        override_scalars(base, ("no_such_term=1",), "--reward")
    with pytest.raises(ValueError, match="NAME=VALUE"):
        override_scalars(base, ("alive",), "--reward")
    with pytest.raises(ValueError, match="not a number"):
        override_scalars(base, ("alive=abc",), "--reward")


def test_command_overrides_take_number_fields_only():
    base = CommandConfig()
    out = override_scalars(base, ("top_down_prob=0.3", "gripper_close_prob=0.5"), "--command")
    assert (out.top_down_prob, out.gripper_close_prob) == (0.3, 0.5)
    with pytest.raises(ValueError, match="--command 'ee_radius=1'"):  # a tuple field
        override_scalars(base, ("ee_radius=1",), "--command")
    with pytest.raises(ValueError, match="not in \\[0, 1\\]"):  # the config's own check
        override_scalars(base, ("top_down_prob=3",), "--command")


def test_init_from_and_resume_are_exclusive():
    from experiments.train_wbc import Args, main

    with pytest.raises(ValueError, match="--init-from starts a new run"):
        main(Args(preset="smoke", init_from="checkpoints/wbc", resume="runs/wbc/x"))
