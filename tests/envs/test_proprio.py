"""`envs.robot.proprio_from_qpos`: IMU gravity + joints, blind to the root's world position and
yaw, equal to MuJoCo's own trunk frame, on numpy and jax alike."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from envs import robot
from wbc.teleop.rollout import robot_state_index


def _yaw_quat(yaw):
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _quat_mul(a, b):
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, a, b)
    return out


@pytest.fixture(scope="module")
def model():
    return robot.load_model("full")


def test_gravity_matches_mujocos_trunk_frame_and_joints_pass_through(model):
    data = mujoco.MjData(model)
    qi, vi = robot_state_index(model)
    rng = np.random.default_rng(0)
    for _ in range(5):
        data.qpos[:] = robot.default_qpos(model)
        quat = rng.normal(size=4)
        data.qpos[qi[3:7]] = quat / np.linalg.norm(quat)
        data.qpos[qi[7:]] += rng.normal(scale=0.1, size=20)
        mujoco.mj_forward(model, data)
        p = robot.proprio_from_qpos(data.qpos[qi])
        assert p.shape == (robot.PROPRIO_SIZE,) == (22,)
        trunk = data.xmat[model.body(robot.TRUNK_BODY).id].reshape(3, 3)
        np.testing.assert_allclose(p[:3], trunk.T @ [0, 0, -1], atol=1e-9)
        idx = robot.RobotIndex.from_model(model)
        np.testing.assert_array_equal(p[3:15], data.qpos[idx.leg_qpos])
        np.testing.assert_array_equal(p[15:21], data.qpos[idx.arm_qpos])
        assert p[21] == data.qpos[idx.finger_qpos[0]]
    # standing level: gravity straight down the trunk's -z
    np.testing.assert_allclose(robot.proprio_from_qpos(robot.default_qpos(model))[:3], [0, 0, -1])


def test_world_position_and_yaw_do_not_change_it():
    rng = np.random.default_rng(1)
    qpos = rng.normal(size=(4, robot.RECORDED_QPOS))
    qpos[:, 3:7] /= np.linalg.norm(qpos[:, 3:7], axis=1, keepdims=True)
    base = robot.proprio_from_qpos(qpos)
    moved = qpos.copy()
    moved[:, :3] += rng.normal(scale=5.0, size=(4, 3))
    for i in range(4):  # a world yaw turn pre-multiplies the root orientation
        moved[i, 3:7] = _quat_mul(_yaw_quat(rng.uniform(-np.pi, np.pi)), qpos[i, 3:7])
    np.testing.assert_allclose(robot.proprio_from_qpos(moved), base, atol=1e-12)
    # ... while a pitch does change it
    pitched = qpos.copy()
    pitched[0, 3:7] = _quat_mul(qpos[0, 3:7], [np.cos(0.1), 0, np.sin(0.1), 0])
    assert not np.allclose(robot.proprio_from_qpos(pitched)[0, :3], base[0, :3])


def test_numpy_and_jax_agree_with_velocities():
    rng = np.random.default_rng(2)
    qpos = rng.normal(size=(3, robot.RECORDED_QPOS)).astype(np.float32)
    qvel = rng.normal(size=(3, robot.RECORDED_QVEL)).astype(np.float32)
    want = robot.proprio_from_qpos(qpos, qvel)
    assert isinstance(want, np.ndarray)
    assert want.shape == (3, robot.PROPRIO_SIZE + robot.PROPRIO_VEL_SIZE)
    got = jax.jit(robot.proprio_from_qpos)(jnp.asarray(qpos), jnp.asarray(qvel))
    assert isinstance(got, jax.Array)
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(want[:, 22:25], qvel[:, 3:6])  # gyro: trunk-frame angular
    np.testing.assert_array_equal(want[:, 25:], qvel[:, 6:25])


def test_bad_shapes_name_the_layout():
    with pytest.raises(ValueError, match=r"qpos must be \(\.\.\., 27\)"):
        robot.proprio_from_qpos(np.zeros(6))
    with pytest.raises(ValueError, match=r"qvel must be \(\.\.\., 26\)"):
        robot.proprio_from_qpos(np.zeros(27), np.zeros(25))


def test_hand_position_is_mujocos_ee_site_in_the_trunk_yaw_frame(model):
    """`hand_position` (the arm's forward kinematics in numpy or jax) against MuJoCo's own
    kinematics at random root poses and joint angles."""
    data = mujoco.MjData(model)
    qi, _ = robot_state_index(model)
    rng = np.random.default_rng(0)
    trunk, site = model.body(robot.TRUNK_BODY).id, model.site(robot.EE_SITE).id
    for _ in range(20):
        data.qpos[:] = model.qpos0
        data.qpos[qi[:3]] = rng.normal(size=3)
        quat = rng.normal(size=4)
        data.qpos[qi[3:7]] = quat / np.linalg.norm(quat)
        data.qpos[qi[7:]] += rng.uniform(-0.8, 0.8, size=len(qi) - 7)
        mujoco.mj_kinematics(model, data)
        rel = data.site_xpos[site] - data.xpos[trunk]
        w, x, y, z = data.qpos[qi[3:7]]
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        c, s = np.cos(yaw), np.sin(yaw)
        want = (c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2])
        q = data.qpos[qi].copy()
        np.testing.assert_allclose(robot.hand_position(q), want, atol=1e-9)
        got = jax.jit(robot.hand_position)(jnp.asarray(q, jnp.float32))
        np.testing.assert_allclose(np.asarray(got), want, atol=1e-5)
    batch = np.stack([data.qpos[qi]] * 3)
    assert robot.hand_position(batch).shape == (3, robot.HAND_SIZE)
