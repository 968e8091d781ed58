"""The control loop: fixed-rate ticks of observe -> safety -> policy -> safety -> send -> step.

Scheduling is deadline based: tick k is due at `start + k * control_dt` on the shared clock, so
compute time never accumulates into drift (a `sleep(dt)` loop runs slow by its own compute).
A tick that finishes after the next deadline is a miss; the loop then skips to the first future
deadline instead of bursting to catch up, because stale back-to-back commands help no robot.
Latency (wake to command sent) and wake jitter are logged per tick with p50/p99 on the loop's
clock, which is what the deadlines see. The tick's compute time is logged too, always on the
wall clock (`time.perf_counter`): under a `FakeClock` (tests, sim runs as fast as physics
allows) the loop's clock does not advance while the policy computes, so its latency reads only
the compute a test injects (`FakeClock.advance`), and `compute` is what the tick really cost on
this CPU, the number that says whether the loop would hold its rate on a robot. On
`MonotonicClock` the two agree. A policy that
raises sends the robot to DAMPING and the loop keeps commanding it, rather than dying with the
last target latched in the motors.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from typing import Protocol

import numpy as np

from runtime.clock import Clock
from runtime.robot_io import Driver, JointCommand, RobotState
from runtime.safety import (
    Mode,
    Operator,
    PolicyOutput,
    SafetyConfig,
    command,
    gate_command,
    initial_state,
    update_mode,
)

Command = Mapping[str, np.ndarray]
CommandSource = Callable[[], tuple[Command, float]]  # -> (high-level command, its clock stamp)
OperatorSource = Callable[[int, float], Operator]  # (tick, now) -> operator input


class Policy(Protocol):
    def reset(self) -> None:
        """Called on every entry into POLICY mode (recurrent state starts afresh)."""
        ...

    def __call__(self, state: RobotState, cmd: Command) -> PolicyOutput: ...


@dataclasses.dataclass
class LoopLog:
    """Per-tick timing and what safety did; `p50`/`p99` of latency in seconds."""

    latency: list[float] = dataclasses.field(default_factory=list)  # wake -> sent, loop clock
    compute: list[float] = dataclasses.field(default_factory=list)  # wake -> sent, wall clock
    jitter: list[float] = dataclasses.field(default_factory=list)  # wake - deadline
    modes: list[Mode] = dataclasses.field(default_factory=list)
    commands: list[JointCommand] = dataclasses.field(default_factory=list)
    stale_commands: int = 0
    misses: int = 0
    reasons: list[str] = dataclasses.field(default_factory=list)  # each entry into DAMPING

    def percentile(self, q: float, of: str = "latency") -> float:
        values = getattr(self, of)
        return float(np.percentile(values, q)) if values else float("nan")

    def summary(self) -> dict[str, float]:
        """Latency, compute and jitter percentiles [ms], misses and ticks, for logs and
        benchmarks (`compute_*` is wall time whatever the clock)."""
        ms = {
            f"{of}_p{q}_ms": 1e3 * self.percentile(q, of)
            for of in ("latency", "compute", "jitter")
            for q in (50, 99)
        }
        return {
            **ms,
            "misses": self.misses,
            "ticks": len(self.latency),
            "stale_commands": self.stale_commands,
        }

    @property
    def p50(self) -> float:
        return self.percentile(50)

    @property
    def p99(self) -> float:
        return self.percentile(99)


class ControlLoop:
    """One robot, one policy, one safety config, one clock.

    Args:
      operator: tick input (e-stop, stand up, start policy, reset).
      commands: the high-level command source; `gate_command` replaces a stale one.
      keep_commands: log every JointCommand (tests, replays); off for long runs.
      timer: the wall clock that times each tick's compute (`LoopLog.compute`).
    """

    def __init__(
        self,
        driver: Driver,
        policy: Policy,
        safety: SafetyConfig,
        clock: Clock,
        operator: OperatorSource,
        commands: CommandSource,
        *,
        keep_commands: bool = False,
        timer: Callable[[], float] = time.perf_counter,
    ):
        self.driver, self.policy, self.safety, self.clock = driver, policy, safety, clock
        self.operator, self.commands, self.keep_commands = operator, commands, keep_commands
        self.timer = timer
        self.state = initial_state(len(safety.q_min), clock.now())
        self.log = LoopLog()
        self._ticks = 0
        self._last_fresh: Command = {}
        self._next: float | None = None  # the next tick's deadline

    def tick(self) -> JointCommand:
        """One control step at the clock's current time."""
        now = self.clock.now()
        rs = self.driver.observe()
        before = self.state.mode
        self.state = update_mode(self.safety, self.state, rs, now, self.operator(self._ticks, now))
        out = None
        if self.state.mode == Mode.POLICY:
            if before != Mode.POLICY:
                self.policy.reset()
            cmd, stamp = self.commands()
            if now - stamp <= self.safety.max_command_age:
                self._last_fresh = cmd
            used, stale = gate_command(self.safety, cmd, stamp, now, self._last_fresh or cmd)
            self.log.stale_commands += int(stale)
            try:
                out = self.policy(rs, used)
            except Exception as e:  # noqa: BLE001 - any policy failure must end in damping
                reason = f"policy raised {type(e).__name__}: {e}"
                self.state = dataclasses.replace(
                    self.state, mode=Mode.DAMPING, since=now, reason=reason
                )
        self.state, joint_cmd = command(self.safety, self.state, rs, now, out)
        self.driver.send(joint_cmd)
        if self.state.mode == Mode.DAMPING and before != Mode.DAMPING:
            self.log.reasons.append(self.state.reason)
        self.log.modes.append(self.state.mode)
        if self.keep_commands:
            self.log.commands.append(joint_cmd)
        self._ticks += 1
        return joint_cmd

    def run(self, ticks: int) -> LoopLog:
        """`ticks` deadline-scheduled control steps (each also advances the driver)."""
        dt = self.safety.control_dt
        now = self.clock.now()
        deadline = now if self._next is None else self._next  # a later run() keeps the grid
        if deadline < now:
            deadline += math.ceil((now - deadline) / dt) * dt
        for _ in range(ticks):
            self.clock.sleep_until(deadline)
            wake, wall = self.clock.now(), self.timer()
            self.tick()
            sent, wall_sent = self.clock.now(), self.timer()
            self.driver.step()
            done = self.clock.now()
            self.log.latency.append(sent - wake)
            self.log.compute.append(wall_sent - wall)
            self.log.jitter.append(wake - deadline)
            deadline += dt
            if done > deadline:
                self.log.misses += 1
                deadline += math.ceil((done - deadline) / dt) * dt
        self._next = deadline
        return self.log
