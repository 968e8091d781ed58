"""Damped-least-squares inverse kinematics for the arm: the orientation error and the DLS step.

Both are float32 numerics that must agree between two traces of the same function (the
training-time jit and the exported step), so each is written to be well conditioned there:

- `rotation_error` reads the axis-angle of R_target R_current^T from a quaternion built by
  Shepperd's method with its branch chosen (the largest of w, x, y, z is taken by a square root,
  the others from off-diagonal sums and differences). The branch-free form,
  `envs.math.mat_to_quat`, takes every component by a square root of 1 +- diagonal terms, so a
  small component c comes from a difference of O(1) numbers near 4 c^2: for a 0.002 rad error
  about one axis, 1 ulp of a rotation entry moves it by ~1e-4 rad. Small errors are the IK's
  common case (the arm holding a target), and that is where the two traces of the WBC step
  disagreed by up to 8e-5 rad under 1-ulp input differences (docs/notes/deploy.md).
- `dls_step` solves the damped least-squares problem min |J dq - e|^2 + lambda^2 |dq|^2 by a QR
  factorisation of [J; lambda I], whose condition number is the square root of that of the
  normal equations (J J^T + lambda^2 I, up to ~1.4e3 on the arm's recorded poses).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def mat_to_quat(m: jax.Array) -> jax.Array:
    """(..., 3, 3) rotation -> (..., 4) unit quaternion (w, x, y, z), w >= 0, by Shepperd's method:
    the largest component from the trace or a diagonal entry, the other three from off-diagonal
    sums and differences divided by it, so no component is a square root of a cancellation."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    d21, d02, d10 = (
        m[..., 2, 1] - m[..., 1, 2],
        m[..., 0, 2] - m[..., 2, 0],
        m[..., 1, 0] - m[..., 0, 1],
    )
    s01, s02, s12 = (
        m[..., 0, 1] + m[..., 1, 0],
        m[..., 0, 2] + m[..., 2, 0],
        m[..., 1, 2] + m[..., 2, 1],
    )
    # 4 c^2 for each component c, all from the diagonal; the largest is >= 1, well away from 0.
    four = jnp.stack(
        [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1
    )
    big = jnp.argmax(four, axis=-1)
    r = jnp.sqrt(jnp.maximum(jnp.max(four, axis=-1), 1e-12))  # 2 c of the largest component
    branches = jnp.stack(
        [
            jnp.stack([r * r, d21, d02, d10], -1),  # w largest
            jnp.stack([d21, r * r, s01, s02], -1),  # x largest
            jnp.stack([d02, s01, r * r, s12], -1),  # y largest
            jnp.stack([d10, s02, s12, r * r], -1),  # z largest
        ],
        -2,
    )  # (..., 4 branches, 4 components), each 2 c * (2 c_largest)
    q = jnp.take_along_axis(branches, big[..., None, None], axis=-2)[..., 0, :] / (2 * r[..., None])
    q = jnp.where(q[..., :1] < 0, -q, q)
    return q / jnp.linalg.norm(q, axis=-1, keepdims=True)


def rotation_error(r_current: jax.Array, r_target: jax.Array) -> jax.Array:
    """(..., 3) axis-angle vector (angle in [0, pi]) rotating `r_current` onto `r_target`, both
    (..., 3, 3) in the world frame: `envs.math.rotation_error`, well conditioned at small angles."""
    q = mat_to_quat(r_target @ jnp.swapaxes(r_current, -1, -2))
    vec = q[..., 1:]
    sin_half = jnp.linalg.norm(vec, axis=-1, keepdims=True)
    angle = 2 * jnp.arctan2(sin_half, q[..., :1])
    # angle / sin_half -> 2 / w as the angle -> 0; exactly 0 only for the identity.
    return jnp.where(sin_half > 0, vec * (angle / jnp.where(sin_half > 0, sin_half, 1.0)), 2 * vec)


def dls_step(
    jac: jax.Array, err: jax.Array, damping: float, max_step: float | None = None
) -> jax.Array:
    """One damped-least-squares step dq = J^T (J J^T + lambda^2 I)^-1 e.

    Computed as the least-squares solution of [J; lambda I] dq = [e; 0] by QR (module docstring).

    Args:
      jac: (6, n) stacked [translational; rotational] Jacobian of the EE w.r.t. the arm joints.
      err: (6,) [position error (m); axis-angle orientation error (rad)], world frame.
      damping: lambda (VBC uses 0.05).
      max_step: optional clip of |dq| per joint [rad].

    Returns:
      (n,) joint increment.
    """
    n = jac.shape[1]
    a = jnp.concatenate([jac, damping * jnp.eye(n, dtype=jac.dtype)], axis=0)  # (6 + n, n)
    b = jnp.concatenate([err, jnp.zeros(n, err.dtype)])  # (6 + n,)
    q, r = jnp.linalg.qr(a)  # reduced: q (6 + n, n), r (n, n), r nonsingular for damping > 0
    dq = jax.scipy.linalg.solve_triangular(r, q.T @ b, lower=False)
    if max_step is not None:
        dq = jnp.clip(dq, -max_step, max_step)
    return dq
