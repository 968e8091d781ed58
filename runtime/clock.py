"""Clocks: the one time source a loop, its drivers and its safety checks share.

Everything time-based in the runtime (deadlines, state stamps, watchdog ages) reads the same
clock, so a test swaps in `FakeClock` and gets exact, sleep-free timing, and a sim run can go as
fast as physics allows while its watchdogs still see consistent ages.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on a monotonic time line."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return at or after time `t` (at once when `t` has passed)."""
        ...


class MonotonicClock:
    """Wall time for hardware: `time.monotonic` (never jumps with NTP), sleeping to deadlines."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        # Sleep most of the way, then spin briefly: time.sleep overshoots by up to ~1 ms on
        # Linux, a twentieth of a 50 Hz period.
        while True:
            left = t - time.monotonic()
            if left <= 0:
                return
            if left > 2e-3:
                time.sleep(left - 1e-3)


class FakeClock:
    """Manual time for tests and as-fast-as-possible sim runs.

    `sleep_until` jumps to the deadline; `advance` models compute time (a test injects how long a
    policy call "took"). Real compute does not move it, so runs are reproducible whatever the
    CPU's load; `runtime.loop` times the real compute on the wall clock beside it.
    """

    def __init__(self, start: float = 0.0):
        self._t = float(start)

    def now(self) -> float:
        return self._t

    def advance(self, seconds: float) -> None:
        if seconds < 0:
            raise ValueError(f"time runs forward; got advance({seconds})")
        self._t += seconds

    def sleep_until(self, t: float) -> None:
        self._t = max(self._t, float(t))
