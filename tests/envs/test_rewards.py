"""Each reward term at hand-made states."""

import jax.numpy as jnp
import numpy as np
import pytest

from envs import rewards as R


def test_tracking_terms_peak_at_zero_error():
    assert float(R.tracking_lin_vel(jnp.array([0.5, 0.0]), jnp.array([0.5, 0.0]), 0.25)) == 1.0
    assert float(
        R.tracking_lin_vel(jnp.array([0.5, 0.0]), jnp.array([0.0, 0.0]), 0.25)
    ) == pytest.approx(np.exp(-1.0))
    assert float(R.tracking_ang_vel(jnp.array(1.0), jnp.array(0.5), 0.25)) == pytest.approx(
        np.exp(-1.0)
    )
    # EE: exp(-d / sigma), d = 0.1 m, sigma 0.1 -> e^-1.
    assert float(R.tracking_ee_pos(jnp.array([0.1, 0, 0]), jnp.zeros(3), 0.1)) == pytest.approx(
        np.exp(-1.0)
    )
    assert float(R.tracking_ee_ori(jnp.array(0.5), 0.5)) == pytest.approx(np.exp(-1.0))


def test_costs_at_hand_made_states():
    assert float(R.lin_vel_z(jnp.array(0.3))) == pytest.approx(0.09)
    assert float(R.ang_vel_xy(jnp.array([0.1, 0.2]))) == pytest.approx(0.05)
    # Gravity tilted 0.1 in y (roll) and 0.2 in x (pitch), pitch weight 0.5.
    assert float(R.orientation(jnp.array([0.2, 0.1, -0.97]), 0.5)) == pytest.approx(
        0.01 + 0.5 * 0.04
    )
    assert float(R.base_height(jnp.array(0.4), 0.25, 0.56)) == 0.0
    assert float(R.base_height(jnp.array(0.15), 0.25, 0.56)) == pytest.approx(0.01)
    assert float(R.base_height(jnp.array(0.66), 0.25, 0.56)) == pytest.approx(0.01)
    assert float(R.action_rate(jnp.array([1.0, 0.0]), jnp.array([0.0, 0.0]))) == 1.0
    assert float(R.torques(jnp.array([50.0, 0.0]), jnp.array([100.0, 10.0]))) == pytest.approx(0.25)
    # Range [-1, 1], soft 0.9 -> free within |q| <= 0.9.
    lo, hi = jnp.array([-1.0]), jnp.array([1.0])
    assert float(R.joint_limits(jnp.array([0.5]), lo, hi, 0.9)) == 0.0
    assert float(R.joint_limits(jnp.array([0.95]), lo, hi, 0.9)) == pytest.approx(0.05)
    assert float(R.collisions(jnp.array([-0.1, 0.01, 0.2]))) == 2.0
    assert float(R.alive(jnp.array(1.0))) == 0.0


def test_feet_air_time_rewards_long_swings_only_when_moving():
    air = jnp.array([0.5, 0.1, 0.0, 0.0])
    first = jnp.array([1.0, 1.0, 0.0, 0.0])
    assert float(R.feet_air_time(air, first, 0.3, jnp.array(1.0))) == pytest.approx(0.0, abs=1e-6)
    assert float(
        R.feet_air_time(air, jnp.array([1.0, 0, 0, 0]), 0.3, jnp.array(1.0))
    ) == pytest.approx(0.2)
    assert float(R.feet_air_time(air, first, 0.3, jnp.array(0.0))) == 0.0
    assert float(R.stand_still(jnp.array([0.1, -0.2]), jnp.array(0.0))) == pytest.approx(0.3)
    assert float(R.stand_still(jnp.array([0.1, -0.2]), jnp.array(1.0))) == 0.0


def test_feet_off_ground_counts_lifted_feet_only_when_standing():
    contact = jnp.array([1.0, 1.0, 0.0, 1.0])
    assert float(R.feet_off_ground(contact, jnp.array(0.0))) == 1.0
    assert float(R.feet_off_ground(contact, jnp.array(1.0))) == 0.0
    assert float(R.feet_off_ground(jnp.ones(4), jnp.array(0.0))) == 0.0


def test_ee_still_is_squared_world_speed_only_while_holding():
    v = jnp.array([0.1, -0.2, 0.2])  # |v|^2 = 0.09
    assert float(R.ee_still(v, jnp.array(1.0))) == pytest.approx(0.09)
    assert float(R.ee_still(v, jnp.array(0.0))) == 0.0
