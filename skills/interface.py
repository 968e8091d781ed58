"""The skill interface: what every skill (learned or analytical) is to the planner and the robot.

A skill has a `SkillSpec` (name, the text arguments it takes, symbolic preconditions and effects a
planner may check) and a `run(robot, request) -> SkillOutcome` that drives a `RobotInterface` until
the skill's end signal, success, failure or timeout. CLIP-ACT checkpoints (`skills.learned`) and the
analytical navigation skill (`skills.navigation`) share it, so the planner composes skills by name
only (`skills.registry`).

`RobotInterface` is the small protocol skills drive: the base pose (x, y, yaw), sending a
`wbc.command.Command`, stepping and time. `KinematicBase` is its minimal implementation, a planar
integrator of the commanded base twist, used to test navigation and dry-run plans. It lives here
beside the protocol because it is the protocol's reference semantics (what "send, then step" means),
not a simulator: the MJX scene + frozen WBC is `skills/sim.py`'s job.

This module imports no JAX at import time (`wbc.command` is imported lazily), so the planner, which
depends on it, stays JAX-free.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from envs.math import wrap_angle

if TYPE_CHECKING:
    from wbc.command import Command


@dataclasses.dataclass(frozen=True)
class Pose2D:
    """A planar base pose in the world (map) frame.

    Attributes:
      x: position [m].
      y: position [m].
      yaw: heading [rad], counter-clockwise from the world x axis.
    """

    x: float
    y: float
    yaw: float = 0.0

    def __post_init__(self):
        for f in ("x", "y", "yaw"):
            v = getattr(self, f)
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"Pose2D.{f} must be a number, got {v!r}") from None
            if isinstance(v, bool) or not math.isfinite(fv):
                raise ValueError(f"Pose2D.{f} must be a finite number, got {v!r}")
            object.__setattr__(self, f, fv)

    def distance(self, other: Pose2D) -> float:
        """Euclidean distance [m] between the positions."""
        return math.hypot(other.x - self.x, other.y - self.y)

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.yaw)


class Status(enum.Enum):
    """How a skill run ended."""

    SUCCESS = "success"  # the skill reached its goal or emitted its end signal
    FAILURE = "failure"  # the skill gave up (stall, bad action, failed precondition)
    TIMEOUT = "timeout"  # the time budget ran out before success or failure


@dataclasses.dataclass(frozen=True)
class SkillOutcome:
    """The typed result of `Skill.run`.

    Attributes:
      status: how the run ended.
      reason: a short human-readable cause ("arrived", "end signal", "stalled: ...").
      steps: control steps executed.
      duration_s: simulated (robot) time the run took [s].
      metrics: named scalars for logging (final errors, distance travelled, end probability).
    """

    status: Status
    reason: str
    steps: int = 0
    duration_s: float = 0.0
    metrics: Mapping[str, float] = dataclasses.field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status is Status.SUCCESS


class Precondition(enum.Enum):
    """Symbolic conditions on `SymbolicState` a planner checks before a skill call."""

    HAND_EMPTY = "hand_empty"  # nothing is held
    HOLDING = "holding"  # something is held (the call's `object` argument, if it has one)
    AT_WAYPOINT = "at_waypoint"  # the robot stands at a known waypoint (the call's target)


class Effect(enum.Enum):
    """Symbolic effect of a successful skill call on `SymbolicState`."""

    MOVE = "move"  # the robot now stands at the call's target waypoint
    GRASP = "grasp"  # the robot now holds the call's `object` argument
    RELEASE = "release"  # the robot now holds nothing


@dataclasses.dataclass(frozen=True)
class SymbolicState:
    """What a planner tracks between skill calls.

    Attributes:
      at_node: the waypoint id the robot stands at, or None if unknown.
      holding: the object the robot holds, or None.
    """

    at_node: str | None = None
    holding: str | None = None


@dataclasses.dataclass(frozen=True)
class SkillSpec:
    """What a planner needs to know about a skill, without loading it.

    Attributes:
      name: unique name the planner uses (`navigate`, `pick`, ...).
      description: one line for the LLM prompt.
      text_args: names of the text arguments, in the order the skill's language encoder receives
        them (e.g. ("object", "receptacle") for place: the words used for cross-attention).
      needs_target: whether a call must name a target waypoint in the scene graph.
      preconditions: checked on the symbolic state before the call.
      effects: applied to the symbolic state after a successful call.
      kind: "analytical" or "learned".
    """

    name: str
    description: str
    text_args: tuple[str, ...] = ()
    needs_target: bool = True
    preconditions: tuple[Precondition, ...] = ()
    effects: tuple[Effect, ...] = ()
    kind: str = "learned"

    def __post_init__(self):
        if not self.name or not self.name.replace("_", "").isalnum():
            raise ValueError(f"SkillSpec.name must be a non-empty identifier, got {self.name!r}")
        if len(set(self.text_args)) != len(self.text_args):
            raise ValueError(f"SkillSpec {self.name!r}: duplicate text_args {self.text_args}")
        if self.kind not in ("analytical", "learned"):
            raise ValueError(
                f"SkillSpec {self.name!r}: kind must be analytical|learned, got {self.kind!r}"
            )
        if not all(isinstance(p, Precondition) for p in self.preconditions):
            raise ValueError(f"SkillSpec {self.name!r}: preconditions must be Precondition members")
        if not all(isinstance(e, Effect) for e in self.effects):
            raise ValueError(f"SkillSpec {self.name!r}: effects must be Effect members")

    def check(self, state: SymbolicState, args: Mapping[str, str], target: str | None) -> list[str]:
        """Unmet preconditions of a call in `state`, as messages (empty if the call may run)."""
        problems = []
        for p in self.preconditions:
            if p is Precondition.HAND_EMPTY and state.holding is not None:
                problems.append(
                    f"{self.name} needs an empty hand but the robot holds {state.holding!r}"
                )
            elif p is Precondition.HOLDING:
                obj = args.get("object")
                if state.holding is None:
                    problems.append(f"{self.name} needs a held object but the hand is empty")
                elif obj is not None and obj != state.holding:
                    problems.append(f"{self.name} of {obj!r} but the robot holds {state.holding!r}")
            elif p is Precondition.AT_WAYPOINT and (target is None or state.at_node != target):
                problems.append(
                    f"{self.name} must run at waypoint {target!r} but the robot is at {state.at_node!r}"
                )
        return problems

    def apply(
        self, state: SymbolicState, args: Mapping[str, str], target: str | None
    ) -> SymbolicState:
        """The symbolic state after a successful call."""
        for e in self.effects:
            if e is Effect.MOVE:
                state = dataclasses.replace(state, at_node=target)
            elif e is Effect.GRASP:
                state = dataclasses.replace(state, holding=args.get("object", "object"))
            elif e is Effect.RELEASE:
                state = dataclasses.replace(state, holding=None)
        return state


@dataclasses.dataclass(frozen=True)
class SkillRequest:
    """One invocation of a skill, resolved against the scene graph by the executor.

    Attributes:
      args: text arguments by name (must cover `SkillSpec.text_args`).
      target: the pose of the target waypoint, or None for skills that act where they stand.
      path: poses to pass through before `target` (the graph edges' waypoints), excluding target.
      timeout_s: overrides the skill's default time budget [s] if set.
    """

    args: Mapping[str, str] = dataclasses.field(default_factory=dict)
    target: Pose2D | None = None
    path: tuple[Pose2D, ...] = ()
    timeout_s: float | None = None

    def texts(self, spec: SkillSpec) -> tuple[str, ...]:
        """The text arguments in the order `spec.text_args` declares."""
        missing = [a for a in spec.text_args if a not in self.args]
        if missing:
            raise ValueError(
                f"skill {spec.name!r} needs text args {missing}; got {dict(self.args)}"
            )
        return tuple(self.args[a] for a in spec.text_args)


@runtime_checkable
class RobotInterface(Protocol):
    """The robot (sim or hardware) as skills see it. Commands go to the WBC.

    `send` sets the command the WBC tracks from now on; `step` advances one control period of
    `control_dt` seconds.
    """

    @property
    def control_dt(self) -> float:
        """Control period [s]."""
        ...

    @property
    def last_command(self) -> Command | None:
        """The command most recently sent, or None (skills keep its arm part when they only drive)."""
        ...

    def time(self) -> float:
        """Robot time [s]."""
        ...

    def base_pose(self) -> Pose2D:
        """The base's planar pose in the map frame."""
        ...

    def observe(self) -> Any:
        """What a learned policy consumes (images, proprioception); free-form per robot."""
        ...

    def send(self, command: Command) -> None: ...

    def step(self) -> None: ...


class Skill(Protocol):
    """A runnable skill."""

    @property
    def spec(self) -> SkillSpec: ...

    def run(self, robot: RobotInterface, request: SkillRequest) -> SkillOutcome:
        """Execute until the end signal, success, failure or timeout."""
        ...


@dataclasses.dataclass(frozen=True)
class Disc:
    """A circular obstacle [m] the kinematic base cannot enter."""

    x: float
    y: float
    radius: float


class KinematicBase:
    """A planar base that integrates the commanded base twist (reference `RobotInterface`).

    The twist (vx, vy, yaw rate) is in the base yaw frame, as `wbc.command.Command` defines it.
    With `holonomic=False` it is a unicycle (vy is ignored). `lag_s` > 0 adds a first-order lag
    between the command and the realised twist (a crude stand-in for the WBC's tracking). A step
    that would enter an obstacle disc leaves the position unchanged (the base is blocked), which is
    how tests provoke a stall.
    """

    def __init__(
        self,
        pose: Pose2D,
        *,
        control_dt: float = 0.02,
        holonomic: bool = True,
        lag_s: float = 0.0,
        obstacles: Sequence[Disc] = (),
    ):
        if control_dt <= 0.0:
            raise ValueError(f"control_dt must be > 0, got {control_dt}")
        if lag_s < 0.0:
            raise ValueError(f"lag_s must be >= 0, got {lag_s}")
        self._pose = pose
        self._dt = control_dt
        self._holonomic = holonomic
        self._lag = lag_s
        self._obstacles = tuple(obstacles)
        self._twist = (0.0, 0.0, 0.0)
        self._command: Command | None = None
        self._t = 0.0
        self.distance_travelled = 0.0

    @property
    def control_dt(self) -> float:
        return self._dt

    @property
    def last_command(self) -> Command | None:
        return self._command

    def time(self) -> float:
        return self._t

    def base_pose(self) -> Pose2D:
        return self._pose

    def observe(self) -> dict[str, Any]:
        return {"base_pose": self._pose.as_tuple(), "time": self._t}

    def send(self, command: Command) -> None:
        self._command = command

    def step(self) -> None:
        cmd = (0.0, 0.0, 0.0)
        if self._command is not None:
            tw = [float(v) for v in list(self._command.base_twist)]
            cmd = (tw[0], tw[1] if self._holonomic else 0.0, tw[2])
        a = 1.0 if self._lag == 0.0 else min(1.0, self._dt / self._lag)
        self._twist = tuple(t + a * (c - t) for t, c in zip(self._twist, cmd, strict=True))
        vx, vy, wz = self._twist
        p = self._pose
        c, s = math.cos(p.yaw), math.sin(p.yaw)
        nx = p.x + (c * vx - s * vy) * self._dt
        ny = p.y + (s * vx + c * vy) * self._dt
        if any(math.hypot(nx - o.x, ny - o.y) < o.radius for o in self._obstacles):
            nx, ny = p.x, p.y
        self.distance_travelled += math.hypot(nx - p.x, ny - p.y)
        self._pose = Pose2D(nx, ny, wrap_angle(p.yaw + wz * self._dt))
        self._t += self._dt
