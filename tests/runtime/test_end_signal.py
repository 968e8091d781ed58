"""End labels, the sliding-window end detector and temporal ensembling, on hand-made sequences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from runtime.end_signal import EndDetector, end_detector_step
from runtime.ensemble import TemporalEnsembler
from skills.data.episodes import END_FRAMES, end_labels


def _run(probs, **kw):
    det = EndDetector(**kw)
    return [det.update(p) for p in probs]


def test_end_label_buffer():
    labels = end_labels(25)
    assert END_FRAMES == 10
    assert labels.tolist() == [0] * 15 + [1] * 10


def test_detector_window():
    assert not any(_run([0.9] * 9))  # 9 high: keep going
    stops = _run([0.9] * 10)
    assert stops == [False] * 9 + [True]  # the 10th consecutive high stops
    # A dip resets the count: 9 high, one low, 9 high -> no stop; one more -> stop.
    seq = [0.95] * 9 + [0.5] + [0.95] * 9
    assert not any(_run(seq))
    assert _run(seq + [0.95])[-1]
    # tau is strict: exactly 0.8 is not above it.
    assert not any(_run([0.8] * 20))
    assert _run([0.81] * 10)[-1]


def test_detector_reset_and_validation():
    det = EndDetector(window=2)
    det.update(0.9)
    det.reset()
    assert not det.update(0.9) and det.update(0.9)
    with pytest.raises(ValueError, match="tau"):
        EndDetector(tau=1.5)
    with pytest.raises(ValueError, match="window"):
        EndDetector(window=0)


def test_pure_detector_matches_class():
    rng = np.random.default_rng(0)
    probs = np.where(rng.random(200) < 0.85, 0.9, 0.1).astype(np.float32)

    def body(count, p):
        count, stop = end_detector_step(count, p, tau=0.8, window=10)
        return count, stop

    _, stops = jax.lax.scan(body, jnp.zeros((), jnp.int32), jnp.asarray(probs))
    assert np.asarray(stops).tolist() == _run(probs)
    assert np.asarray(stops).any()


def test_temporal_ensembler():
    k = 3
    ens = TemporalEnsembler(0.0, k)  # m = 0: plain mean of the overlapping predictions
    chunks = [np.arange(k)[:, None] + 10.0 * t + np.zeros((k, 2)) for t in range(5)]
    out = [ens.update(c, end_prob=np.full(k, t / 10))[0] for t, c in enumerate(chunks)]
    # step t is predicted by chunk s (s <= t < s + k) at index t - s: value 10 s + (t - s)
    for t in range(5):
        preds = [10.0 * s + (t - s) for s in range(max(0, t - k + 1), t + 1)]
        np.testing.assert_allclose(out[t], np.mean(preds))

    m = 0.5
    ens = TemporalEnsembler(m, k)
    rng = np.random.default_rng(1)
    chunks = [rng.normal(size=(k, 2)) for _ in range(6)]
    got = [ens.update(c)[0] for c in chunks]
    for t in range(6):
        srcs = list(range(max(0, t - k + 1), t + 1))  # oldest first
        w = np.exp(-m * np.arange(len(srcs)))
        ref = sum(wi * chunks[s][t - s] for wi, s in zip(w, srcs, strict=True)) / w.sum()
        np.testing.assert_allclose(got[t], ref, rtol=1e-6)
    _, end = TemporalEnsembler(0.0, 2).update(np.zeros((2, 1)), np.array([0.3, 0.7]))
    assert end == pytest.approx(0.3)
    with pytest.raises(ValueError, match="expected 3"):
        TemporalEnsembler(0.0, 3).update(np.zeros((2, 1)))
