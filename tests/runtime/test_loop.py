"""The loop's deadline scheduling under a fake clock, and a whole loop on the C MuJoCo driver."""

import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from runtime import robot_io
from runtime.clock import FakeClock, MonotonicClock
from runtime.drivers.sim import MujocoDriver
from runtime.loop import ControlLoop
from runtime.safety import Mode, Operator, PolicyOutput, SafetyConfig

N = len(robot_io.POLICY_JOINTS)


@pytest.fixture(scope="module")
def cfg(robot_spec):
    return SafetyConfig.for_robot(robot_spec, stand_up_seconds=0.5)


class RecordingDriver:
    """No physics: a state stamped at every step, and every command and step time recorded."""

    def __init__(self, clock):
        self.clock, self.sent, self.steps, self.wakes, self.alive = clock, [], [], [], True
        self._stamp = clock.now()

    def observe(self):
        self.wakes.append(self.clock.now())
        return robot_io.RobotState(
            joint_pos=robot_io.default_pose(), joint_vel=np.zeros(N), joint_tau=np.zeros(N),
            gripper_pos=0.04, base_quat=np.array([1.0, 0, 0, 0]), base_gyro=np.zeros(3),
            base_acc=np.array([0, 0, 9.81]), foot_contact=np.ones(4, bool), stamp=self._stamp, tick=0,
        )  # fmt: skip

    def send(self, cmd):
        self.sent.append(cmd)

    def step(self):
        self.steps.append(self.clock.now())
        if self.alive:
            self._stamp = self.clock.now()

    def close(self):
        pass


class HoldPolicy:
    """Holds the default pose with the trained gains (`cfg`'s stand-up gains); optionally burns
    (fake) compute time."""

    def __init__(self, cfg, clock=None, compute=lambda k: 0.0):
        self.kp, self.kd = np.asarray(cfg.stand_kp), np.asarray(cfg.stand_kd)
        self.clock, self.compute, self.calls, self.resets = clock, compute, 0, 0

    def reset(self):
        self.resets += 1

    def __call__(self, state, cmd):
        if self.clock is not None:
            self.clock.advance(self.compute(self.calls))
        self.calls += 1
        return PolicyOutput(q=robot_io.default_pose(), kp=self.kp, kd=self.kd, gripper=0.04)


def engage(cfg):
    """Operator: stand up at tick 0, start the policy once the stand-up is done."""
    ready = int(np.ceil(cfg.stand_up_seconds / cfg.control_dt)) + 1
    return lambda k, now: Operator(stand_up=k == 0, start_policy=k >= ready)


def fresh_command(clock):
    return lambda: ({"twist": np.zeros(3)}, clock.now())


def test_no_drift_with_compute_time(cfg):
    clock = FakeClock(100.0)
    driver = RecordingDriver(clock)
    policy = HoldPolicy(cfg, clock, compute=lambda k: 0.007)  # 7 ms per policy call
    loop = ControlLoop(driver, policy, cfg, clock, engage(cfg), fresh_command(clock))
    log = loop.run(100)
    assert log.misses == 0 and policy.calls > 50 and policy.resets == 1
    # Ticks wake exactly on the grid start + k dt, however long each one computed.
    np.testing.assert_allclose(driver.wakes, 100.0 + cfg.control_dt * np.arange(100), atol=1e-9)
    assert log.p50 == pytest.approx(0.007) and log.p99 == pytest.approx(0.007)
    summary = log.summary()
    assert summary["latency_p99_ms"] == pytest.approx(7.0) and summary["ticks"] == 100
    assert max(log.jitter) == pytest.approx(0.0, abs=1e-9)


def test_compute_time_is_measured_under_a_fake_clock(cfg):
    """A fake clock stands still while the policy computes, so latency on it reads 0; the loop's
    `compute` log reads what each tick really took on the wall clock."""
    clock = FakeClock()

    class Slow(HoldPolicy):
        def __call__(self, state, cmd):
            time.sleep(0.003)  # sleeps at least this long, never less
            return super().__call__(state, cmd)

    driver = RecordingDriver(clock)
    loop = ControlLoop(driver, Slow(cfg), cfg, clock, engage(cfg), fresh_command(clock))
    log = loop.run(60)
    policy = np.array([m == Mode.POLICY for m in log.modes])
    assert policy.sum() > 20 and len(log.compute) == 60
    assert max(log.latency) == 0.0  # the fake clock saw no compute ...
    compute = np.asarray(log.compute)
    assert np.all(compute[policy] >= 0.003)  # ... the wall clock did
    assert np.median(compute[~policy]) < 0.003  # stand-up ticks do not call the policy
    summary = log.summary()
    assert summary["compute_p99_ms"] >= 3.0 and summary["latency_p99_ms"] == 0.0


def test_compute_time_reads_the_loop_timer(cfg):
    """Each tick reads the timer at wake and at send: a timer stepping 2 ms per read gives
    2 ms per tick, on any clock."""
    clock = FakeClock()
    reads = iter(0.002 * np.arange(1000))
    loop = ControlLoop(RecordingDriver(clock), HoldPolicy(cfg), cfg, clock, engage(cfg),
                       fresh_command(clock), timer=lambda: float(next(reads)))  # fmt: skip
    log = loop.run(30)
    np.testing.assert_allclose(log.compute, 0.002, atol=1e-12)
    assert log.summary()["compute_p50_ms"] == pytest.approx(2.0)


def test_overrun_counts_a_miss_and_skips_without_bursting(cfg):
    clock = FakeClock()
    driver = RecordingDriver(clock)
    policy = HoldPolicy(
        cfg, clock, compute=lambda k: 0.05 if k == 30 else 0.001
    )  # one 2.5-period call
    loop = ControlLoop(driver, policy, cfg, clock, engage(cfg), fresh_command(clock))
    log = loop.run(120)
    assert log.misses == 1
    k = np.array(driver.wakes) / cfg.control_dt
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)  # every wake still on the grid
    gaps = np.round(np.diff(k)).astype(int)
    assert sorted(set(gaps)) == [1, 3] and (gaps == 3).sum() == 1  # skipped 2 deadlines, no burst
    assert max(log.latency) == pytest.approx(0.05) and log.p50 == pytest.approx(0.001)


def test_stale_driver_damps_within_one_period(cfg):
    clock = FakeClock()
    driver = RecordingDriver(clock)
    loop = ControlLoop(driver, HoldPolicy(cfg), cfg, clock, engage(cfg), fresh_command(clock))
    loop.run(40)
    assert loop.state.mode == Mode.POLICY
    driver.alive = False  # no state arrives after the last one of that run
    last_state = driver.observe().stamp
    loop.run(5)
    first = next(i for i, m in enumerate(loop.log.modes) if m == Mode.DAMPING)
    became_stale = last_state + cfg.max_state_age
    assert 0 < driver.wakes[first + 1] - became_stale <= cfg.control_dt  # +1: the observe() above
    assert "stale" in loop.log.reasons[0] and not driver.sent[first].kp.any()


def test_policy_exception_damps_and_the_loop_goes_on(cfg):
    clock = FakeClock()

    class Crashing(HoldPolicy):
        def __call__(self, state, cmd):
            if self.calls == 5:
                raise FloatingPointError("overflow in the actor")
            return super().__call__(state, cmd)

    driver = RecordingDriver(clock)
    loop = ControlLoop(driver, Crashing(cfg), cfg, clock, engage(cfg), fresh_command(clock))
    log = loop.run(60)
    assert len(driver.sent) == 60 and log.modes[-1] == Mode.DAMPING
    assert log.reasons == ["policy raised FloatingPointError: overflow in the actor"]
    first = log.modes.index(Mode.DAMPING)
    assert log.modes[first - 1] == Mode.POLICY and not driver.sent[first].kp.any()


def test_stale_high_level_command_is_zeroed(cfg):
    clock = FakeClock()
    seen = []

    class Spy(HoldPolicy):
        def __call__(self, state, cmd):
            seen.append(cmd["twist"].copy())
            return super().__call__(state, cmd)

    fresh_until = 1.0
    source = lambda: ({"twist": np.ones(3)}, min(clock.now(), fresh_until))  # noqa: E731
    loop = ControlLoop(RecordingDriver(clock), Spy(cfg), cfg, clock, engage(cfg), source)
    log = loop.run(100)
    assert seen[0].tolist() == [1, 1, 1] and seen[-1].tolist() == [0, 0, 0]
    assert log.stale_commands > 0 and loop.state.mode == Mode.POLICY


def test_monotonic_clock_holds_the_rate(cfg):
    """Real time: 25 ticks at 100 Hz end on schedule (deadline scheduling, not sleep(dt))."""
    import dataclasses

    fast = dataclasses.replace(cfg, control_dt=0.01)
    clock = MonotonicClock()

    class Busy(HoldPolicy):
        def __call__(self, state, cmd):
            time.sleep(0.004)  # compute that a sleep(dt) loop would add to every period
            return super().__call__(state, cmd)

    always = lambda k, now: Operator(stand_up=k == 0, start_policy=True)  # noqa: E731
    loop = ControlLoop(
        RecordingDriver(clock), Busy(fast), fast, clock, always, fresh_command(clock)
    )
    t0 = time.monotonic()
    log = loop.run(25)
    elapsed = time.monotonic() - t0
    # 24 periods plus the last tick; a sleep(dt) loop would need >= 25 x 14 ms = 0.35 s. The slack
    # lets a shared 2-core CI preempt a tick or two (each miss skips to the next deadline).
    assert 24 * 0.01 - 1e-3 <= elapsed < 0.33
    assert np.median(log.jitter) < 2e-3 and log.misses <= 3


def test_sim_stand_up_and_hold(cfg):
    """The loop on C MuJoCo: stand up, run the policy, the robot stands at its height."""
    clock = FakeClock()
    driver = MujocoDriver(clock=clock)
    loop = ControlLoop(driver, HoldPolicy(cfg), cfg, clock, engage(cfg), fresh_command(clock))
    log = loop.run(150)  # 3 s
    assert log.misses == 0 and not log.reasons, log.reasons
    assert log.modes[-1] == Mode.POLICY
    z = driver.data.qpos[2]
    assert z == pytest.approx(0.46, abs=0.03)
    state = driver.observe()
    # PD steady-state error under the body's weight: ~32 N m at each splayed hip / kp 300.
    np.testing.assert_allclose(state.joint_pos[:12], robot_io.default_pose()[:12], atol=0.15)
    assert state.foot_contact.all()


def test_sim_cameras_render():
    """Head and wrist cameras of the full model (EGL in a subprocess: GL binds at import)."""
    code = textwrap.dedent(
        """
        from runtime.drivers.sim import MujocoDriver, SimConfig
        d = MujocoDriver(cfg=SimConfig(camera_height=48, camera_width=64))
        d.step()
        for cam in ("head_cam", "wrist_cam"):
            img = d.render(cam)
            assert img.shape == (48, 64, 3) and img.dtype.name == "uint8" and img.std() > 1, cam
        d.close()
        print("ok")
        """
    )
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=120, cwd=os.getcwd())  # fmt: skip
    assert r.returncode == 0 and "ok" in r.stdout, r.stderr[-2000:]
