"""The Unitree wire layouts: sizes from the SDK headers, the SDK's CRC, pack/unpack round trips."""

import struct

import numpy as np
import pytest

from runtime.drivers import unitree as wire


def test_sizes_match_the_headers():
    # comm.h, pack(1): 22 header + 20 x MotorCmd(1 + 5*4 + 3*4) + BmsCmd 4 + 40 + reserve + crc.
    assert wire.LOW_CMD_SIZE == 22 + 20 * 33 + 4 + 40 + 4 + 4 == 734
    # 22 + IMU(13*4 + 1) + 20 x MotorState(1 + 7*4 + 1 + 2*4) + BmsState 34 + 2*4*2 + tick + 40 + 8.
    assert wire.LOW_STATE_SIZE == 22 + 53 + 20 * 38 + 34 + 16 + 4 + 40 + 8 == 937
    # arm_common.h: head 2 + state 4 + track 1 + union(max(10, 7*20, TrajCmd 128)) = 147.
    assert wire.Z1_SEND_SIZE == 2 + 4 + 1 + 140
    assert wire.Z1_RECV_SIZE == 2 + 4 + 7 * (16 + 6) + 6 * 8 == 208


def _crc_sdk_bitloop(words):
    """unitree_legged_sdk's crc32_core, transcribed bit for bit."""
    crc, poly = 0xFFFFFFFF, 0x04C11DB7
    for data in words:
        xbit = 1 << 31
        for _ in range(32):
            crc = ((crc << 1) ^ poly) if crc & 0x80000000 else crc << 1
            crc &= 0xFFFFFFFF
            if data & xbit:
                crc ^= poly
            xbit >>= 1
    return crc


def test_crc_equals_the_sdk_bit_loop():
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 182):
        words = rng.integers(0, 2**32, size=n, dtype=np.uint64).astype(np.uint32)
        assert wire.crc32_core(words) == _crc_sdk_bitloop(int(w) for w in words)


def _motors(n, seed):
    r = np.random.default_rng(seed)
    return wire.Motors(*(r.normal(size=n).astype(np.float32).astype(float) for _ in range(5)))


def test_low_cmd_round_trip_and_crc_check():
    m = _motors(12, 1)
    raw = wire.pack_low_cmd(m)
    assert len(raw) == wire.LOW_CMD_SIZE and raw[:3] == bytes([0xFE, 0xEF, 0xFF])
    back = wire.unpack_low_cmd(raw)
    for f in ("q", "dq", "kp", "kd", "tau"):
        np.testing.assert_array_equal(getattr(back, f), getattr(m, f))
    # Motor 0's q sits right after the 22-byte header and the mode byte.
    assert struct.unpack_from("<f", raw, 23)[0] == pytest.approx(m.q[0])
    bad = bytearray(raw)
    bad[30] ^= 0x01
    with pytest.raises(ValueError, match="CRC"):
        wire.unpack_low_cmd(bytes(bad))
    with pytest.raises(ValueError, match="bytes"):
        wire.unpack_low_cmd(raw[:-1])


def test_low_state_round_trip():
    m = _motors(12, 2)
    s = wire.LowState(quat=np.array([1.0, 0, 0, 0]), gyro=np.array([0.1, 0.2, 0.3]),
                      acc=np.array([0, 0, 9.81]), q=m.q, dq=m.dq, tau=m.tau,
                      foot_force=np.array([100, 0, 250, 3]), tick=123456)  # fmt: skip
    back = wire.unpack_low_state(wire.pack_low_state(s))
    np.testing.assert_allclose(back.gyro, s.gyro, rtol=1e-6)
    np.testing.assert_allclose(back.acc, s.acc, rtol=1e-6)
    np.testing.assert_array_equal(back.q, m.q)
    np.testing.assert_array_equal(back.tau, m.tau)
    np.testing.assert_array_equal(back.foot_force, [100, 0, 250, 3])
    assert back.tick == 123456


def test_z1_round_trips_and_gripper_map():
    m = _motors(7, 3)
    raw = wire.pack_z1_cmd(m)
    back = wire.unpack_z1_cmd(raw)
    for f in ("q", "dq", "kp", "kd", "tau"):
        np.testing.assert_array_equal(getattr(back, f), getattr(m, f))
    # jointCmd[0] = (T, W, Pos, K_P, K_W) starts after head 2 + state 4 + track 1.
    assert struct.unpack_from("<5f", raw, 7) == pytest.approx(
        (m.tau[0], m.dq[0], m.q[0], m.kp[0], m.kd[0])
    )
    st = wire.unpack_z1_state(wire.pack_z1_state(m.q, m.dq, m.tau))
    np.testing.assert_array_equal(st.q, m.q)
    np.testing.assert_array_equal(st.dq, m.dq)
    with pytest.raises(ValueError, match="LOWCMD"):
        wire.unpack_z1_cmd(raw[:2] + struct.pack("<i", 2) + raw[6:])
    assert wire.gripper_to_z1(0.0) == 0.0 and wire.gripper_to_z1(0.04) == pytest.approx(-np.pi / 2)
    assert wire.gripper_from_z1(wire.gripper_to_z1(0.013)) == pytest.approx(0.013)
