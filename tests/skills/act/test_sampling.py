"""Batches draw failed episodes' frames at most at the configured share."""

import numpy as np
import pytest

from skills.act.sampling import FramePools
from skills.act.train import TrainConfig


def _pools(n_ok: int, n_failed: int, cap: float) -> FramePools:
    imitate = np.concatenate([np.ones(n_ok), np.zeros(n_failed)]).astype(np.float32)
    return FramePools.make(np.arange(n_ok + n_failed), imitate, cap)


def _failed_share(pools: FramePools, n_ok: int, steps: int = 400, batch: int = 32) -> float:
    rng = np.random.default_rng(0)
    drawn = np.concatenate([pools.draw(rng, batch) for _ in range(steps)])
    return float(np.mean(drawn >= n_ok))


def test_failures_that_outnumber_successes_are_capped():
    pools = _pools(1000, 2000, cap=0.25)  # 2 of 3 frames failed, as the trash set
    assert pools.failed_share == 0.25
    assert _failed_share(pools, 1000) == pytest.approx(0.25, abs=0.02)


def test_failures_below_the_cap_keep_their_frame_share():
    pools = _pools(3000, 1000, cap=0.5)
    assert pools.failed_share == pytest.approx(0.25)
    assert _failed_share(pools, 3000) == pytest.approx(0.25, abs=0.02)


def test_cap_zero_draws_successes_only_and_batches_are_sorted():
    pools = _pools(100, 100, cap=0.0)
    batch = pools.draw(np.random.default_rng(1), 64)
    assert len(batch) == 64 and np.all(batch < 100) and np.all(np.diff(batch) >= 0)


def test_only_the_training_pool_is_drawn():
    imitate = np.array([1, 1, 0, 0, 1, 0], np.float32)
    pools = FramePools.make(np.array([0, 2, 3]), imitate, 1.0)  # frames 1, 4, 5: other split
    drawn = np.concatenate([pools.draw(np.random.default_rng(s), 16) for s in range(20)])
    assert set(drawn.tolist()) <= {0, 2, 3}


def test_no_imitate_array_or_no_success_draws_the_whole_pool():
    assert _failed_share(FramePools.make(np.arange(50), None, 0.1), 50) == 0.0
    pools = FramePools.make(np.arange(10), np.zeros(10, np.float32), 0.1)
    assert len(pools.draw(np.random.default_rng(0), 8)) == 8


@pytest.mark.parametrize("share", [-0.1, 1.5])
def test_share_outside_unit_interval_is_rejected(share):
    with pytest.raises(ValueError, match="max_failed_share"):
        TrainConfig(max_failed_share=share)
