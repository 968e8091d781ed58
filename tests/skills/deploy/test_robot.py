"""RuntimeRobot: the skill interface over the runtime loop (FSM, stale commands, time)."""

import dataclasses

import numpy as np
import pytest

from envs import robot
from runtime.clock import FakeClock
from runtime.drivers.sim import MujocoDriver
from runtime.robot_io import robot_spec
from runtime.safety import Mode, PolicyOutput, SafetyConfig
from skills.deploy.robot import (
    HOLD,
    TWIST_KEY,
    ControllerPolicy,
    RuntimeRobot,
    StartupError,
    actuator_gains,
    command_from_inputs,
    command_inputs,
)
from wbc.command import Command


class HoldPolicy:
    """Holds the default pose with the model's gains; remembers the commands it was given."""

    def __init__(self, kp, kd):
        self.kp, self.kd, self.seen, self.resets = kp, kd, [], 0

    def reset(self):
        self.resets += 1

    def __call__(self, state, cmd):
        self.seen.append({k: np.array(v) for k, v in cmd.items()})
        q = np.array(robot.DEFAULT_LEG_POS + robot.DEFAULT_ARM_POS)
        return PolicyOutput(q=q, kp=self.kp, kd=self.kd, gripper=robot.GRIPPER_OPEN)


def make(policy_cls=HoldPolicy, **safety):
    model = robot.load_model("full")
    kp, kd = actuator_gains(model)
    clock = FakeClock()
    driver = MujocoDriver(model, clock=clock)
    cfg = SafetyConfig.for_robot(robot_spec(tuple(kp), tuple(kd), 0.02), zero_on_stale=(TWIST_KEY,),
                                 **safety)  # fmt: skip
    policy = policy_cls(kp, kd)
    ticks = []
    pose = lambda: (float(driver.data.qpos[0]), float(driver.data.qpos[1]), 0.0)  # noqa: E731
    rob = RuntimeRobot(
        driver, policy, cfg, clock, pose, observers=[lambda r: ticks.append(r.time())]
    )
    return rob, policy, ticks


def test_command_mapping_round_trips():
    c = Command(np.array([0.3, 0.0, -0.2], np.float32), np.array([0.5, 0.1, 0.2], np.float32),
                np.array([1.0, 0.0, 0.0, 0.0], np.float32), np.float32(1.0))  # fmt: skip
    back = command_from_inputs(command_inputs(c))
    np.testing.assert_array_equal(back.to_array(), c.to_array())
    assert set(command_inputs(c)) == {"twist", "ee_pos", "ee_quat", "gripper"}


def test_start_stands_up_then_hands_over_to_the_policy():
    rob, policy, ticks = make(stand_up_seconds=0.5)
    holds = []

    def hold():  # the hand's pose, taken once at the start and once for the takeover tick
        holds.append(dataclasses.replace(HOLD, gripper=np.float32(len(holds))))
        return holds[-1]

    took = rob.start(2.0, hold)
    assert rob.mode == Mode.POLICY and policy.resets == 1
    assert took == pytest.approx(0.5 + 0.02, abs=0.021)
    assert ticks == pytest.approx([0.02 * (i + 1) for i in range(len(ticks))])
    assert len(holds) == 2 and rob.last_command is holds[-1] and rob.fault == ""
    assert policy.seen[0]["gripper"].tolist() == [1.0]  # the takeover tick saw the fresh hold
    rob.send(
        Command(np.array([0.2, 0.0, 0.0], np.float32), HOLD.ee_pos, HOLD.ee_quat, HOLD.gripper)
    )
    rob.step()
    np.testing.assert_allclose(policy.seen[-1]["twist"], [0.2, 0.0, 0.0])
    assert rob.control_dt == 0.02 and "state" in rob.observe()


def test_a_command_not_renewed_goes_stale_and_its_twist_is_zeroed():
    rob, policy, _ = make(stand_up_seconds=0.1, max_command_age=0.1)
    rob.start(1.0)
    rob.send(
        Command(np.array([0.4, 0.0, 0.0], np.float32), HOLD.ee_pos, HOLD.ee_quat, HOLD.gripper)
    )
    for _ in range(10):
        rob.step()
    assert policy.seen[-1]["twist"].tolist() == [0.0, 0.0, 0.0]
    assert policy.seen[-1]["ee_pos"].tolist() == pytest.approx(HOLD.ee_pos.tolist())
    assert rob.loop.log.stale_commands > 0


def test_a_policy_fault_at_takeover_is_a_startup_error_with_the_reason():
    class NaNPolicy(HoldPolicy):
        def __call__(self, state, cmd):
            out = super().__call__(state, cmd)
            return PolicyOutput(q=out.q * np.nan, kp=out.kp, kd=out.kd, gripper=0.0)

    rob, _, _ = make(NaNPolicy, stand_up_seconds=0.1)
    with pytest.raises(StartupError, match="non-finite policy output"):
        rob.start(1.0)  # the first policy tick damps
    assert rob.mode == Mode.DAMPING and "non-finite" in rob.fault
    rob2, _, _ = make(stand_up_seconds=5.0)
    with pytest.raises(StartupError, match="not in POLICY mode after 1.0 s"):
        rob2.start(1.0)


def test_controller_policy_maps_the_controller_ctrl_to_joint_targets():
    model = robot.load_model("full")
    import mujoco

    data = mujoco.MjData(model)

    class Ctl:
        def reset(self, m, d):
            self.reset_with = (m, d)

        def __call__(self, d, command):
            self.command = command
            return np.arange(model.nu, dtype=float)

    ctl = Ctl()
    kp, kd = actuator_gains(model)
    p = ControllerPolicy(ctl, model, data, kp, kd)
    p.reset()
    out = p(None, command_inputs(HOLD))
    idx = robot.RobotIndex.from_model(model)
    np.testing.assert_array_equal(out.q, np.concatenate([idx.leg_ctrl, idx.arm_ctrl]))
    assert out.gripper == idx.gripper_ctrl and ctl.reset_with == (model, data)
    np.testing.assert_array_equal(out.kp, kp)
