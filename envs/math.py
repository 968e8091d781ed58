"""Rotations: (w, x, y, z) quaternions, rotation matrices, axis-angle and headings, batched over
leading axes.

Each function is written once for both array libraries: the namespace comes from the inputs
(`_xp`): a jax array (or tracer) among them selects `jax.numpy`, anything else `numpy`, in float64.
The MJX envs trace these under jit; host loops over C MuJoCo (teleop, the scripted experts, the
controllers) call them with numpy arrays and pay no jax dispatch per control step. jax itself is
never imported here, so `skills.interface` (and the JAX-free planner above it) can use
`wrap_angle`.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np

Array = Any
"""A numpy or jax array (or a Python scalar, read as numpy); results share the input's library."""


def _xp(*xs: Any) -> ModuleType:
    """The array namespace of the inputs: the first non-numpy one (jax.numpy), else numpy."""
    for x in xs:
        namespace = getattr(x, "__array_namespace__", None)
        if namespace is not None and (mod := namespace()) is not np:
            return mod
    return np


def _arr(x: Any, xp: ModuleType) -> Array:
    # Host math in double precision, as MuJoCo; jax arrays keep their dtype (float32 in the envs).
    return np.asarray(x, dtype=np.float64) if xp is np else xp.asarray(x)


def _components(x: Array) -> tuple[Array, ...]:
    """The entries along the last axis: (..., n) -> n arrays (...)."""
    return tuple(x[..., i] for i in range(x.shape[-1]))


def _stack(xp: ModuleType, xs: list[Array], axis: int) -> Array:
    """`xp.stack(xs, axis)`. A per-step host call stacks scalars (or rows of them) into a new
    leading axis, which `np.array` does several times faster than `np.stack` with equal values."""
    if xp is np and axis == -(np.ndim(xs[0]) + 1):
        return np.array(xs)
    return xp.stack(xs, axis=axis)


def quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product a * b of (..., 4) quaternions."""
    xp = _xp(a, b)
    aw, ax, ay, az = _components(_arr(a, xp))
    bw, bx, by, bz = _components(_arr(b, xp))
    return _stack(
        xp,
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def quat_conj(q: Array) -> Array:
    """(..., 4) conjugate (the inverse of a unit quaternion)."""
    xp = _xp(q)
    return _arr(q, xp) * xp.array([1.0, -1.0, -1.0, -1.0])


def quat_to_mat(q: Array) -> Array:
    """(..., 4) unit quaternion -> (..., 3, 3) rotation matrix."""
    xp = _xp(q)
    w, x, y, z = _components(_arr(q, xp))
    return _stack(
        xp,
        [
            _stack(xp, [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            _stack(xp, [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            _stack(xp, [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def mat_to_quat(m: Array) -> Array:
    """(..., 3, 3) rotation matrix -> (..., 4) unit quaternion with w >= 0 (branch-free, Shepperd)."""
    xp = _xp(m)
    m = _arr(m, xp)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    w = xp.sqrt(xp.maximum(0.0, 1 + m00 + m11 + m22)) / 2
    x = xp.sqrt(xp.maximum(0.0, 1 + m00 - m11 - m22)) / 2
    y = xp.sqrt(xp.maximum(0.0, 1 - m00 + m11 - m22)) / 2
    z = xp.sqrt(xp.maximum(0.0, 1 - m00 - m11 + m22)) / 2
    x = xp.copysign(x, m[..., 2, 1] - m[..., 1, 2])
    y = xp.copysign(y, m[..., 0, 2] - m[..., 2, 0])
    z = xp.copysign(z, m[..., 1, 0] - m[..., 0, 1])
    q = _stack(xp, [w, x, y, z], -1)
    return q / xp.linalg.norm(q, axis=-1, keepdims=True)


def rpy_to_quat(rpy: Array) -> Array:
    """(..., 3) roll, pitch, yaw (extrinsic x-y-z = intrinsic z-y'-x'') -> (..., 4) quaternion."""
    xp = _xp(rpy)
    rpy = _arr(rpy, xp)
    r, p, y = rpy[..., 0] / 2, rpy[..., 1] / 2, rpy[..., 2] / 2
    cr, sr, cp, sp, cy, sy = xp.cos(r), xp.sin(r), xp.cos(p), xp.sin(p), xp.cos(y), xp.sin(y)
    return _stack(
        xp,
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        -1,
    )


def axis_angle_to_mat(axis: Array, angle: Array) -> Array:
    """Rodrigues: rotation of `angle` (...,) [rad] about `axis` (..., 3), any length -> (..., 3, 3)."""
    xp = _xp(axis, angle)
    a = _arr(axis, xp)
    a = a / xp.linalg.norm(a, axis=-1, keepdims=True)
    x, y, z = _components(a)
    zero = xp.zeros_like(x)
    rows = [[zero, -z, y], [z, zero, -x], [-y, x, zero]]
    k = _stack(xp, [_stack(xp, r, -1) for r in rows], -2)
    angle = _arr(angle, xp)[..., None, None]
    return xp.eye(3) + xp.sin(angle) * k + (1 - xp.cos(angle)) * k @ k


def mat_to_rotvec(m: Array) -> Array:
    """(..., 3, 3) rotation -> (..., 3) rotation vector (axis * angle, angle in [0, pi])."""
    xp = _xp(m)
    q = mat_to_quat(m)
    # Shortest rotation: the sign of w is fixed >= 0 by mat_to_quat.
    vec = q[..., 1:]
    sin_half = xp.linalg.norm(vec, axis=-1, keepdims=True)
    angle = 2 * xp.arctan2(sin_half, q[..., :1])
    return xp.where(sin_half > 1e-9, vec / xp.maximum(sin_half, 1e-9) * angle, 2 * vec)


def yaw_of(q: Array) -> Array:
    """Heading angle (...,) [rad] of (..., 4) quaternions."""
    xp = _xp(q)
    w, x, y, z = _components(_arr(q, xp))
    return xp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def yaw_of_mat(m: Array) -> Array:
    """Heading (...,) [rad] of (..., 3, 3) rotations in a z-up frame: the angle of the rotated x
    axis in the xy plane."""
    xp = _xp(m)
    m = _arr(m, xp)
    return xp.arctan2(m[..., 1, 0], m[..., 0, 0])


def yaw_mat(yaw: Array) -> Array:
    """(...,) yaw -> (..., 3, 3) rotation about z."""
    xp = _xp(yaw)
    yaw = _arr(yaw, xp)
    c, s = xp.cos(yaw), xp.sin(yaw)
    zero, one = xp.zeros_like(yaw), xp.ones_like(yaw)
    rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return _stack(xp, [_stack(xp, r, -1) for r in rows], -2)


def wrap_angle(a: Array) -> Array:
    """Wrap angles [rad] to [-pi, pi); a Python float stays a Python float."""
    xp = _xp(a)
    return (a + xp.pi) % (2.0 * xp.pi) - xp.pi


def rotation_error(r_current: Array, r_target: Array) -> Array:
    """Axis-angle vector (..., 3) rotating `r_current` onto `r_target` (world frame), both (..., 3, 3)."""
    xp = _xp(r_current, r_target)
    r_current, r_target = _arr(r_current, xp), _arr(r_target, xp)
    return mat_to_rotvec(r_target @ xp.swapaxes(r_current, -1, -2))


def rotation_angle(r_a: Array, r_b: Array) -> Array:
    """Geodesic angle (...,) between rotation matrices [rad], in [0, pi]."""
    xp = _xp(r_a, r_b)
    r_a, r_b = _arr(r_a, xp), _arr(r_b, xp)
    cos = (xp.trace(xp.swapaxes(r_a, -1, -2) @ r_b, axis1=-2, axis2=-1) - 1) / 2
    return xp.arccos(xp.clip(cos, -1.0, 1.0))


def slerp(q0: Array, q1: Array, t: Array) -> Array:
    """Spherical interpolation between (..., 4) quaternions; t in [0, 1] broadcast over (...)."""
    xp = _xp(q0, q1, t)
    q0, q1 = _arr(q0, xp), _arr(q1, xp)
    dot = xp.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = xp.where(dot < 0, -q1, q1)
    dot = xp.abs(dot)
    t = _arr(t, xp)[..., None]
    theta = xp.arccos(xp.clip(dot, -1.0, 1.0))
    sin_theta = xp.sin(theta)
    safe = sin_theta > 1e-6
    w0 = xp.where(safe, xp.sin((1 - t) * theta) / xp.where(safe, sin_theta, 1.0), 1 - t)
    w1 = xp.where(safe, xp.sin(t * theta) / xp.where(safe, sin_theta, 1.0), t)
    q = w0 * q0 + w1 * q1
    return q / xp.linalg.norm(q, axis=-1, keepdims=True)
