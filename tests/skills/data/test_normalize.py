"""Normalisation statistics: values, the std floor, JSON round trip."""

from __future__ import annotations

import json

import numpy as np

from skills.data.normalize import NormStats, compute_norm_stats, dataset_norm_stats


def test_norm_stats(make_episode):
    a = np.array([[0.0, 1.0, 5.0], [2.0, 1.0, 7.0]])
    b = np.array([[4.0, 1.0, 9.0]])
    s = compute_norm_stats([a, b], min_std=1e-2)
    x = np.concatenate([a, b])
    np.testing.assert_allclose(s.mean, x.mean(0), rtol=1e-6)
    np.testing.assert_allclose(s.std, [x[:, 0].std(), 1e-2, x[:, 2].std()], rtol=1e-6)
    np.testing.assert_allclose(s.min, [0, 1, 5])
    np.testing.assert_allclose(s.max, [4, 1, 9])
    np.testing.assert_allclose(s.denormalize(s.normalize(x)), x, rtol=1e-6, atol=1e-6)
    assert np.allclose(s.normalize(x)[:, 1], 0.0)
    back = NormStats.from_json(json.loads(json.dumps(s.to_json())))
    np.testing.assert_array_equal(back.std, s.std)
    stats = dataset_norm_stats([make_episode(), make_episode(seed=1)], proprio="qpos")
    assert stats["state"].dim == 5 and stats["action"].dim == 11
