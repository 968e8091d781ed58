"""Reward and cost terms: pure functions of arrays, each returning a (...,) value >= 0.

The sign lives in the scale (`wbc.task.RewardScales`), so a cost term returns a positive penalty
and gets a negative scale. Shapes are per env; leading batch axes broadcast.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def tracking_lin_vel(cmd_xy: jax.Array, vel_xy: jax.Array, sigma: float) -> jax.Array:
    """exp(-|v_cmd - v|^2 / sigma) on the base's planar velocity in its yaw frame; (..., 2) inputs."""
    return jnp.exp(-jnp.sum(jnp.square(cmd_xy - vel_xy), axis=-1) / sigma)


def tracking_ang_vel(cmd_yaw_rate: jax.Array, yaw_rate: jax.Array, sigma: float) -> jax.Array:
    """exp(-(w_cmd - w)^2 / sigma) on the yaw rate."""
    return jnp.exp(-jnp.square(cmd_yaw_rate - yaw_rate) / sigma)


def tracking_ee_pos(ee_pos: jax.Array, ee_cmd: jax.Array, sigma: float) -> jax.Array:
    """exp(-|p - p_cmd| / sigma): linear in distance near zero, so small errors still get a gradient."""
    return jnp.exp(-jnp.linalg.norm(ee_pos - ee_cmd, axis=-1) / sigma)


def tracking_ee_ori(angle_err: jax.Array, sigma: float) -> jax.Array:
    """exp(-angle / sigma) on the geodesic orientation error [rad]."""
    return jnp.exp(-angle_err / sigma)


def lin_vel_z(vel_z: jax.Array) -> jax.Array:
    return jnp.square(vel_z)


def ang_vel_xy(ang_vel_xy_: jax.Array) -> jax.Array:
    return jnp.sum(jnp.square(ang_vel_xy_), axis=-1)


def orientation(gravity_body: jax.Array, pitch_weight: float) -> jax.Array:
    """Tilt cost from gravity in the body frame (..., 3): roll^2-like + pitch_weight * pitch^2-like.

    Pitch is weighted down because pitching the trunk is how the WBC extends the arm's reach.
    """
    return jnp.square(gravity_body[..., 1]) + pitch_weight * jnp.square(gravity_body[..., 0])


def base_height(height: jax.Array, low: float, high: float) -> jax.Array:
    """Squared violation of a height band; inside [low, high] the body may crouch or stretch freely."""
    return jnp.square(jnp.maximum(low - height, 0.0)) + jnp.square(jnp.maximum(height - high, 0.0))


def action_rate(action: jax.Array, last_action: jax.Array) -> jax.Array:
    return jnp.sum(jnp.square(action - last_action), axis=-1)


def torques(torque: jax.Array, effort: jax.Array) -> jax.Array:
    """Squared torque normalised by each joint's effort limit."""
    return jnp.sum(jnp.square(torque / effort), axis=-1)


def joint_limits(q: jax.Array, lower: jax.Array, upper: jax.Array, soft: float) -> jax.Array:
    """Violation beyond the central `soft` fraction of each joint range [rad]."""
    mid, half = (upper + lower) / 2, (upper - lower) / 2 * soft
    return jnp.sum(jnp.maximum(jnp.abs(q - mid) - half, 0.0), axis=-1)


def feet_air_time(
    air_time: jax.Array, first_contact: jax.Array, target: float, moving: jax.Array
) -> jax.Array:
    """legged_gym's term: at touchdown, reward (air time - target); only while a move is commanded.

    Args:
      air_time: (..., 4) time since lift-off at this step [s].
      first_contact: (..., 4) 1 where a foot touches down this step.
      target: desired swing time [s].
      moving: (...,) 1 if the commanded twist is non-zero.
    """
    return jnp.sum((air_time - target) * first_contact, axis=-1) * moving


def stand_still(joint_err: jax.Array, moving: jax.Array) -> jax.Array:
    """|q - q_default| of the legs while no motion is commanded (keeps feet planted)."""
    return jnp.sum(jnp.abs(joint_err), axis=-1) * (1.0 - moving)


def feet_off_ground(foot_contact: jax.Array, moving: jax.Array) -> jax.Array:
    """Number of feet in the air while no motion is commanded; `foot_contact` (..., 4) 0/1.

    Unlike `stand_still` it leaves the posture free (a crouch for a floor target costs nothing)
    and charges what moves the base: stepping, or holding a foot up as a counterweight.
    """
    return jnp.sum(1.0 - foot_contact, axis=-1) * (1.0 - moving)


def ee_still(ee_vel_world: jax.Array, holding: jax.Array) -> jax.Array:
    """|v_EE|^2 in the world while a still hand is asked for: the EE goal is held and no twist
    is commanded (`holding` 0/1). The EE goal lives in a frame attached to the trunk, so tracking
    it leaves the base free to sway the hand in the world; a grasp needs the hand still there.
    """
    return jnp.sum(jnp.square(ee_vel_world), axis=-1) * holding


def collisions(penetration: jax.Array) -> jax.Array:
    """Number of body parts in collision; `penetration` (..., K) > 0 where part k collides."""
    return jnp.sum((penetration > 0).astype(jnp.float32), axis=-1)


def alive(done: jax.Array) -> jax.Array:
    return 1.0 - done
