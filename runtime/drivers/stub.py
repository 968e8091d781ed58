"""Hardware stubs: a driver that speaks the Unitree B1 and Z1 wire layouts over loopback UDP, and
the fake robot it talks to (a thread that integrates the C MuJoCo model at the SDK's 500 Hz).

The pair is lock-stepped like the real low-level link, where every LowCmd is answered by one
LowState: the fake robot advances physics by one SDK tick per LowCmd it receives, so a test is
deterministic and as fast as the CPU allows. `step()` sends `control_dt / sdk_dt` LowCmds (the
latest command repeated, as unitree_rl_gym's deploy loop does between policy steps) and one Z1
SendCmd; a hardware driver sends the same bytes paced by its own 500 Hz thread. Everything binds
to 127.0.0.1 only, every wait has a timeout and every loop a bound.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import select
import socket
import threading
import time
from collections.abc import Callable

import mujoco
import numpy as np

from envs import robot
from runtime.clock import Clock, FakeClock
from runtime.drivers import unitree as wire
from runtime.drivers.sim import MujocoDriver, SimConfig
from runtime.robot_io import POLICY_JOINTS, SDK_JOINTS, JointCommand, RobotState, index_map

LOOPBACK = "127.0.0.1"
_SDK_FROM_POLICY = index_map(POLICY_JOINTS, SDK_JOINTS)  # sdk = policy[_SDK_FROM_POLICY]
_POLICY_FROM_SDK = index_map(SDK_JOINTS, POLICY_JOINTS)
N_LEG = wire.N_LEG


def _loopback_socket(timeout: float) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((LOOPBACK, 0))
    sock.settimeout(timeout)
    return sock


def _check_loopback(addr: tuple[str, int]) -> tuple[str, int]:
    if not ipaddress.ip_address(addr[0]).is_loopback:
        raise ValueError(f"the stubs talk to loopback only, got {addr[0]}")
    return addr


def _to_sdk(cmd: JointCommand) -> tuple[wire.Motors, wire.Motors]:
    """(B1 12 slots, Z1 7 slots) from a policy-order command, by joint name."""
    v = {
        f: np.asarray(getattr(cmd, f), float)[_SDK_FROM_POLICY]
        for f in ("q", "dq", "kp", "kd", "tau")
    }
    b1 = wire.Motors(**{f: x[:N_LEG] for f, x in v.items()})
    grip = {"q": wire.gripper_to_z1(cmd.gripper), "dq": 0.0, "kp": 0.0, "kd": 0.0, "tau": 0.0}
    z1 = wire.Motors(**{f: np.append(x[N_LEG:], grip[f]) for f, x in v.items()})
    return b1, z1


def _from_sdk(b1: wire.Motors, z1: wire.Motors) -> JointCommand:
    """The robot side of `_to_sdk` (the gripper slot's servo gains are the robot's own)."""

    def join(f):
        return np.concatenate([getattr(b1, f), getattr(z1, f)[:6]])[_POLICY_FROM_SDK]

    return JointCommand(
        q=join("q"), dq=join("dq"), kp=join("kp"), kd=join("kd"), tau=join("tau"),
        gripper=wire.gripper_from_z1(z1.q[6]),
    )  # fmt: skip


def _passive() -> JointCommand:
    z = np.zeros(len(POLICY_JOINTS))
    return JointCommand(z, z, z, z, z, robot.GRIPPER_OPEN)


class FakeRobot:
    """B1 + Z1 on C MuJoCo behind two loopback UDP ports, served by a daemon thread.

    Fault injection: set `drop` to stop answering (a dead link); corrupt packets count in
    `bad_packets` and are ignored, as the SDK drops frames with a bad CRC.
    """

    def __init__(self, model: mujoco.MjModel | None = None, sdk_dt: float = 0.002,
                 max_seconds: float = 300.0):  # fmt: skip
        model = model if model is not None else robot.load_model("full")
        model.opt.timestep = sdk_dt  # one physics step per SDK tick
        self.sim = MujocoDriver(model, SimConfig(control_dt=sdk_dt), clock=FakeClock())
        self._b1, self._z1 = _loopback_socket(0.05), _loopback_socket(0.05)
        self.b1_addr, self.z1_addr = self._b1.getsockname(), self._z1.getsockname()
        self.drop = threading.Event()
        self.bad_packets = self.b1_packets = self.z1_packets = 0
        self._legs = wire.Motors(*(np.zeros(N_LEG) for _ in range(5)))
        arm0 = np.append(np.zeros(6), wire.gripper_to_z1(robot.GRIPPER_OPEN))
        self._arm = wire.Motors(arm0, *(np.zeros(7) for _ in range(4)))
        self._stop = threading.Event()
        self._until = time.monotonic() + max_seconds
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._serve, name="fake-robot", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set() and time.monotonic() < self._until:
            ready, _, _ = select.select([self._b1, self._z1], [], [], 0.05)
            for sock in ready:
                try:
                    raw, addr = sock.recvfrom(4096)
                except OSError:
                    continue
                if self.drop.is_set():
                    continue
                try:
                    reply = self._on_b1(raw) if sock is self._b1 else self._on_z1(raw)
                except ValueError:
                    self.bad_packets += 1
                    continue
                sock.sendto(reply, addr)

    def _on_b1(self, raw: bytes) -> bytes:
        self._legs = wire.unpack_low_cmd(raw)
        with self._lock:
            self.sim.send(_from_sdk(self._legs, self._arm))
            self.sim.step()
            s = self.sim.observe()
            tick = int(round(self.sim.data.time * 1e6))
            force = self._foot_forces()
        self.b1_packets += 1
        legs = _SDK_FROM_POLICY[:N_LEG]  # policy index of each B1 slot
        return wire.pack_low_state(wire.LowState(
            quat=s.base_quat, gyro=s.base_gyro, acc=s.base_acc, q=s.joint_pos[legs],
            dq=s.joint_vel[legs], tau=s.joint_tau[legs], foot_force=force, tick=tick,
        ))  # fmt: skip

    def _on_z1(self, raw: bytes) -> bytes:
        self._arm = wire.unpack_z1_cmd(raw)
        with self._lock:
            s = self.sim.observe()
        self.z1_packets += 1
        arm = _SDK_FROM_POLICY[N_LEG:]  # policy index of each Z1 joint slot
        grip = wire.gripper_to_z1(s.gripper_pos)
        return wire.pack_z1_state(np.append(s.joint_pos[arm], grip), np.append(s.joint_vel[arm], 0.0),
                                  np.append(s.joint_tau[arm], 0.0))  # fmt: skip

    def _foot_forces(self) -> np.ndarray:
        """Normal contact force [N] on each foot (FR FL RR RL), like B1's foot sensors."""
        d, ids, out = self.sim.data, self.sim.ids, np.zeros(4)
        f6 = np.zeros(6)
        for i in range(d.ncon):
            for k, g in enumerate(ids.foot_order):
                if g in (d.contact[i].geom1, d.contact[i].geom2):
                    mujoco.mj_contactForce(self.sim.model, d, i, f6)
                    out[k] += abs(f6[0])
        return out

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """(base_pos, base_lin_vel) of the simulated trunk, world frame: the stand-in for the
        state estimator a real robot runs beside the SDK (no SDK packet carries either)."""
        with self._lock:
            s = self.sim.observe()
        assert s.base_pos is not None and s.base_lin_vel is not None
        return s.base_pos, s.base_lin_vel

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._b1.close()
        self._z1.close()


@dataclasses.dataclass(frozen=True)
class StubConfig:
    control_dt: float = 0.02
    sdk_dt: float = 0.002  # B1 low level runs at 500 Hz
    reply_timeout: float = 0.02  # s to wait for each answer
    contact_force: float = 20.0  # N on a foot sensor that counts as contact


class UnitreeStubDriver:
    """The runtime side: B1 LowCmd/LowState and Z1 SendCmd/RecvState over loopback UDP."""

    def __init__(
        self,
        b1_addr,
        z1_addr,
        cfg: StubConfig | None = None,
        clock: Clock | None = None,
        estimator: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None,
    ):
        """`estimator() -> (base_pos, base_lin_vel)` fills the RobotState fields the SDK lacks
        (e.g. `FakeRobot.estimate`); None leaves them None."""
        self.cfg = cfg or StubConfig()
        self._estimator = estimator
        self.clock = clock or FakeClock()
        self._b1_addr, self._z1_addr = (
            _check_loopback(tuple(b1_addr)),
            _check_loopback(tuple(z1_addr)),
        )
        self._b1 = _loopback_socket(self.cfg.reply_timeout)
        self._z1 = _loopback_socket(self.cfg.reply_timeout)
        self.n_ticks = int(round(self.cfg.control_dt / self.cfg.sdk_dt))
        self.timeouts = 0
        self._cmd = _passive()
        self._legs: wire.LowState | None = None
        self._arm: wire.Motors | None = None
        self._b1_stamp = self._z1_stamp = -np.inf
        self._exchange(1)  # handshake: one passive tick so observe() has a state
        if self._legs is None or self._arm is None:
            self.close()
            raise ConnectionError(f"no answer from the robot at B1 {b1_addr} / Z1 {z1_addr}")

    @staticmethod
    def _drain(sock: socket.socket) -> None:
        """Drop replies that came after their timeout, so each answer pairs with its command."""
        timeout = sock.gettimeout()
        sock.setblocking(False)
        try:
            for _ in range(64):
                sock.recv(4096)
        except BlockingIOError:
            pass
        finally:
            sock.settimeout(timeout)

    def _recv(self, sock: socket.socket) -> bytes | None:
        try:
            return sock.recv(4096)
        except TimeoutError:
            self.timeouts += 1
            return None

    def _z1_exchange(self, packet: bytes) -> None:
        self._drain(self._z1)
        self._z1.sendto(packet, self._z1_addr)
        if (raw := self._recv(self._z1)) is not None:
            self._arm, self._z1_stamp = wire.unpack_z1_state(raw), self.clock.now()

    def _exchange(self, b1_ticks: int) -> None:
        """Z1 command latched first, B1 ticks advance physics, then the Z1 state is read again
        so arm and legs report the same instant."""
        legs, arm = _to_sdk(self._cmd)
        z1_packet = wire.pack_z1_cmd(arm)
        self._z1_exchange(z1_packet)
        packet = wire.pack_low_cmd(legs)
        self._drain(self._b1)
        for _ in range(b1_ticks):
            self._b1.sendto(packet, self._b1_addr)
            raw = self._recv(self._b1)
            if raw is None:
                break  # the link is down: do not stall the loop for the whole period
            self._legs, self._b1_stamp = wire.unpack_low_state(raw), self.clock.now()
        self._z1_exchange(z1_packet)

    def observe(self) -> RobotState:
        legs, arm = self._legs, self._arm
        assert legs is not None and arm is not None  # the handshake guarantees both
        sdk = lambda a, b: np.concatenate([a, b[:6]])[_POLICY_FROM_SDK]  # noqa: E731
        pos, vel = self._estimator() if self._estimator is not None else (None, None)
        return RobotState(
            joint_pos=sdk(legs.q, arm.q), joint_vel=sdk(legs.dq, arm.dq), joint_tau=sdk(legs.tau, arm.tau),
            gripper_pos=wire.gripper_from_z1(arm.q[6]), base_quat=legs.quat.copy(),
            base_gyro=legs.gyro.copy(), base_acc=legs.acc.copy(),
            foot_contact=legs.foot_force > self.cfg.contact_force,
            stamp=min(self._b1_stamp, self._z1_stamp), tick=legs.tick,
            base_pos=pos, base_lin_vel=vel,
        )  # fmt: skip

    def send(self, cmd: JointCommand) -> None:
        self._cmd = cmd

    def step(self) -> None:
        self._exchange(self.n_ticks)

    def close(self) -> None:
        self._b1.close()
        self._z1.close()
