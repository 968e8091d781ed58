"""The analytical navigation skill: a PD waypoint follower on the WBC's base twist.

WildLMa navigates between the scene graph's pose-level waypoints with an analytical skill. Here the
executor resolves a `navigate` call into the poses along the graph's edges (`SkillRequest.path`,
then `target`); the skill drives the base twist of `wbc.command.Command` through them:

- far from the current goal it turns toward it and walks (forward speed scaled by the cosine of the
  heading error, so a unicycle-like gait never walks sideways off course; lateral velocity is also
  commanded for the holonomic base), PD on the body-frame position error;
- intermediate waypoints are passed within `pass_tol`; at the final one it stops within `pos_tol`
  and turns in place to the waypoint's heading (the pose the robot acts from) within `yaw_tol`
  (with hysteresis: the turn is abandoned only if the base drifts beyond 2 `pos_tol`);
- the twist is clipped to `CommandLimits` (linear part scaled so its direction is kept), and
  raised to `min_speed` / `min_yaw_rate` while outside the tolerances: the shipped WBC stands
  still under small twists (docs/notes/deploy.md), so a PD that tapers off near the goal would
  stop short and stall;
- a turn toward a far goal (facing more than 45 deg away from it) creeps forward at `turn_speed`:
  the shipped WBC stops stepping after ~0.4 rad of a pure in-place left turn below its top yaw
  rate, but keeps turning when the turn has a small forward part (a tight arc); near the goal
  and in the final alignment it turns in place at no less than `min_yaw_rate`;
- it fails with "stalled" when the progress measure (distance + `yaw_weight` x heading error) has
  not dropped by `stall_min_progress` within `stall_window_s`, and times out after `timeout_s`.

The arm part of the command (EE pose, gripper) is kept from the robot's last command, so walking
with a grasped object keeps it grasped.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from skills.interface import (
    Pose2D,
    RobotInterface,
    SkillOutcome,
    SkillRequest,
    SkillSpec,
    Status,
    wrap_angle,
)
from wbc.command import Command, CommandLimits


@dataclasses.dataclass(frozen=True)
class NavigationConfig:
    """Gains, tolerances and limits of the waypoint follower.

    Attributes:
      kp_lin: position gain [1/s] (m/s per m of error).
      kd_lin: position damping [s] on the error's rate of change.
      kp_yaw: heading gain [1/s].
      kd_yaw: heading damping [s].
      pos_tol: arrival tolerance [m] at the final waypoint.
      yaw_tol: arrival heading tolerance [rad] at the final waypoint.
      pass_tol: radius [m] within which an intermediate waypoint counts as passed.
      limits: the WBC's command ranges; the twist is clipped to them.
      max_speed: extra cap [m/s] on the linear speed (<= the limits).
      min_speed: least linear speed [m/s] commanded while the goal is farther than `pos_tol`
        (0: none). The shipped WBC does not walk under ~0.35 m/s commanded (0.3: 0.0 m/s,
        0.4: 0.19 m/s, 0.6: 0.67 m/s walked; docs/notes/deploy.md).
      min_yaw_rate: least yaw rate [rad/s] commanded while the heading error exceeds `yaw_tol`
        (0: none).
      turn_speed: forward speed [m/s] commanded while turning toward a goal farther than
        `turn_creep_dist` (0: turn in place). The shipped WBC's in-place left turns stop after
        ~0.4 rad below +1.0 rad/s (right turns from -0.8 keep going); with 0.3 m/s forward it
        turns at 0.8-1.0 rad/s either way on an arc of ~0.2 m radius (docs/notes/deploy.md).
      turn_creep_dist: goals nearer than this [m] (and the final alignment) are turned to in
        place: a unicycle cannot reach a point inside its turning circle.
      stall_window_s: time [s] without progress after which the skill reports a stall.
      stall_min_progress: progress [m-equivalent] that resets the stall timer.
      yaw_weight: metres per radian of heading error in the progress measure.
      timeout_s: default time budget [s] of one call.
    """

    kp_lin: float = 1.2
    kd_lin: float = 0.05
    kp_yaw: float = 2.0
    kd_yaw: float = 0.02
    pos_tol: float = 0.10
    yaw_tol: float = 0.10
    pass_tol: float = 0.35
    limits: CommandLimits = dataclasses.field(default_factory=CommandLimits)
    max_speed: float = 0.8
    min_speed: float = 0.45
    min_yaw_rate: float = 1.0
    turn_speed: float = 0.3
    turn_creep_dist: float = 0.8
    stall_window_s: float = 2.0
    stall_min_progress: float = 0.05
    yaw_weight: float = 0.25
    timeout_s: float = 120.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "limits":
                continue
            if not isinstance(v, int | float) or not math.isfinite(v) or v < 0.0:
                raise ValueError(
                    f"NavigationConfig.{f.name} must be a finite number >= 0, got {v!r}"
                )
        for f in ("pos_tol", "yaw_tol", "pass_tol", "max_speed", "stall_window_s", "timeout_s"):
            if getattr(self, f) <= 0.0:
                raise ValueError(f"NavigationConfig.{f} must be > 0, got {getattr(self, f)}")
        if self.turn_speed > self.max_speed:
            raise ValueError(
                f"NavigationConfig.turn_speed ({self.turn_speed}) must be <= max_speed "
                f"({self.max_speed})"
            )
        if self.min_speed > self.max_speed:
            raise ValueError(
                f"NavigationConfig.min_speed ({self.min_speed}) must be <= max_speed "
                f"({self.max_speed})"
            )
        if self.pass_tol < self.pos_tol:
            raise ValueError(
                f"NavigationConfig.pass_tol ({self.pass_tol}) must be >= pos_tol ({self.pos_tol})"
            )


_MIN_SPEED_COS = math.cos(math.pi / 4)  # min_speed applies with the goal within 45 deg ahead
_STOW_EE_POS = np.array([0.45, 0.0, 0.25], np.float32)
_STOW_EE_QUAT = np.array([1.0, 0.0, 0.0, 0.0], np.float32)


def pd_twist(
    cfg: NavigationConfig,
    pose: Pose2D,
    goal: Pose2D,
    *,
    align: bool,
    prev_error: tuple[float, float, float] | None,
    dt: float,
) -> tuple[np.ndarray, tuple[float, float, float]]:
    """One PD step toward `goal`.

    Args:
      cfg: gains and limits.
      pose: current base pose.
      goal: the waypoint being approached.
      align: turn to `goal.yaw` (the final approach) instead of toward the goal's position, and
        hold the position with the full PD (no heading-error scaling of the forward speed).
      prev_error: the (ex, ey, eyaw) this function returned last step for the same goal, or None.
      dt: control period [s].

    Returns:
      (3,) twist (vx, vy, yaw rate) in the base yaw frame, clipped to the limits, and the
      body-frame error (ex, ey, eyaw) for the next call's derivative term.
    """
    dx, dy = goal.x - pose.x, goal.y - pose.y
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    ex, ey = c * dx + s * dy, -s * dx + c * dy
    heading = goal.yaw if align else math.atan2(dy, dx)
    eyaw = wrap_angle(heading - pose.yaw)
    if prev_error is None:
        dex = dey = deyaw = 0.0
    else:
        dex, dey = (ex - prev_error[0]) / dt, (ey - prev_error[1]) / dt
        deyaw = wrap_angle(eyaw - prev_error[2]) / dt
    vx = cfg.kp_lin * ex + cfg.kd_lin * dex
    if not align:
        vx *= max(math.cos(eyaw), 0.0)
    vy = cfg.kp_lin * ey + cfg.kd_lin * dey
    wz = cfg.kp_yaw * eyaw + cfg.kd_yaw * deyaw
    lim = cfg.limits
    scale = 1.0
    speed = math.hypot(vx, vy)
    # The WBC stands still under small twists: raise the speed while the goal is out of
    # tolerance, but only facing it (or holding the final pose), not sideways during a turn.
    facing = align or math.cos(eyaw) >= _MIN_SPEED_COS
    if 0.0 < speed < cfg.min_speed and facing and math.hypot(ex, ey) > cfg.pos_tol:
        scale = cfg.min_speed / speed
    if speed > cfg.max_speed:
        scale = cfg.max_speed / speed
    for v, (lo, hi) in ((vx, lim.vx), (vy, lim.vy)):
        if v * scale > hi > 0.0:
            scale = hi / v
        elif v * scale < lo < 0.0:
            scale = lo / v
    vx, vy = vx * scale, vy * scale
    if lim.vy == (0.0, 0.0):
        vy = 0.0
    # A left turn in place stalls the shipped WBC below its top yaw rate; a turn with a forward
    # creep does not. Near the goal (inside the arc) it turns in place at `min_yaw_rate`.
    far = math.hypot(ex, ey) > cfg.turn_creep_dist
    if not facing and far and vx < cfg.turn_speed:
        vx = min(cfg.turn_speed, lim.vx[1])
    if abs(eyaw) > cfg.yaw_tol and 0.0 < abs(wz) < cfg.min_yaw_rate:
        wz = math.copysign(cfg.min_yaw_rate, wz)
    wz = min(max(wz, lim.yaw_rate[0]), lim.yaw_rate[1])
    return np.array([vx, vy, wz], np.float32), (ex, ey, eyaw)


class NavigationSkill:
    """Follows `request.path` then stops at `request.target` (see the module docstring)."""

    def __init__(self, spec: SkillSpec, cfg: NavigationConfig | None = None):
        self._spec = spec
        self.cfg = cfg if cfg is not None else NavigationConfig()

    @property
    def spec(self) -> SkillSpec:
        return self._spec

    def _command(self, robot: RobotInterface, twist: np.ndarray) -> Command:
        last = robot.last_command
        if last is None:
            ee_pos, ee_quat, grip = _STOW_EE_POS, _STOW_EE_QUAT, np.float32(0.0)
        else:
            ee_pos, ee_quat, grip = last.ee_pos, last.ee_quat, last.gripper
        return Command(base_twist=twist, ee_pos=ee_pos, ee_quat=ee_quat, gripper=grip)

    def run(self, robot: RobotInterface, request: SkillRequest) -> SkillOutcome:
        """Drive through `request.path` to `request.target`.

        Returns:
          SUCCESS "arrived" within the tolerances, FAILURE "stalled ..." when progress stops,
          TIMEOUT after the time budget; metrics hold the final position / heading errors.
        """
        cfg = self.cfg
        if request.target is None:
            return SkillOutcome(Status.FAILURE, "navigate needs a target pose")
        goals = (*[(p, cfg.pass_tol) for p in request.path], (request.target, cfg.pos_tol))
        timeout = request.timeout_s if request.timeout_s is not None else cfg.timeout_s
        dt = robot.control_dt
        t0 = robot.time()
        start = robot.base_pose()
        i, steps, prev, align = 0, 0, None, False
        best, t_best = math.inf, t0

        def outcome(status: Status, reason: str) -> SkillOutcome:
            robot.send(self._command(robot, np.zeros(3, np.float32)))
            pose = robot.base_pose()
            return SkillOutcome(
                status,
                reason,
                steps=steps,
                duration_s=robot.time() - t0,
                metrics={
                    "nav/pos_error": pose.distance(request.target),
                    "nav/yaw_error": abs(wrap_angle(request.target.yaw - pose.yaw)),
                    "nav/waypoints_passed": float(min(i, len(request.path))),
                    "nav/start_distance": start.distance(request.target),
                },
            )

        while True:
            pose = robot.base_pose()
            goal, passed_within = goals[i]
            final = i == len(goals) - 1
            dist = pose.distance(goal)
            if not final and dist <= passed_within:
                i, prev, best, t_best = i + 1, None, math.inf, robot.time()
                continue
            yaw_err = abs(wrap_angle(goal.yaw - pose.yaw))
            if final and dist <= cfg.pos_tol and yaw_err <= cfg.yaw_tol:
                return outcome(Status.SUCCESS, "arrived")
            # Hysteresis: enter the final turn within pos_tol, leave it only beyond 2 pos_tol, so
            # a small drift while turning does not flip the heading target back to the bearing.
            if final and not align and dist <= cfg.pos_tol:
                align, prev, best = True, None, math.inf
            elif align and dist > 2.0 * cfg.pos_tol:
                align, prev = False, None
            now = robot.time()
            if now - t0 >= timeout:
                return outcome(Status.TIMEOUT, f"timeout after {timeout:.1f} s, {dist:.2f} m left")
            twist, prev = pd_twist(cfg, pose, goal, align=align, prev_error=prev, dt=dt)
            progress = dist + cfg.yaw_weight * abs(prev[2])
            if progress < best - cfg.stall_min_progress:
                best, t_best = progress, now
            elif now - t_best >= cfg.stall_window_s:
                return outcome(
                    Status.FAILURE,
                    f"stalled: less than {cfg.stall_min_progress} m progress in "
                    f"{cfg.stall_window_s} s at ({pose.x:.2f}, {pose.y:.2f}), {dist:.2f} m from "
                    f"waypoint {i + 1}/{len(goals)}",
                )
            robot.send(self._command(robot, twist))
            robot.step()
            steps += 1


def make_navigation_skill(spec: SkillSpec, cfg: NavigationConfig | None = None) -> NavigationSkill:
    """Registry factory for `navigate`."""
    return NavigationSkill(spec, cfg)
