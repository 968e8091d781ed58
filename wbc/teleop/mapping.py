"""Hand-tracking teleop mapping: operator frames -> WBC commands (eq. 1 of the WildLMa paper).

- Arm: the right-wrist pose relative to its pose at engagement, T_right = (R, t), gives the EE
  command T_ee = (R, s_c t) w.r.t. the arm base (eq. 1). We compose it onto the EE command held at
  engagement (the anchor), p_ee = p_anchor + s_c t and R_ee = R R_anchor, so that engaging or
  re-engaging the clutch never jumps; with the anchor at identity this is eq. (1) verbatim. R and
  t are measured in the operator's heading frame at engagement (head yaw), so the operator may
  face any direction in the room.
- Gripper: thumb-index pinch of the right hand, with hysteresis.
- Base: a left-hand pinch engages a virtual joystick; the left-wrist displacement from the pinch
  point (in the heading frame at the pinch) beyond a 5 cm radial deadzone maps to vx, vy, and the
  wrist's yaw twist beyond an angular deadzone maps to the yaw rate; all clipped to
  `CommandLimits`.
- Clutch: a thumb-middle pinch of the right hand toggles engagement; losing right-hand tracking
  also disengages until it comes back, when the pose is re-anchored.
- Everything then goes through `wbc.teleop.shaping.shape_command` (rate limits).

The mapping is a pure function `teleop_step(state, frame, cfg) -> (state, command)` on host numpy.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs.math import mat_to_quat, quat_to_mat, wrap_angle, yaw_of_mat
from wbc.command import Command, CommandLimits
from wbc.teleop.hands import MIDDLE_TIP, THUMB_TIP, OperatorFrame, hysteresis, pinch_distance
from wbc.teleop.shaping import RateLimits, Workspace, clip_twist, make_command, shape_command


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclasses.dataclass(frozen=True)
class TeleopConfig:
    """Hand-tracking teleop mapping.

    Attributes:
      position_scale: s_c of eq. (1): EE displacement per wrist displacement (> 1: the Z1
        reaches further than a human arm).
      ee_home_pos: (3,) EE command [m] w.r.t. the arm base before the first engagement.
      ee_home_quat: (4,) EE orientation (w, x, y, z) before the first engagement.
      gripper_close_below: thumb-index distance [m] under which the gripper closes.
      gripper_open_above: thumb-index distance [m] over which it opens again.
      joystick_on_below: left thumb-index distance [m] that engages the joystick.
      joystick_off_above: distance [m] that releases it.
      clutch_on_below: right thumb-middle distance [m] that toggles the clutch (rising edge).
      clutch_off_above: distance [m] that re-arms the toggle.
      deadzone: radial deadzone [m] of the joystick displacement (the paper's 5 cm).
      lin_gain: (vx, vy) [m/s per m] beyond the deadzone.
      yaw_deadzone: deadzone [rad] of the left wrist's yaw twist.
      yaw_gain: yaw rate [rad/s per rad] beyond the yaw deadzone.
      heading_frame: express wrist motions in the head's heading at engagement / pinch.
      start_engaged: engage on the first tracked frame (else wait for a clutch toggle).
      limits: base-twist ranges of the WBC (outputs are clipped to them).
      rate: rate limits of the issued command.
      workspace: EE workspace (the command is projected into it).
    """

    position_scale: float = 1.5
    ee_home_pos: tuple[float, float, float] = (0.45, 0.0, 0.25)
    ee_home_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    gripper_close_below: float = 0.025
    gripper_open_above: float = 0.045
    joystick_on_below: float = 0.025
    joystick_off_above: float = 0.045
    clutch_on_below: float = 0.025
    clutch_off_above: float = 0.045
    deadzone: float = 0.05
    lin_gain: tuple[float, float] = (4.0, 4.0)
    yaw_deadzone: float = 0.26
    yaw_gain: float = 2.0
    heading_frame: bool = True
    start_engaged: bool = True
    limits: CommandLimits = dataclasses.field(default_factory=CommandLimits)
    rate: RateLimits = dataclasses.field(default_factory=RateLimits)
    workspace: Workspace = dataclasses.field(default_factory=Workspace)

    def __post_init__(self):
        if not self.position_scale > 0:
            raise ValueError(f"position_scale must be > 0, got {self.position_scale}")
        for on, off in (
            ("gripper_close_below", "gripper_open_above"),
            ("joystick_on_below", "joystick_off_above"),
            ("clutch_on_below", "clutch_off_above"),
        ):
            if not 0 < getattr(self, on) < getattr(self, off):
                raise ValueError(
                    f"hysteresis needs 0 < {on} < {off}, got {getattr(self, on)}, {getattr(self, off)}"
                )
        if self.deadzone < 0 or self.yaw_deadzone < 0:
            raise ValueError("deadzones must be >= 0")
        if abs(np.linalg.norm(self.ee_home_quat) - 1.0) > 1e-3:
            raise ValueError(f"ee_home_quat must be a unit quaternion, got {self.ee_home_quat}")

    def home_command(self) -> Command:
        """Zero twist, EE at home, gripper open."""
        return make_command(np.zeros(3), self.ee_home_pos, self.ee_home_quat, 0.0)


@dataclasses.dataclass(frozen=True)
class TeleopState:
    """Carry of the mapping between frames (host numpy, immutable).

    Attributes:
      command: the last issued command.
      t: time [s] of the last frame (None before the first).
      engaged: clutch state (the operator's intent).
      anchored: whether `wrist_ref`/`anchor_*` are valid (False after tracking loss or a toggle).
      wrist_ref: (4, 4) right-wrist pose at engagement.
      heading_ref: head yaw [rad] at engagement.
      anchor_pos: (3,) EE command at engagement.
      anchor_quat: (4,) EE orientation at engagement.
      gripper_closed: right thumb-index pinch state.
      clutch_pinched: right thumb-middle pinch state (for the toggle's rising edge).
      joystick_on: left pinch state.
      joystick_ref: (4, 4) left-wrist pose at the pinch.
      joystick_heading: head yaw [rad] at the pinch.
    """

    command: Command
    t: float | None = None
    engaged: bool = True
    anchored: bool = False
    wrist_ref: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    heading_ref: float = 0.0
    anchor_pos: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    anchor_quat: np.ndarray = dataclasses.field(default_factory=lambda: np.array([1.0, 0, 0, 0]))
    gripper_closed: bool = False
    clutch_pinched: bool = False
    joystick_on: bool = False
    joystick_ref: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    joystick_heading: float = 0.0


def init_state(cfg: TeleopConfig) -> TeleopState:
    """State before the first frame: EE at home, engaged iff `cfg.start_engaged`."""
    return TeleopState(command=cfg.home_command(), engaged=cfg.start_engaged)


def relative_wrist_pose(
    wrist_ref: np.ndarray, wrist: np.ndarray, heading: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """T_right = (R, t): the wrist's motion since engagement, in the heading frame.

    Args:
      wrist_ref: (4, 4) wrist pose at engagement (world).
      wrist: (4, 4) wrist pose now (world).
      heading: operator heading [rad] at engagement; motions are rotated into that frame.

    Returns:
      R: (3, 3) rotation of the wrist since engagement (world-fixed axes, heading frame).
      t: (3,) translation of the wrist [m] since engagement (heading frame).
    """
    Rz = _rot_z(heading)
    R_world = wrist[:3, :3] @ wrist_ref[:3, :3].T
    t_world = wrist[:3, 3] - wrist_ref[:3, 3]
    return Rz.T @ R_world @ Rz, Rz.T @ t_world


def ee_from_wrist(
    R: np.ndarray,
    t: np.ndarray,
    scale: float,
    anchor_pos: np.ndarray | None = None,
    anchor_quat: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (1): T_ee = (R, s_c t), composed onto the EE command at engagement.

    Args:
      R: (3, 3) relative wrist rotation.
      t: (3,) relative wrist translation [m].
      scale: s_c.
      anchor_pos: (3,) EE position at engagement (default: the arm base origin, i.e. eq. 1 as is).
      anchor_quat: (4,) EE orientation at engagement (default: identity).

    Returns:
      (3,) EE position and (4,) EE quaternion (w, x, y, z) w.r.t. the arm base.
    """
    p0 = np.zeros(3) if anchor_pos is None else np.asarray(anchor_pos, dtype=np.float64)
    R0 = np.eye(3) if anchor_quat is None else quat_to_mat(anchor_quat)
    return p0 + scale * np.asarray(t), mat_to_quat(R @ R0)


def joystick_twist(displacement: np.ndarray, yaw_twist: float, cfg: TeleopConfig) -> np.ndarray:
    """Virtual joystick: left-wrist displacement from the pinch point -> (vx, vy, yaw rate).

    A radial deadzone on the horizontal displacement (|d| <= deadzone -> zero) with the output
    growing from zero at its edge, so leaving the deadzone does not jump; the same on the wrist's
    yaw twist. Clipped to `cfg.limits`.

    Args:
      displacement: (3,) wrist displacement [m] in the heading frame (z is ignored).
      yaw_twist: wrist yaw rotation [rad] since the pinch.
      cfg: teleop config.

    Returns:
      (3,) base twist.
    """
    d = np.asarray(displacement, dtype=np.float64)[:2]
    r = float(np.linalg.norm(d))
    lin = (
        np.zeros(2)
        if r <= cfg.deadzone
        else d * ((r - cfg.deadzone) / r) * np.asarray(cfg.lin_gain)
    )
    a = abs(yaw_twist)
    yaw = (
        0.0 if a <= cfg.yaw_deadzone else np.sign(yaw_twist) * (a - cfg.yaw_deadzone) * cfg.yaw_gain
    )
    return clip_twist(np.array([lin[0], lin[1], yaw]), cfg.limits)


def teleop_step(
    state: TeleopState, frame: OperatorFrame, cfg: TeleopConfig
) -> tuple[TeleopState, Command]:
    """Advance the mapping by one operator frame.

    Args:
      state: carry from the previous frame (`init_state(cfg)` at first).
      frame: the operator's tracking sample (z-up).
      cfg: teleop config.

    Returns:
      The new state and the command to issue.
    """
    dt = 0.0 if state.t is None else frame.t - state.t
    if dt < 0:
        raise ValueError(f"operator frames must be time-ordered: got t={frame.t} after t={state.t}")
    head_yaw = yaw_of_mat(frame.head[:3, :3]) if cfg.heading_frame else 0.0
    prev = state.command
    upd: dict = {"t": frame.t}

    # Clutch toggle on the rising edge of a right thumb-middle pinch.
    engaged, anchored = state.engaged, state.anchored
    clutch = state.clutch_pinched
    if frame.right_tracked:
        d_clutch = pinch_distance(frame.right_landmarks, THUMB_TIP, MIDDLE_TIP)
        clutch = hysteresis(
            state.clutch_pinched, d_clutch, cfg.clutch_on_below, cfg.clutch_off_above
        )
        if clutch and not state.clutch_pinched:
            engaged, anchored = not engaged, False
    upd["clutch_pinched"] = clutch
    active = engaged and frame.right_tracked
    if not active:
        anchored = False

    ee_pos, ee_quat = np.asarray(prev.ee_pos, np.float64), np.asarray(prev.ee_quat, np.float64)
    if active:
        if not anchored:
            # (Re-)engage: the current wrist pose maps to the current command, so nothing jumps.
            upd.update(
                wrist_ref=frame.right_wrist.copy(),
                heading_ref=head_yaw,
                anchor_pos=ee_pos.copy(),
                anchor_quat=ee_quat.copy(),
            )
            anchored = True
        ref = upd.get("wrist_ref", state.wrist_ref)
        R, t = relative_wrist_pose(
            ref, frame.right_wrist, upd.get("heading_ref", state.heading_ref)
        )
        ee_pos, ee_quat = ee_from_wrist(
            R,
            t,
            cfg.position_scale,
            upd.get("anchor_pos", state.anchor_pos),
            upd.get("anchor_quat", state.anchor_quat),
        )
    upd.update(engaged=engaged, anchored=anchored)

    gripper_closed = state.gripper_closed
    if active:
        gripper_closed = hysteresis(
            state.gripper_closed,
            pinch_distance(frame.right_landmarks),
            cfg.gripper_close_below,
            cfg.gripper_open_above,
        )
    upd["gripper_closed"] = gripper_closed

    # While the left hand is untracked the base gets zero twist, but the pinch and its origin are
    # kept, so a one-frame tracking blip does not move the joystick's centre.
    twist = np.zeros(3)
    joy_on = state.joystick_on
    if frame.left_tracked:
        joy_on = hysteresis(
            state.joystick_on,
            pinch_distance(frame.left_landmarks),
            cfg.joystick_on_below,
            cfg.joystick_off_above,
        )
        if joy_on and not state.joystick_on:
            upd.update(joystick_ref=frame.left_wrist.copy(), joystick_heading=head_yaw)
        if joy_on:
            jref = upd.get("joystick_ref", state.joystick_ref)
            jhead = upd.get("joystick_heading", state.joystick_heading)
            R, t = relative_wrist_pose(jref, frame.left_wrist, jhead)
            twist = joystick_twist(t, wrap_angle(yaw_of_mat(R)), cfg)
    upd["joystick_on"] = joy_on

    target = make_command(twist, ee_pos, ee_quat, float(gripper_closed))
    command = shape_command(prev, target, dt, cfg.limits, cfg.rate, cfg.workspace)
    upd["command"] = command
    return dataclasses.replace(state, **upd), command
