"""Safety: the deploy state machine and the rules that stand between a policy and the motors.

States follow unitree_rl_lab's FSM: PASSIVE (zero torque) -> STAND_UP (interpolate from the
measured pose to the default pose over `stand_up_seconds`) -> POLICY -> DAMPING (kp = 0, kd > 0:
the robot sinks slowly instead of collapsing or thrashing). Rules, each a pure function here:

- e-stop from any state -> DAMPING; DAMPING -> PASSIVE only on an operator reset with the joints
  nearly still.
- stale robot state (older than `max_state_age`) -> DAMPING on the first tick that sees it, so
  within one control period of crossing the limit.
- tilt beyond `max_tilt` (walk-these-ways' tilt stop) or a non-finite state -> DAMPING.
- a joint over `overspeed` x its speed limit on `overspeed_ticks` consecutive state samples, or
  over `overspeed_hard` x on one -> DAMPING. A runaway joint stays fast; the trained gait's
  swing-leg touchdowns do not: in C MuJoCo the shipped WBC's calves exceed 1.2 x their rated
  15.55 rad/s on 1-2 % of 50 Hz samples when walking at 0.45-0.8 m/s (peaks 1.56 x), never on
  two samples in a row (docs/notes/deploy.md), so a one-sample rule stopped normal walks.
- under the policy, a trunk below `min_base_height` (a fall; the height of the state estimator)
  -> DAMPING. Not in STAND_UP: a robot rises from lying lower than that.
- a non-finite policy output -> DAMPING (never clamped into something that looks valid).
- targets are clamped to a maximum step per tick (LeRobot's `max_relative_target`), to the torque
  the PD law may ask for at the measured state (|kp (q* - q) + kd (dq* - dq) + tau| <= tau_max),
  and to the joint range; dq targets to the speed limits and feed-forward torque to the effort.
- a stale high-level command -> its twist fields zeroed, everything else held at the last fresh
  value (`gate_command`).

The limits come from the artifact (`SafetyConfig.from_manifest`: its `safety` section, written by
the exporter), so no deploy script hard-codes them; an override may tighten them, never loosen.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
from collections.abc import Mapping

import numpy as np

from runtime.manifest import MANIFEST_FILE, ArtifactError, Manifest, RobotSpec
from runtime.robot_io import POLICY_JOINTS, JointCommand, RobotState, index_map


class Mode(enum.IntEnum):
    PASSIVE = 0
    STAND_UP = 1
    POLICY = 2
    DAMPING = 3


@dataclasses.dataclass(frozen=True)
class SafetyConfig:
    """Limits in the runtime's policy joint order (`POLICY_JOINTS`) and the rule thresholds."""

    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    dq_max: tuple[float, ...]
    tau_max: tuple[float, ...]
    default_pose: tuple[float, ...]
    stand_kp: tuple[float, ...]
    stand_kd: tuple[float, ...]
    damping_kd: tuple[float, ...]
    control_dt: float = 0.02
    stand_up_seconds: float = 2.0
    # rad per tick (5 rad/s at 50 Hz): one for every joint, or one per joint (runtime order)
    max_target_step: float | tuple[float, ...] = 0.1
    max_state_age: float = 0.03  # s: 1.5 periods at 50 Hz, 15 missed packets at 500 Hz
    max_command_age: float = 0.25  # s without a fresh high-level command -> zero twist / hold
    max_tilt: float = 1.0  # rad between trunk z and world z
    overspeed: float = 1.2  # measured |dq| above overspeed * dq_max, sustained -> damping
    overspeed_ticks: int = 2  # consecutive state samples over `overspeed` that damp
    overspeed_hard: float = 1.8  # measured |dq| above this * dq_max on one sample -> damping
    reset_speed: float = 0.2  # rad/s: all joints slower than this to leave DAMPING
    zero_on_stale: tuple[str, ...] = ("twist",)  # command fields zeroed when stale; others hold
    min_base_height: float | None = None  # m: a lower trunk under the policy -> damping

    def __post_init__(self):
        n = len(self.q_min)
        for f in (
            "q_max",
            "dq_max",
            "tau_max",
            "default_pose",
            "stand_kp",
            "stand_kd",
            "damping_kd",
        ):
            if len(getattr(self, f)) != n:
                raise ValueError(f"SafetyConfig.{f} needs {n} entries, got {len(getattr(self, f))}")
        steps = np.asarray(self.max_target_step, float)
        if steps.ndim > 1 or (steps.ndim == 1 and len(steps) != n):
            raise ValueError(
                f"SafetyConfig.max_target_step needs 1 or {n} entries, got {steps.shape}"
            )
        if not (self.overspeed_ticks >= 1 and self.overspeed_hard >= self.overspeed > 0):
            raise ValueError(
                "SafetyConfig: overspeed_ticks >= 1 and overspeed_hard >= overspeed > 0, got "
                f"{self.overspeed_ticks}, {self.overspeed_hard}, {self.overspeed}"
            )
        if np.any(~(steps > 0)) or self.stand_up_seconds <= 0 or self.max_state_age <= 0:
            raise ValueError("SafetyConfig: max_target_step, stand_up_seconds, max_state_age > 0")

    @classmethod
    def for_robot(cls, spec: RobotSpec, **overrides) -> SafetyConfig:
        """The robot's own limits, pose and gains (stand-up and damping use its trained gains),
        reordered by name from the spec's joint order to the runtime's (`POLICY_JOINTS`).
        An artifact's deploy limits are `from_manifest`'s."""
        fields = {"q_min": spec.q_min, "q_max": spec.q_max, "dq_max": spec.dq_max,
                  "tau_max": spec.tau_max, "default_pose": spec.default_pose,
                  "stand_kp": spec.kp, "stand_kd": spec.kd, "damping_kd": spec.kd}  # fmt: skip
        fields = {k: _runtime_order(spec.policy_joints, v) for k, v in fields.items()}
        return cls(**{**fields, "control_dt": spec.control_dt, **overrides})

    @classmethod
    def from_manifest(
        cls, manifest: Manifest, where: str = MANIFEST_FILE, **overrides
    ) -> SafetyConfig:
        """The artifact's limits (`safety` section) with its pose and gains (`robot`).

        Args:
          where: the manifest's path, for errors.
          overrides: other `SafetyConfig` fields (stand-up time, watchdogs); a limit of the
            manifest may be overridden only by a tighter one.
        Raises:
          ArtifactError: no robot or safety section.
          ValueError: an override that loosens a limit of the artifact.
        """
        if manifest.robot is None or manifest.safety is None:
            missing = "robot" if manifest.robot is None else "safety"
            raise ArtifactError(where, missing, "missing: the safety layer needs the limits")
        s = manifest.safety
        per_joint = functools.partial(_runtime_order, manifest.robot.policy_joints)
        limits = {
            "q_min": per_joint(s.q_min), "q_max": per_joint(s.q_max),
            "dq_max": per_joint(s.dq_max), "tau_max": per_joint(s.tau_max),
            "max_target_step": per_joint(s.max_target_step)
            if isinstance(s.max_target_step, tuple) else s.max_target_step,
            "max_tilt": s.max_tilt,
            "min_base_height": s.min_base_height,
        }  # fmt: skip
        for name, value in overrides.items():
            if name in limits and _loosens(name, value, limits[name]):
                raise ValueError(
                    f"SafetyConfig override {name}={value} loosens the limit of {where} "
                    f"(safety.{name} = {limits[name]})"
                )
        return cls.for_robot(manifest.robot, **{**limits, **overrides})


def _runtime_order(joints: tuple[str, ...], values) -> tuple[float, ...]:
    """A per-joint tuple in `joints` order -> the runtime's `POLICY_JOINTS` order, by name."""
    return tuple(float(x) for x in np.asarray(values, float)[index_map(joints, POLICY_JOINTS)])


def _loosens(name: str, value, limit) -> bool:
    """Whether `value` for field `name` allows more than the artifact's `limit`."""
    if name == "min_base_height":
        return limit is not None and (value is None or value < limit)
    lower_bound = name == "q_min"  # a lower bound loosens downwards, every other limit upwards
    v, lim = np.asarray(value, float), np.asarray(limit, float)
    if name == "max_target_step" and (v.ndim == 0 or lim.ndim == 0):  # one step for every joint
        v, lim = np.broadcast_arrays(v, lim)
    return bool(v.shape != lim.shape or np.any(v < lim if lower_bound else v > lim))


@dataclasses.dataclass(frozen=True)
class Operator:
    """One tick of operator input (keyboard, joystick, a test)."""

    estop: bool = False
    stand_up: bool = False
    start_policy: bool = False
    reset: bool = False


@dataclasses.dataclass(frozen=True)
class PolicyOutput:
    """What a policy asks for, policy joint order."""

    q: np.ndarray  # (18,) joint targets
    kp: np.ndarray
    kd: np.ndarray
    gripper: float
    dq: np.ndarray | None = None  # default zeros
    tau: np.ndarray | None = None  # default zeros


@dataclasses.dataclass(frozen=True)
class SafetyState:
    mode: Mode
    since: float  # clock time the mode was entered
    start_pose: np.ndarray  # measured pose when STAND_UP began
    last_q: np.ndarray  # the last commanded target (the step limit's reference)
    reason: str = ""  # why the last DAMPING was entered
    over_ticks: int = 0  # consecutive state samples with a joint over `overspeed` x dq_max


def initial_state(n: int, now: float) -> SafetyState:
    return SafetyState(Mode.PASSIVE, now, np.zeros(n), np.full(n, np.nan))


def tilt(quat: np.ndarray) -> float:
    """Angle [rad] between the trunk's z axis and world z, from a (w, x, y, z) quaternion."""
    _, x, y, _ = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return float(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))


def state_fault(cfg: SafetyConfig, rs: RobotState, now: float) -> str | None:
    """Why the robot state forbids anything but damping, or None."""
    age = now - rs.stamp
    if age > cfg.max_state_age:
        return f"stale robot state ({age * 1e3:.1f} ms old > {cfg.max_state_age * 1e3:.1f} ms)"
    arrays = (rs.joint_pos, rs.joint_vel, rs.base_quat, rs.base_gyro)
    if not all(np.all(np.isfinite(a)) for a in arrays):
        return "non-finite robot state"
    if (angle := tilt(rs.base_quat)) > cfg.max_tilt:
        return f"tilt {angle:.2f} rad > {cfg.max_tilt:.2f}"
    return None


def speed_fault(cfg: SafetyConfig, rs: RobotState, over_ticks: int) -> tuple[str | None, int]:
    """The over-speed rule on a finite state: (why it damps or None, the new count of consecutive
    samples over `overspeed` x dq_max; `over_ticks` is the count before this sample)."""
    speed, dq_max = np.abs(rs.joint_vel), np.asarray(cfg.dq_max)
    over = speed > cfg.overspeed * dq_max
    ticks = over_ticks + 1 if np.any(over) else 0
    hard = speed > cfg.overspeed_hard * dq_max
    if np.any(hard) or ticks >= cfg.overspeed_ticks:
        j = int(np.argmax(hard)) if np.any(hard) else int(np.argmax(over))
        return f"joint {j} over speed ({rs.joint_vel[j]:.1f} rad/s, {ticks} sample(s))", ticks
    return None, ticks


def fall_fault(cfg: SafetyConfig, rs: RobotState) -> str | None:
    """Why the policy must stop because the trunk fell below `min_base_height`, or None."""
    if cfg.min_base_height is None:
        return None
    if rs.base_pos is None:
        return "no trunk height estimate (the min_base_height rule needs base_pos)"
    z = float(np.asarray(rs.base_pos)[2])
    if not z >= cfg.min_base_height:  # NaN fails too
        return f"trunk height {z:.3f} m < {cfg.min_base_height:.3f} m"
    return None


def policy_fault(out: PolicyOutput) -> str | None:
    arrays = [out.q, out.kp, out.kd, np.atleast_1d(out.gripper)]
    arrays += [a for a in (out.dq, out.tau) if a is not None]
    if not all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays):
        return "non-finite policy output"
    if np.any(np.asarray(out.kp) < 0) or np.any(np.asarray(out.kd) < 0):
        return "negative policy gains"
    return None


def update_mode(
    cfg: SafetyConfig, st: SafetyState, rs: RobotState, now: float, op: Operator
) -> SafetyState:
    """Transitions from operator input and robot-state faults (before the policy runs)."""

    def to(mode: Mode, reason: str = "", **kw) -> SafetyState:
        return dataclasses.replace(st, mode=mode, since=now, reason=reason or st.reason, **kw)

    if op.estop:
        return st if st.mode == Mode.DAMPING else to(Mode.DAMPING, "e-stop")
    fault = state_fault(cfg, rs, now)
    if fault is None:
        fault, ticks = speed_fault(cfg, rs, st.over_ticks)
        if ticks != st.over_ticks:
            st = dataclasses.replace(st, over_ticks=ticks)
    if st.mode == Mode.POLICY and fault is None:
        fault = fall_fault(cfg, rs)
    if st.mode in (Mode.STAND_UP, Mode.POLICY) and fault is not None:
        return to(Mode.DAMPING, fault)
    if st.mode == Mode.PASSIVE and op.stand_up and fault is None:
        return to(Mode.STAND_UP, start_pose=np.array(rs.joint_pos, dtype=float))
    if st.mode == Mode.STAND_UP and op.start_policy and stand_progress(cfg, st, now) >= 1.0:
        return to(Mode.POLICY)
    if st.mode == Mode.DAMPING and op.reset and now - rs.stamp <= cfg.max_state_age:
        if np.all(np.abs(rs.joint_vel) < cfg.reset_speed):
            return to(Mode.PASSIVE)
    return st


def stand_progress(cfg: SafetyConfig, st: SafetyState, now: float) -> float:
    return float(np.clip((now - st.since) / cfg.stand_up_seconds, 0.0, 1.0))


def clamp_target(
    cfg: SafetyConfig, q: np.ndarray, last_q: np.ndarray, rs: RobotState,
    kp: np.ndarray, kd: np.ndarray, dq: np.ndarray, tau: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """Step limit, then the PD torque window at the measured state, then the joint range."""
    q = np.asarray(q, dtype=float)
    if np.all(np.isfinite(last_q)):
        step = np.asarray(cfg.max_target_step, float)
        q = np.clip(q, last_q - step, last_q + step)
    tau_max = np.asarray(cfg.tau_max)
    rest = kd * (dq - rs.joint_vel) + tau  # torque the PD law adds besides kp (q* - q)
    stiff = kp > 1e-9
    safe_kp = np.where(stiff, kp, 1.0)
    lo = np.where(stiff, rs.joint_pos + (-tau_max - rest) / safe_kp, -np.inf)
    hi = np.where(stiff, rs.joint_pos + (tau_max - rest) / safe_kp, np.inf)
    q = np.clip(q, np.minimum(lo, hi), np.maximum(lo, hi))
    return np.clip(q, cfg.q_min, cfg.q_max)


def command(
    cfg: SafetyConfig, st: SafetyState, rs: RobotState, now: float, out: PolicyOutput | None
) -> tuple[SafetyState, JointCommand]:
    """The motor command for the current mode; a bad policy output switches to DAMPING.

    Args:
      out: the policy's output; used (and required) only in POLICY mode.
    """
    n = len(cfg.q_min)
    zeros = np.zeros(n)
    if st.mode == Mode.POLICY:
        if out is None:
            raise ValueError("POLICY mode needs a policy output")
        fault = policy_fault(out)
        if fault is not None:
            st = dataclasses.replace(st, mode=Mode.DAMPING, since=now, reason=fault)
    if st.mode == Mode.PASSIVE:
        cmd = JointCommand(rs.joint_pos.copy(), zeros, zeros, zeros, zeros, rs.gripper_pos)
    elif st.mode == Mode.DAMPING:
        cmd = JointCommand(rs.joint_pos.copy(), zeros, zeros, np.asarray(cfg.damping_kd, float),
                           zeros, rs.gripper_pos)  # fmt: skip
    elif st.mode == Mode.STAND_UP:
        s = stand_progress(cfg, st, now)
        target = st.start_pose + s * (np.asarray(cfg.default_pose) - st.start_pose)
        kp, kd = np.asarray(cfg.stand_kp, float), np.asarray(cfg.stand_kd, float)
        q = clamp_target(cfg, target, st.last_q, rs, kp, kd, zeros, zeros)
        cmd = JointCommand(q, zeros, kp, kd, zeros, rs.gripper_pos)
    else:
        assert out is not None
        dq_max, tau_max = np.asarray(cfg.dq_max), np.asarray(cfg.tau_max)
        dq = np.clip(zeros if out.dq is None else out.dq, -dq_max, dq_max)
        tau = np.clip(zeros if out.tau is None else out.tau, -tau_max, tau_max)
        kp, kd = np.asarray(out.kp, float), np.asarray(out.kd, float)
        q = clamp_target(cfg, out.q, st.last_q, rs, kp, kd, dq, tau)
        cmd = JointCommand(q, dq, kp, kd, tau, float(out.gripper))
    last_q = cmd.q if st.mode in (Mode.STAND_UP, Mode.POLICY) else rs.joint_pos.copy()
    return dataclasses.replace(st, last_q=np.asarray(last_q, dtype=float)), cmd


def gate_command(
    cfg: SafetyConfig,
    cmd: Mapping[str, np.ndarray],
    stamp: float,
    now: float,
    last_fresh: Mapping[str, np.ndarray],
) -> tuple[dict[str, np.ndarray], bool]:
    """The high-level command to use: `cmd` if fresh, else twist zeroed and the rest held.

    Returns:
      (command, stale).
    """
    if now - stamp <= cfg.max_command_age:
        return dict(cmd), False
    held = {k: np.zeros_like(v) if k in cfg.zero_on_stale else v for k, v in last_fresh.items()}
    return held, True
