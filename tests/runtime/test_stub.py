"""The Unitree stubs over loopback UDP against the fake robot, and one loop on sim and stub alike."""

import socket
import time

import numpy as np
import pytest

from runtime import robot_io
from runtime.clock import FakeClock
from runtime.drivers.sim import MujocoDriver
from runtime.drivers.stub import FakeRobot, StubConfig, UnitreeStubDriver
from runtime.loop import ControlLoop
from runtime.safety import Mode, Operator, PolicyOutput, SafetyConfig

N = len(robot_io.POLICY_JOINTS)


@pytest.fixture(scope="module")
def patient(gains):
    """Lock-stepped replies come within microseconds; a busy shared CI machine can still stall a
    thread for tens of ms, so the tests that expect a healthy link wait up to a second."""
    return StubConfig(control_dt=gains.dt, reply_timeout=1.0)


@pytest.fixture(scope="module")
def cfg(robot_spec):
    return SafetyConfig.for_robot(robot_spec, stand_up_seconds=0.5)


@pytest.fixture
def link(patient):
    fake = FakeRobot()
    clock = FakeClock()
    driver = UnitreeStubDriver(fake.b1_addr, fake.z1_addr, patient, clock)
    yield fake, driver, clock
    driver.close()
    fake.close()


def test_state_round_trip_in_policy_order(link):
    fake, driver, _ = link
    s = driver.observe()
    sim = fake.sim.observe()
    np.testing.assert_allclose(s.joint_pos, sim.joint_pos, atol=1e-6)  # float32 on the wire
    np.testing.assert_allclose(s.base_quat, sim.base_quat, atol=1e-6)
    assert s.gripper_pos == pytest.approx(sim.gripper_pos, abs=1e-6)
    assert s.tick == int(round(fake.sim.data.time * 1e6)) and fake.b1_packets == 1


def test_command_reaches_each_joint_by_name(link):
    fake, driver, _ = link
    pose = robot_io.default_pose()
    q = pose + 0.01 * np.arange(N)  # a distinct target per joint exposes any reordering
    kp = np.linspace(50, 100, N)
    cmd = robot_io.JointCommand(q, np.zeros(N), kp, np.full(N, 2.0), np.zeros(N), 0.02)
    driver.send(cmd)
    driver.step()
    assert fake.b1_packets == 1 + driver.n_ticks and fake.z1_packets == 4  # 2 per exchange
    ids, model, data = fake.sim.ids, fake.sim.model, fake.sim.data
    np.testing.assert_allclose(data.ctrl[ids.ctrl], q, atol=1e-5)
    np.testing.assert_allclose(model.actuator_gainprm[ids.ctrl, 0], kp, rtol=1e-6)
    assert data.ctrl[ids.gripper_ctrl] == pytest.approx(0.02, abs=1e-6)
    assert driver.observe().tick == int(round(data.time * 1e6))


def test_corrupt_packets_are_dropped(link):
    fake, driver, _ = link
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    sock.sendto(b"\x00" * 734, fake.b1_addr)  # right size, wrong CRC
    with pytest.raises(TimeoutError):
        sock.recv(4096)
    sock.close()
    assert fake.bad_packets == 1


def test_refuses_non_loopback_addresses():
    with pytest.raises(ValueError, match="loopback"):
        UnitreeStubDriver(("192.0.2.1", 8007), ("127.0.0.1", 8881))


def test_no_robot_is_a_clear_error():
    idle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    idle.bind(("127.0.0.1", 0))  # a port where nobody answers
    addr = idle.getsockname()
    with pytest.raises(ConnectionError, match="no answer"):
        UnitreeStubDriver(addr, addr, StubConfig(reply_timeout=0.01))
    idle.close()


class HoldPolicy:
    """The default pose at the trained gains (`cfg`'s stand-up gains)."""

    def __init__(self, cfg):
        self.kp, self.kd = np.asarray(cfg.stand_kp), np.asarray(cfg.stand_kd)

    def reset(self):
        pass

    def __call__(self, state, cmd):
        return PolicyOutput(q=robot_io.default_pose(), kp=self.kp, kd=self.kd, gripper=0.04)


def _loop(driver, clock, cfg):
    ready = int(np.ceil(cfg.stand_up_seconds / cfg.control_dt)) + 1
    op = lambda k, now: Operator(stand_up=k == 0, start_policy=k >= ready)  # noqa: E731
    return ControlLoop(driver, HoldPolicy(cfg), cfg, clock, op, lambda: ({}, clock.now()))


@pytest.mark.parametrize("path", ["sim", "stub"])
def test_same_loop_stands_on_sim_and_stub(path, patient, cfg):
    clock = FakeClock()
    fake = None
    if path == "sim":
        driver = MujocoDriver(clock=clock)
    else:
        fake = FakeRobot()
        driver = UnitreeStubDriver(fake.b1_addr, fake.z1_addr, patient, clock)
    try:
        t0 = time.monotonic()
        log = _loop(driver, clock, cfg).run(100)  # 2 s of robot time
        assert time.monotonic() - t0 < 20
        assert not log.reasons and log.modes[-1] == Mode.POLICY, log.reasons
        s = driver.observe()
        assert s.foot_contact.all() and abs(s.base_quat[0]) > 0.99
        data = driver.data if fake is None else fake.sim.data
        assert data.qpos[2] == pytest.approx(0.46, abs=0.03)
        if fake is not None:
            assert fake.bad_packets == 0 and driver.timeouts == 0
    finally:
        driver.close()
        if fake is not None:
            fake.close()


def test_dead_link_damps_within_one_control_period(cfg):
    fake, clock = FakeRobot(), FakeClock()
    dt = cfg.control_dt
    # 0.1 s: patient enough for the healthy phase, short enough that 4 dead ticks take ~1 s.
    driver = UnitreeStubDriver(fake.b1_addr, fake.z1_addr, StubConfig(dt, reply_timeout=0.1), clock)
    loop = _loop(driver, clock, cfg)
    loop.run(40)
    assert loop.state.mode == Mode.POLICY
    last = driver.observe().stamp
    fake.drop.set()  # the robot stops answering
    loop.run(4)
    first = next(i for i, m in enumerate(loop.log.modes) if m == Mode.DAMPING)
    t_damp = first * dt
    assert 0 < t_damp - (last + loop.safety.max_state_age) <= dt
    assert "stale" in loop.log.reasons[0] and driver.timeouts > 0
    driver.close()
    fake.close()
