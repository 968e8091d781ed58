"""wbc.controller.DecoupledController in a plain robot scene (C MuJoCo, 50 Hz control)."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from envs import robot
from envs.math import mat_to_quat
from wbc.command import Command
from wbc.controller import DecoupledController, command_frame
from wbc.task.config import CommandConfig

CONTROL_HZ = 50.0
# A reachable arm pose away from the default (shoulder yawed, elbow opened, wrist turned).
GOAL_ARM = (0.4, 1.1, -0.9, -0.3, 0.3, 0.2)


def _robot():
    model = robot.load_model("full")
    data = mujoco.MjData(model)
    data.qpos[:] = robot.default_qpos(model)
    data.ctrl[:] = robot.default_ctrl(model)
    mujoco.mj_forward(model, data)
    return model, data


def _goal_command(model, data, gripper: float) -> tuple[Command, np.ndarray]:
    """Command (in the controller's command frame) for the EE pose of GOAL_ARM; + world target."""
    idx = robot.RobotIndex.from_model(model)
    probe = mujoco.MjData(model)
    probe.qpos[:] = data.qpos
    probe.qpos[idx.arm_qpos] = GOAL_ARM
    mujoco.mj_kinematics(model, probe)
    origin, frame_rot = command_frame(probe, idx.trunk_body, CommandConfig())
    pos_w = probe.site_xpos[idx.ee_site].copy()
    rot_w = probe.site_xmat[idx.ee_site].reshape(3, 3)
    cmd = Command(
        base_twist=np.zeros(3),
        ee_pos=frame_rot.T @ (pos_w - origin),
        ee_quat=mat_to_quat(frame_rot.T @ rot_w),
        gripper=np.asarray(gripper),
    )
    return cmd, pos_w


def _run(model, data, ctl, cmd, steps: int) -> np.ndarray:
    substeps = int(round(1.0 / (CONTROL_HZ * model.opt.timestep)))
    ctrl = data.ctrl.copy()
    for _ in range(steps):
        ctrl = ctl(data, cmd)
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data, nstep=substeps)
    return ctrl


def test_reaches_fixed_command_and_holds_stance():
    model, data = _robot()
    idx = robot.RobotIndex.from_model(model)
    cmd, _ = _goal_command(model, data, gripper=1.0)
    start = data.site_xpos[idx.ee_site].copy()
    ctl = DecoupledController()
    ctl.reset(model, data)
    ctrl = _run(model, data, ctl, cmd, steps=300)  # 6 s

    # The target is re-expressed in the frame of the settled trunk (it may sway a few mm).
    origin, frame_rot = command_frame(data, idx.trunk_body, CommandConfig())
    target = origin + frame_rot @ np.asarray(cmd.ee_pos)
    ee = data.site_xpos[idx.ee_site]
    assert np.linalg.norm(target - start) > 0.1, "goal too close to the start to test tracking"
    assert np.linalg.norm(ee - target) < 0.01, f"EE {ee} vs target {target}"
    np.testing.assert_allclose(ctrl[idx.leg_ctrl], robot.DEFAULT_LEG_POS)
    # Position-controlled legs sag ~0.1 rad under the robot's weight; the stance must still hold.
    np.testing.assert_allclose(data.qpos[idx.leg_qpos], robot.DEFAULT_LEG_POS, atol=0.15)
    assert data.qpos[idx.root_qpos + 2] > 0.3, "trunk fell"
    lo = model.jnt_range[[model.joint(n).id for n in robot.ARM_JOINTS], 0]
    hi = model.jnt_range[[model.joint(n).id for n in robot.ARM_JOINTS], 1]
    assert np.all(ctrl[idx.arm_ctrl] >= lo) and np.all(ctrl[idx.arm_ctrl] <= hi)


@pytest.mark.parametrize("gripper", [0.0, 0.5, 1.0])
def test_gripper_target_follows_command(gripper):
    model, data = _robot()
    idx = robot.RobotIndex.from_model(model)
    cmd, _ = _goal_command(model, data, gripper=gripper)
    ctl = DecoupledController()
    ctl.reset(model, data)
    ctrl = _run(model, data, ctl, cmd, steps=2)
    assert ctrl[idx.gripper_ctrl] == pytest.approx(robot.GRIPPER_OPEN * (1.0 - gripper))


def test_call_before_reset_raises():
    model, data = _robot()
    cmd, _ = _goal_command(model, data, gripper=0.0)
    with pytest.raises(RuntimeError, match="reset"):
        DecoupledController()(data, cmd)


SHIPPED_WBC = Path(__file__).resolve().parents[2] / "checkpoints" / "wbc"


def test_shipped_wbc_policy_reaches_and_stands_in_a_full_collision_scene():
    """The checkpoint under checkpoints/wbc (trained in MJX, feet-only contacts) drives the robot
    in C MuJoCo with full collisions: it holds its stance and puts the EE on a reachable target."""
    from wbc.controller import WholeBodyPolicyController

    model, data = _robot()
    idx = robot.RobotIndex.from_model(model)
    cmd, _ = _goal_command(model, data, gripper=1.0)
    start = data.site_xpos[idx.ee_site].copy()
    ctl = WholeBodyPolicyController(SHIPPED_WBC)
    assert ctl.command_cfg == ctl.cfg.command
    ctl.reset(model, data)
    ctrl = _run(model, data, ctl, cmd, steps=150)  # 3 s
    origin, frame_rot = command_frame(data, idx.trunk_body, ctl.command_cfg)
    target = origin + frame_rot @ np.asarray(cmd.ee_pos)
    ee = data.site_xpos[idx.ee_site]
    assert np.linalg.norm(target - start) > 0.1
    assert np.linalg.norm(ee - target) < 0.03, f"EE {ee} vs target {target}"
    assert data.qpos[idx.root_qpos + 2] > 0.3, "trunk fell"
    assert np.linalg.norm(data.qpos[idx.root_qpos : idx.root_qpos + 2]) < 0.2, "base wandered"
    assert np.all(np.isfinite(ctrl))


def test_policy_controller_names_a_missing_checkpoint(tmp_path):
    from wbc.controller import WholeBodyPolicyController

    with pytest.raises(FileNotFoundError, match="config.json"):
        WholeBodyPolicyController(tmp_path / "nope")


def test_arm_residual_gain_scales_only_the_policys_arm_residual():
    """Same state, same command: the legs and the policy's action (what it sees as its last
    action) do not depend on the gain; the arm target is the IK integrator's plus the gain times
    `arm_residual_scale` times the arm action, so gain 0 is the IK prior alone."""
    from wbc.controller import WholeBodyPolicyController

    model, data = _robot()
    idx = robot.RobotIndex.from_model(model)
    cmd, _ = _goal_command(model, data, gripper=0.0)
    ctrls, ctls = [], []
    for gain in (1.0, 0.0, 0.5):
        ctl = WholeBodyPolicyController(SHIPPED_WBC, arm_residual_gain=gain)
        ctl.reset(model, data)
        ctrls.append(ctl(data, cmd))
        ctls.append(ctl)
    scale = ctls[0].cfg.arm_residual_scale
    residual = scale * ctls[0].last_action[12:]
    assert np.abs(residual).max() > 1e-3, "the policy's arm residual is zero here: no test"
    for ctl, ctrl in zip(ctls, ctrls, strict=True):
        np.testing.assert_array_equal(ctl.last_action, ctls[0].last_action)
        np.testing.assert_array_equal(ctrl[idx.leg_ctrl], ctrls[0][idx.leg_ctrl])
        np.testing.assert_allclose(ctl.arm_ik, ctls[0].arm_ik)
        lo, hi = model.jnt_range[[model.joint(n).id for n in robot.ARM_JOINTS]].T
        expected = np.clip(ctl.arm_ik + ctl.arm_residual_gain * residual, lo, hi)
        np.testing.assert_allclose(ctrl[idx.arm_ctrl], expected, atol=1e-6)


@pytest.mark.parametrize("gain", [-0.5, float("nan")])
def test_arm_residual_gain_rejects_a_bad_value(gain):
    from wbc.controller import WholeBodyPolicyController

    with pytest.raises(ValueError, match="arm_residual_gain"):
        WholeBodyPolicyController(SHIPPED_WBC, arm_residual_gain=gain)


def test_make_controller_names_a_gain_given_to_a_controller_without_a_residual():
    from wbc.controller import DEMO_ARM_RESIDUAL_GAIN, demo_arm_residual_gain, make_controller

    with pytest.raises(ValueError, match="'wbc' controller only"):
        make_controller("decoupled", arm_residual_gain=0.5)
    assert isinstance(make_controller("decoupled"), DecoupledController)
    # The demonstration tools' default: the demo gain for the WBC, nothing for the others.
    assert demo_arm_residual_gain("wbc", None) == DEMO_ARM_RESIDUAL_GAIN
    assert demo_arm_residual_gain("wbc", 0.7) == 0.7
    assert demo_arm_residual_gain("decoupled", None) is None


def test_make_controller_finds_the_shipped_wbc_from_any_directory(tmp_path, monkeypatch):
    """The default checkpoint resolves from the package, not from the current directory."""
    import inspect

    from wbc.controller import DEFAULT_WBC_CHECKPOINT, WholeBodyPolicyController, make_controller

    default = inspect.signature(make_controller).parameters["checkpoint"].default
    assert default == DEFAULT_WBC_CHECKPOINT == SHIPPED_WBC
    monkeypatch.chdir(tmp_path)
    ctl = make_controller("wbc")
    assert isinstance(ctl, WholeBodyPolicyController)


def test_policy_controller_call_before_reset_raises():
    from wbc.controller import WholeBodyPolicyController

    model, data = _robot()
    cmd, _ = _goal_command(model, data, gripper=0.0)
    with pytest.raises(RuntimeError, match="reset"):
        WholeBodyPolicyController(SHIPPED_WBC)(data, cmd)
