"""InfoNCE and the grounding loss on hand-made cases."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from skills.encoders.simclip.loss import grounding_loss, info_nce, patch_coverage


def test_info_nce_3x3_identity_by_hand():
    # Orthonormal pairs at temperature 1: every row/column is softmax(1, 0, 0) at the positive.
    emb = jnp.eye(3)
    loss, m = info_nce(emb, emb, jnp.asarray(0.0))
    assert float(loss) == pytest.approx(math.log(math.e + 2) - 1, rel=1e-6)
    assert float(m["acc_i2t"]) == 1.0 and float(m["acc_t2i"]) == 1.0


def test_info_nce_3x3_asymmetric_by_hand():
    img = jnp.asarray([[1.0, 0.0], [0.0, 2.0], [3.0, 3.0]])
    txt = jnp.asarray([[1.0, 1.0], [0.0, 1.0], [1.0, 0.0]])
    scale = math.log(2.0)
    # cosines written out: img rows (1,0), (0,1), (1,1)/sqrt2; txt rows (1,1)/sqrt2, (0,1), (1,0)
    r = 1 / math.sqrt(2)
    cos = np.array([[r, 0, 1], [r, 1, 0], [1, r, r]])
    logits = 2.0 * cos
    i2t = -np.mean([logits[i, i] - math.log(np.exp(logits[i]).sum()) for i in range(3)])
    t2i = -np.mean([logits[j, j] - math.log(np.exp(logits[:, j]).sum()) for j in range(3)])
    loss, m = info_nce(img, txt, jnp.asarray(scale))
    assert float(loss) == pytest.approx(0.5 * (i2t + t2i), rel=1e-5)
    assert float(m["temperature"]) == pytest.approx(0.5)


def test_info_nce_multi_positive_splits_the_target():
    img = jnp.eye(3)
    txt = jnp.eye(3)
    pos = jnp.asarray([[1, 1, 0], [1, 1, 0], [0, 0, 1]], bool)
    loss, _ = info_nce(img, txt, jnp.asarray(0.0), pos)
    lse = math.log(math.e + 2)
    row01 = -(0.5 * (1 - lse) + 0.5 * (0 - lse))  # half the target on the diagonal, half beside
    expected = (2 * row01 + (lse - 1)) / 3
    assert float(loss) == pytest.approx(expected, rel=1e-6)


def test_patch_coverage_counts_pixels_per_patch():
    labels = np.zeros((1, 4, 4), np.uint8)
    labels[0, 0, 0] = 1  # one pixel of slot 0 in the top-left 2x2 patch
    labels[0, 2:, 2:] = 2  # slot 1 fills the bottom-right patch
    cover = np.asarray(patch_coverage(jnp.asarray(labels), slots=2, patch=2))
    assert cover.shape == (1, 2, 2, 2)
    np.testing.assert_allclose(cover[0, 0], [[0.25, 0], [0, 0]])
    np.testing.assert_allclose(cover[0, 1], [[0, 0], [0, 1.0]])


def test_grounding_loss_prefers_the_covered_patch():
    text = jnp.asarray([[[1.0, 0.0]]])  # (B=1, K=1, D=2)
    cover = jnp.zeros((1, 1, 2, 2)).at[0, 0, 1, 0].set(1.0)
    right = jnp.zeros((1, 2, 2, 2)).at[0, :, :, 1].set(1.0).at[0, 1, 0].set(jnp.asarray([1.0, 0.0]))
    wrong = jnp.zeros((1, 2, 2, 2)).at[0, :, :, 1].set(1.0).at[0, 0, 1].set(jnp.asarray([1.0, 0.0]))
    good, m_good = grounding_loss(right, text, cover, 10.0)
    bad, m_bad = grounding_loss(wrong, text, cover, 10.0)
    assert float(good) < float(bad)
    assert float(m_good["point_acc"]) == 1.0 and float(m_bad["point_acc"]) == 0.0
    # By hand, at scale 1: softmax over patches with logits (0, 0, 1, 0), target the third.
    at_one, _ = grounding_loss(right, text, cover, 1.0)
    assert float(at_one) == pytest.approx(math.log(math.e + 3) - 1, rel=1e-5)
