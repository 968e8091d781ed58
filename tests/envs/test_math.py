"""`envs.math`: one rotation library for numpy (host loops) and jax (jitted envs)."""

import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import math as rot


def _random_quats(n: int, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q * np.sign(q[:, :1])  # w >= 0, as mat_to_quat returns


def test_numpy_in_numpy_out_in_double_jax_in_jax_out():
    q = _random_quats(8)
    m_np = rot.quat_to_mat(q.astype(np.float32))
    assert isinstance(m_np, np.ndarray) and m_np.dtype == np.float64
    m_jax = rot.quat_to_mat(jnp.asarray(q, jnp.float32))
    assert isinstance(m_jax, jax.Array) and m_jax.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(m_jax), m_np, atol=1e-6)
    # A jax array among numpy arguments selects jax (the envs mix constants with traced values).
    assert isinstance(rot.quat_mul(q, jnp.asarray(q)), jax.Array)
    # Under jit the tracers select jax too.
    out = jax.jit(rot.rotation_error)(jnp.asarray(m_np), jnp.asarray(m_np[::-1]))
    np.testing.assert_allclose(np.asarray(out), rot.rotation_error(m_np, m_np[::-1]), atol=1e-4)


def test_quaternion_matrix_round_trip_and_products():
    q = _random_quats(16, seed=1)
    m = rot.quat_to_mat(q)
    np.testing.assert_allclose(
        m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape), atol=1e-12
    )
    np.testing.assert_allclose(rot.mat_to_quat(m), q, atol=1e-7)  # branch-free: ~sqrt(eps) floor
    # The product of quaternions is the product of their matrices; the conjugate inverts.
    np.testing.assert_allclose(rot.quat_to_mat(rot.quat_mul(q, q[::-1])), m @ m[::-1], atol=1e-12)
    ident = rot.quat_mul(q, rot.quat_conj(q))
    np.testing.assert_allclose(ident, np.broadcast_to([1.0, 0, 0, 0], q.shape), atol=1e-12)


def test_axis_angle_by_hand():
    rz = rot.axis_angle_to_mat([0, 0, 2.0], math.pi / 2)  # the axis need not be unit
    np.testing.assert_allclose(rz, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(rot.yaw_mat(math.pi / 2), rz, atol=1e-15)
    assert rot.yaw_of_mat(rz) == pytest.approx(math.pi / 2)
    assert rot.yaw_of(rot.mat_to_quat(rz)) == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(
        rot.rpy_to_quat([0.0, 0.0, math.pi / 2]), rot.mat_to_quat(rz), atol=1e-12
    )
    # Rotation vectors: axis * angle, including at 0 and near pi.
    for axis, angle in (([1.0, 2.0, 3.0], 0.7), ([0.0, 1.0, 0.0], 0.0), ([0.0, 0.0, 1.0], 3.1)):
        r = rot.axis_angle_to_mat(axis, angle)
        unit = np.asarray(axis) / np.linalg.norm(axis)
        np.testing.assert_allclose(rot.mat_to_rotvec(r), unit * angle, atol=1e-7)
        assert rot.rotation_angle(np.eye(3), r) == pytest.approx(angle, abs=1e-7)
    # rotation_error rotates the current frame onto the target.
    r0, r1 = rot.axis_angle_to_mat([1, 0, 0], 0.3), rot.axis_angle_to_mat([0, 1, 1], 0.5)
    err = rot.rotation_error(r0, r1)
    np.testing.assert_allclose(rot.axis_angle_to_mat(err, np.linalg.norm(err)) @ r0, r1, atol=1e-12)


def test_wrap_angle_and_slerp():
    assert rot.wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert rot.wrap_angle(7.0) == pytest.approx(7.0 - 2 * math.pi)
    assert type(rot.wrap_angle(0.5)) is float  # the planner's poses stay plain floats
    np.testing.assert_allclose(
        rot.wrap_angle(np.array([-4.0, 0.1, 4.0])), [-4.0 + 2 * math.pi, 0.1, 4.0 - 2 * math.pi]
    )
    q0, q1 = _random_quats(2, seed=2)
    np.testing.assert_allclose(rot.slerp(q0, q1, 0.0), q0, atol=1e-12)
    mid = rot.slerp(q0, q1, 0.5)
    a0 = rot.rotation_angle(rot.quat_to_mat(q0), rot.quat_to_mat(mid))
    a1 = rot.rotation_angle(rot.quat_to_mat(mid), rot.quat_to_mat(q1))
    assert a0 == pytest.approx(a1, abs=1e-9)


def test_importing_the_library_loads_no_jax():
    code = "import sys, envs.math; print('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
