"""The arm IK's float32 numerics against float64 references: the orientation error at small and
large angles, and the damped least-squares step on Jacobians down to singular."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import math as rot
from wbc.ik import dls_step, mat_to_quat, rotation_error


def _rotvec_to_mat64(v):
    """Rodrigues in float64."""
    v = np.asarray(v, np.float64)
    theta = np.linalg.norm(v)
    if theta == 0:
        return np.eye(3)
    k = v / theta
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * kx + (1 - np.cos(theta)) * kx @ kx


def _pairs(angles, seed=0):
    """(current, target, true rotvec) with the error `angle` about a random axis."""
    rng = np.random.default_rng(seed)
    out = []
    for angle in angles:
        cur = _rotvec_to_mat64(rng.normal(size=3) * rng.uniform(0, 3))
        axis = rng.normal(size=3)
        v = angle * axis / np.linalg.norm(axis)
        out.append((cur, _rotvec_to_mat64(v) @ cur, v))
    return out


@pytest.mark.parametrize("angle", [1e-4, 2e-3, 0.03, 0.5, 2.0, 3.1])
def test_rotation_error_matches_float64(angle):
    """Within a few float32 ulps of the error angle (|v| * 1e-6 + 1e-6 rad), at every angle."""
    for cur, tgt, v in _pairs([angle] * 20):
        got = np.asarray(
            rotation_error(jnp.asarray(cur, jnp.float32), jnp.asarray(tgt, jnp.float32))
        )
        np.testing.assert_allclose(got, v, atol=1e-6 + 1e-6 * angle)


def test_small_errors_are_better_conditioned_than_the_branch_free_form():
    """The reason for `wbc.ik.rotation_error`: at small errors the branch-free quaternion of
    `envs.math` loses ~1e-4 rad where this one keeps ~1e-7 (same float32 inputs)."""
    pairs = _pairs([2e-3] * 200, seed=1)
    cur = jnp.asarray(np.stack([p[0] for p in pairs]), jnp.float32)
    tgt = jnp.asarray(np.stack([p[1] for p in pairs]), jnp.float32)
    v = np.stack([p[2] for p in pairs])
    ours = np.abs(np.asarray(rotation_error(cur, tgt)) - v).max()
    branch_free = np.abs(np.asarray(rot.rotation_error(cur, tgt)) - v).max()
    assert ours < 2e-6 and branch_free > 10 * ours, (ours, branch_free)


def test_mat_to_quat_round_trips_every_branch():
    """Rotations whose largest quaternion component is w, x, y or z in turn, and their signs."""
    for q in ([0.9, 0.1, -0.3, 0.2], [0.1, 0.9, 0.3, -0.2], [-0.2, 0.3, -0.9, 0.1],
              [0.05, -0.1, 0.2, -0.95], [0.0, 0.0, 0.0, 1.0]):  # fmt: skip
        q = np.asarray(q) / np.linalg.norm(q)
        want = q if q[0] >= 0 else -q
        got = np.asarray(mat_to_quat(jnp.asarray(rot.quat_to_mat(q), jnp.float32)))
        if want[0] == 0:  # 180 degrees: q and -q are the same rotation
            got = got * np.sign(got @ want)
        np.testing.assert_allclose(got, want, atol=1e-6)


def _dls64(jac, err, lam):
    j, e = np.asarray(jac, np.float64), np.asarray(err, np.float64)
    return j.T @ np.linalg.solve(j @ j.T + lam**2 * np.eye(6), e)


@pytest.mark.parametrize("sigma_min, tol", [(1.0, 5e-7), (0.1, 2e-6), (0.02, 1e-5), (0.0, 1e-5)])
def test_dls_step_matches_float64_down_to_singular(sigma_min, tol):
    """Jacobians with singular values 1.9 .. sigma_min (the arm's recorded poses reach 0.09),
    errors up to 0.5: the float32 step against float64 on the same float32 inputs. (Solving the
    normal equations by LU, as before, misses by 1.4e-5 / 4.1e-5 at sigma_min 0.1 / 0.02.)"""
    rng = np.random.default_rng(int(sigma_min * 100))
    worst = 0.0
    for _ in range(100):
        u, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        v, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        jac = ((u * np.linspace(1.9, sigma_min, 6)) @ v.T).astype(np.float32)
        err = (rng.uniform(-0.5, 0.5, 6) / np.sqrt(6)).astype(np.float32)
        got = np.asarray(dls_step(jnp.asarray(jac), jnp.asarray(err), 0.05))
        worst = max(worst, float(np.abs(got - _dls64(jac, err, 0.05)).max()))
    assert worst < tol, worst


def test_dls_step_clips_and_traces_under_vmap():
    rng = np.random.default_rng(0)
    jac = jnp.asarray(rng.normal(size=(4, 6, 6)), jnp.float32)
    err = jnp.asarray(rng.normal(size=(4, 6)), jnp.float32)
    got = jax.jit(jax.vmap(lambda j, e: dls_step(j, e, 0.05, max_step=0.3)))(jac, err)
    assert got.shape == (4, 6) and float(jnp.abs(got).max()) <= np.float32(0.3)
    free = np.stack(
        [_dls64(j, e, 0.05) for j, e in zip(np.asarray(jac), np.asarray(err), strict=True)]
    )
    np.testing.assert_allclose(np.asarray(got), np.clip(free, -0.3, 0.3), atol=1e-5)
