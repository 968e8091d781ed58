"""wbc.body_pose: the leg IK, the pose limits, and the trunk reaching an operator-set pose in a
plain robot scene (C MuJoCo, 50 Hz control)."""

import itertools

import mujoco
import numpy as np
import pytest

from envs import robot
from wbc.body_pose import (
    BodyPoseController,
    BodyPoseLimits,
    LegGeometry,
    body_pose_legs,
    leg_fk,
    leg_ik,
    stance_feet,
)
from wbc.command import Command
from wbc.controller import DecoupledController, make_controller
from wbc.teleop.experts.poses import ee_pose, world_to_command

CONTROL_HZ = 50.0


def _robot():
    model = robot.load_model("full")
    data = mujoco.MjData(model)
    data.qpos[:] = robot.default_qpos(model)
    data.ctrl[:] = robot.default_ctrl(model)
    mujoco.mj_forward(model, data)
    return model, data


def _geoms(model):
    return tuple(LegGeometry.from_model(model, leg) for leg in robot.LEGS)


def _leg_limits(model):
    ids = [model.joint(n).id for n in robot.LEG_JOINTS]
    return model.jnt_range[ids, 0], model.jnt_range[ids, 1]


def _hold_command(model, data, ctl, twist=(0.0, 0.0, 0.0)) -> Command:
    p, rot = ee_pose(model, data)
    pos, quat = world_to_command(model, data, p, rot, ctl.command_cfg)
    return Command(base_twist=np.asarray(twist), ee_pos=pos, ee_quat=quat, gripper=np.asarray(0.0))


def _run(model, data, ctl, cmd, steps):
    substeps = int(round(1.0 / (CONTROL_HZ * model.opt.timestep)))
    for _ in range(steps):
        data.ctrl[:] = ctl(data, cmd)
        mujoco.mj_step(model, data, nstep=substeps)


def _trunk(model, data):
    """(height [m], pitch [rad, nose down +]) of the trunk."""
    idx = robot.RobotIndex.from_model(model)
    rot = data.xmat[idx.trunk_body].reshape(3, 3)
    return float(data.xpos[idx.trunk_body][2]), float(np.arcsin(-rot[2, 0]))


def test_leg_ik_inverts_the_models_kinematics():
    model, data = _robot()
    idx = robot.RobotIndex.from_model(model)
    trunk_rot = data.xmat[idx.trunk_body].reshape(3, 3)
    geoms = _geoms(model)
    feet = stance_feet(geoms)
    for i in range(len(geoms)):  # our FK is MuJoCo's at the home pose
        world = data.geom_xpos[idx.feet_geom[i]] - data.xpos[idx.trunk_body]
        np.testing.assert_allclose(feet[i], trunk_rot.T @ world, atol=1e-9)
    rng = np.random.default_rng(0)
    for g in geoms:  # IK(FK(q)) = q wherever the foot is below the thigh joint
        for _ in range(50):
            q = rng.uniform([-0.7, -0.3, -2.5], [0.7, 1.3, -0.7])
            np.testing.assert_allclose(leg_ik(g, leg_fk(g, q)), q, atol=1e-9)
    with pytest.raises(ValueError, match="out of reach"):
        leg_ik(geoms[0], geoms[0].hip + np.array([0.0, -0.127, -0.9]))


def test_neutral_pose_is_the_default_stance_and_every_limit_corner_is_feasible():
    model, _ = _robot()
    geoms = _geoms(model)
    feet = stance_feet(geoms)
    np.testing.assert_allclose(body_pose_legs(geoms, feet, 0.0, 0.0), robot.DEFAULT_LEG_POS,
                               atol=1e-12)  # fmt: skip
    lo, hi = _leg_limits(model)
    lim = BodyPoseLimits()
    for h, p in itertools.product(lim.height, lim.pitch):
        q = body_pose_legs(geoms, feet, h, p)
        assert np.all(q >= lo + 0.05) and np.all(q <= hi - 0.05), (h, p, q)


def test_out_of_range_poses_name_the_value_and_the_range():
    ctl = BodyPoseController()
    with pytest.raises(ValueError, match=r"height=-0\.3 m is outside the allowed range \[-0\.18"):
        ctl.set_body_pose(-0.3, 0.0)
    with pytest.raises(ValueError, match=r"pitch=0\.5 rad is outside the allowed range .*0\.35\]"):
        ctl.set_body_pose(0.0, 0.5)
    with pytest.raises(ValueError, match="must contain 0"):
        BodyPoseLimits(height=(0.05, 0.1))
    assert isinstance(make_controller("body_pose"), BodyPoseController)


def test_neutral_controller_is_the_arm_only_one_and_ignores_the_twist():
    model, data = _robot()
    ours, arm_only = BodyPoseController(), DecoupledController()
    ours.reset(model, data)
    arm_only.reset(model, data)
    cmd = _hold_command(model, data, ours)
    walk = _hold_command(model, data, ours, twist=(0.5, 0.2, 0.3))
    np.testing.assert_array_equal(ours(data, walk), arm_only(data, cmd))


@pytest.mark.parametrize("height,pitch", [(-0.18, 0.35), (0.04, -0.35)])
def test_trunk_reaches_the_set_pose_smoothly_without_falling_or_sliding(height, pitch):
    model, data = _robot()
    idx = robot.RobotIndex.from_model(model)
    ctl = BodyPoseController()
    ctl.reset(model, data)
    cmd = _hold_command(model, data, ctl)
    _run(model, data, ctl, cmd, 50)  # stand up and settle at neutral
    z0, _ = _trunk(model, data)
    feet0 = data.geom_xpos[idx.feet_geom][:, :2].copy()
    ctl.set_body_pose(height, pitch)
    _run(model, data, ctl, cmd, 10)  # 0.2 s: rate-limited, not a jump
    h, p = ctl.body_pose
    assert abs(h) <= ctl.limits.height_rate * 0.2 + 1e-9
    assert abs(p) <= ctl.limits.pitch_rate * 0.2 + 1e-9
    _run(model, data, ctl, cmd, 140)
    assert ctl.body_pose_reached and ctl.body_pose == (height, pitch)
    z, p = _trunk(model, data)
    # Measured: within 0.004 m and 0.027 rad (the PD legs sag a little differently per pose).
    assert abs((z - z0) - height) < 0.03, (z - z0, height)
    assert abs(p - pitch) < 0.07, (p, pitch)
    assert z > 0.25, "trunk fell"
    # Measured: the front foot centres move 0.052 m at the floor pose (about 0.015 m of it the
    # ball foot rolling as the calf turns, the rest slip: the loaded front legs sag more than
    # the IK assumes), the rear ones 0.004 m; a trunk that slid or fell would move them more.
    slide = np.linalg.norm(data.geom_xpos[idx.feet_geom][:, :2] - feet0, axis=1)
    assert slide.max() < 0.07, slide
