"""Action chunks: clamping and the pad mask, per episode and over concatenated episodes."""

from __future__ import annotations

import numpy as np
import pytest

from skills.data.chunks import action_chunk, flat_chunk_indices


def test_chunking():
    action = np.arange(5 * 2, dtype=np.float32).reshape(5, 2)
    chunk, pad = action_chunk(action, 3, 4)
    np.testing.assert_array_equal(chunk, action[[3, 4, 4, 4]])
    assert pad.tolist() == [False, False, True, True]
    chunk, pad = action_chunk(action, 0, 3)
    np.testing.assert_array_equal(chunk, action[:3])
    assert not pad.any()
    with pytest.raises(ValueError):
        action_chunk(action, 5, 2)
    # Two episodes of lengths 3 and 2 on one axis: global frames 0..4.
    idx, pad = flat_chunk_indices([3, 2], np.array([1, 2, 3, 4]), 3)
    assert idx.tolist() == [[1, 2, 2], [2, 2, 2], [3, 4, 4], [4, 4, 4]]
    assert pad.tolist() == [
        [False, False, True],
        [False, True, True],
        [False, False, True],
        [False, True, True],
    ]
