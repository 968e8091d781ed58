"""Unitree wire layouts: B1 low level (`LowCmd`/`LowState`) and Z1 (`SendCmd`/`RecvState`).

Field order and widths follow the SDK headers, packed with `#pragma pack(1)` (little endian):

- unitreerobotics/unitree_legged_sdk `include/unitree_legged_sdk/comm.h` (the v3.8 layout the B1
  branch uses): `MotorCmd {uint8 mode; float q, dq, tau, Kp, Kd; uint32 reserve[3]}`,
  `LowCmd {uint8 head[2], levelFlag, frameReserve; uint32 SN[2], version[2]; uint16 bandWidth;
  MotorCmd motorCmd[20]; BmsCmd bms; uint8 wirelessRemote[40]; uint32 reserve, crc}` and
  `LowState` with `IMU`, `MotorState motorState[20]`, `BmsState`, `int16 footForce[4],
  footForceEst[4]`, `uint32 tick`. Motor slots 0..11 are FR_0..RL_2 (`quadruped.h`).
  The SDK's own UDP class sends a compressed form (LOW_CMD_LENGTH < sizeof(LowCmd)) inside a
  closed library; the stubs send the full struct, with the SDK's CRC (`crc32_core` over the
  struct's 32-bit words but the last).
- unitreerobotics/z1_sdk `include/unitree_arm_sdk/message/arm_common.h`: `SendCmd {uint8
  head[2]; ArmFSMState state (int32); bool track; union {char name[10]; JointCmd jointCmd[7];
  TrajCmd trajCmd}}` with `JointCmd {float T, W, Pos, K_P, K_W}`, and `RecvState {uint8 head[2];
  ArmFSMState state; JointState jointState[7]; Posture cartesianState}` with `JointState {float
  T, W, Acc, Pos; Motor_State state[2]}`. Slot 6 is the gripper. `unitreeArm::setArmCmd(q, qd,
  tau)` fills slots 0..5 in state LOWCMD. z1_controller reads K_P/K_W in its own motor units
  (the SDK's defaults are kp 20..30, kd 2000); the stubs carry SI gains, so a real Z1 driver
  needs that calibrated conversion.
"""

from __future__ import annotations

import dataclasses
import struct

import numpy as np

from envs import robot

HEAD = (0xFE, 0xEF)
LOWLEVEL = 0xFF
MOTOR_SERVO = 0x0A  # closed-loop FOC (unitree_legged_sdk examples); 0x00 is stop
N_MOTOR_SLOTS = 20
N_LEG = 12
Z1_LOWCMD = 16  # ArmFSMState::LOWCMD
Z1_SLOTS = 7  # 6 joints + gripper

_MOTOR_CMD = "B5f3I"
_LOW_CMD = "<2BBB2I2IH" + _MOTOR_CMD * N_MOTOR_SLOTS + "4B" + "40B" + "II"
_IMU = "4f3f3f3fb"
_MOTOR_STATE = "B7fb2I"
_BMS_STATE = "BBBBiH2b2b10H"
_LOW_STATE = "<2BBB2I2IH" + _IMU + _MOTOR_STATE * N_MOTOR_SLOTS + _BMS_STATE + "4h4hI40BII"
LOW_CMD_SIZE = struct.calcsize(_LOW_CMD)
LOW_STATE_SIZE = struct.calcsize(_LOW_STATE)

_Z1_SEND = "<2Bi?" + "5f" * Z1_SLOTS  # the union's largest member is jointCmd[7]
_Z1_RECV = "<2Bi" + "4f6B" * Z1_SLOTS + "6d"
Z1_SEND_SIZE = struct.calcsize(_Z1_SEND)
Z1_RECV_SIZE = struct.calcsize(_Z1_RECV)


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 24
        for _ in range(8):
            crc = ((crc << 1) ^ 0x04C11DB7) if crc & 0x80000000 else crc << 1
        table.append(crc & 0xFFFFFFFF)
    return tuple(table)


_TABLE = _crc_table()


def crc32_core(words: np.ndarray) -> int:
    """The SDK's CRC: MSB-first CRC-32 (poly 0x04C11DB7, init 0xFFFFFFFF, no final xor) over each
    uint32 word's bits from bit 31 down. Byte-table form of the SDK's bit loop (tested equal)."""
    crc = 0xFFFFFFFF
    for byte in np.asarray(words, dtype="<u4").astype(">u4").tobytes():
        crc = ((crc << 8) & 0xFFFFFFFF) ^ _TABLE[(crc >> 24) ^ byte]
    return crc


def _with_crc(raw: bytes) -> bytes:
    n_words = (len(raw) >> 2) - 1  # the SDK hashes sizeof(T)/4 - 1 words
    crc = crc32_core(np.frombuffer(raw[: 4 * n_words], dtype="<u4"))
    return raw[:-4] + struct.pack("<I", crc)


def crc_ok(raw: bytes) -> bool:
    return _with_crc(raw) == raw


@dataclasses.dataclass(frozen=True)
class Motors:
    """Per-motor arrays in SDK slot order (12 legs for B1, 7 slots for Z1)."""

    q: np.ndarray
    dq: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau: np.ndarray


def pack_low_cmd(m: Motors) -> bytes:
    fields: list = [*HEAD, LOWLEVEL, 0, 0, 0, 0, 0, 0]
    for i in range(N_MOTOR_SLOTS):
        if i < N_LEG:
            fields += [MOTOR_SERVO, m.q[i], m.dq[i], m.tau[i], m.kp[i], m.kd[i], 0, 0, 0]
        else:
            fields += [0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0]
    fields += [0, 0, 0, 0] + [0] * 40 + [0, 0]
    return _with_crc(struct.pack(_LOW_CMD, *fields))


def unpack_low_cmd(raw: bytes) -> Motors:
    """The robot side: raises ValueError on a wrong size, level flag or CRC."""
    if len(raw) != LOW_CMD_SIZE:
        raise ValueError(f"LowCmd is {LOW_CMD_SIZE} bytes, got {len(raw)}")
    if not crc_ok(raw):
        raise ValueError("LowCmd CRC mismatch")
    v = struct.unpack(_LOW_CMD, raw)
    if v[2] != LOWLEVEL:
        raise ValueError(f"LowCmd levelFlag {v[2]:#x} is not LOWLEVEL")
    motors = np.array(v[9 : 9 + 9 * N_LEG], dtype=float).reshape(N_LEG, 9)
    return Motors(
        q=motors[:, 1], dq=motors[:, 2], tau=motors[:, 3], kp=motors[:, 4], kd=motors[:, 5]
    )


@dataclasses.dataclass(frozen=True)
class LowState:
    quat: np.ndarray  # (4,) w x y z
    gyro: np.ndarray
    acc: np.ndarray
    q: np.ndarray  # (12,) slot order
    dq: np.ndarray
    tau: np.ndarray
    foot_force: np.ndarray  # (4,) int16, FR FL RR RL
    tick: int  # us


def pack_low_state(s: LowState) -> bytes:
    fields: list = [*HEAD, LOWLEVEL, 0, 0, 0, 0, 0, 0]
    fields += [*s.quat, *s.gyro, *s.acc, 0.0, 0.0, 0.0, 0]
    for i in range(N_MOTOR_SLOTS):
        if i < N_LEG:
            fields += [MOTOR_SERVO, s.q[i], s.dq[i], 0.0, s.tau[i], s.q[i], s.dq[i], 0.0, 0, 0, 0]
        else:
            fields += [0] + [0.0] * 7 + [0, 0, 0]
    fields += [0] * 4 + [0, 0] + [0] * 4 + [0] * 10
    ff = np.clip(np.asarray(s.foot_force), -32768, 32767).astype(int).tolist()
    fields += ff + ff + [s.tick & 0xFFFFFFFF] + [0] * 40 + [0, 0]
    return _with_crc(struct.pack(_LOW_STATE, *fields))


def unpack_low_state(raw: bytes) -> LowState:
    if len(raw) != LOW_STATE_SIZE:
        raise ValueError(f"LowState is {LOW_STATE_SIZE} bytes, got {len(raw)}")
    if not crc_ok(raw):
        raise ValueError("LowState CRC mismatch")
    v = struct.unpack(_LOW_STATE, raw)
    imu = np.array(v[9:22], dtype=float)
    per = 11  # fields per MotorState
    motors = np.array(v[23 : 23 + per * N_LEG], dtype=float).reshape(N_LEG, per)
    tail = 23 + per * N_MOTOR_SLOTS + 20  # past the BmsState's 20 values
    return LowState(
        quat=imu[0:4], gyro=imu[4:7], acc=imu[7:10],
        q=motors[:, 1], dq=motors[:, 2], tau=motors[:, 4],
        foot_force=np.array(v[tail : tail + 4]), tick=int(v[tail + 8]),
    )  # fmt: skip


def gripper_to_z1(opening: float) -> float:
    """Our finger opening [m] (0 closed .. GRIPPER_OPEN) -> Z1 gripper angle [-pi/2 open, 0].

    The parallel jaws are not Z1's one-jaw gripper; a linear map keeps closed = 0 on both."""
    return -float(np.clip(opening / robot.GRIPPER_OPEN, 0.0, 1.0)) * np.pi / 2


def gripper_from_z1(angle: float) -> float:
    return float(np.clip(-angle / (np.pi / 2), 0.0, 1.0)) * robot.GRIPPER_OPEN


def pack_z1_cmd(m: Motors) -> bytes:
    """SendCmd in state LOWCMD with track on: jointCmd[i] = (T, W, Pos, K_P, K_W), slot 6 gripper."""
    fields: list = [*HEAD, Z1_LOWCMD, True]
    for i in range(Z1_SLOTS):
        fields += [m.tau[i], m.dq[i], m.q[i], m.kp[i], m.kd[i]]
    return struct.pack(_Z1_SEND, *fields)


def unpack_z1_cmd(raw: bytes) -> Motors:
    if len(raw) != Z1_SEND_SIZE:
        raise ValueError(f"SendCmd is {Z1_SEND_SIZE} bytes, got {len(raw)}")
    v = struct.unpack(_Z1_SEND, raw)
    if v[2] != Z1_LOWCMD:
        raise ValueError(f"SendCmd state {v[2]} is not LOWCMD ({Z1_LOWCMD})")
    j = np.array(v[4:], dtype=float).reshape(Z1_SLOTS, 5)
    return Motors(tau=j[:, 0], dq=j[:, 1], q=j[:, 2], kp=j[:, 3], kd=j[:, 4])


def pack_z1_state(q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> bytes:
    """RecvState for 7 slots (state LOWCMD); the Cartesian posture is left zero."""
    fields: list = [*HEAD, Z1_LOWCMD]
    for i in range(Z1_SLOTS):
        fields += [tau[i], dq[i], 0.0, q[i], 25, 0, 0, 25, 0, 0]
    return struct.pack(_Z1_RECV, *fields, *([0.0] * 6))


def unpack_z1_state(raw: bytes) -> Motors:
    """Z1 joint states as Motors (kp, kd zero: a state carries none)."""
    if len(raw) != Z1_RECV_SIZE:
        raise ValueError(f"RecvState is {Z1_RECV_SIZE} bytes, got {len(raw)}")
    v = struct.unpack(_Z1_RECV, raw)
    j = np.array(v[3 : 3 + 10 * Z1_SLOTS], dtype=float).reshape(Z1_SLOTS, 10)
    zeros = np.zeros(Z1_SLOTS)
    return Motors(q=j[:, 3], dq=j[:, 1], tau=j[:, 0], kp=zeros, kd=zeros)
