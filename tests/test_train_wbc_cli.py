"""`experiments/train_wbc.py --reward NAME=VALUE` overrides reward scales, and rejects bad input."""

import pytest

from experiments.train_wbc import override_reward_scales
from wbc.task import RewardScales


def test_reward_overrides_apply_and_reject_bad_items():
    base = RewardScales()
    out = override_reward_scales(base, ("tracking_ee_pos_fine=1.5", "alive=-1"))
    assert out.tracking_ee_pos_fine == 1.5 and out.alive == -1.0
    assert out.tracking_lin_vel == base.tracking_lin_vel
    assert override_reward_scales(base, ()) == base
    with pytest.raises(ValueError, match="NAME one of"):
        override_reward_scales(base, ("no_such_term=1",))
    with pytest.raises(ValueError, match="NAME=VALUE"):
        override_reward_scales(base, ("alive",))
    with pytest.raises(ValueError, match="not a number"):
        override_reward_scales(base, ("alive=abc",))
