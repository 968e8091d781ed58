"""Scripted experts: privileged-state operators, one per scene, that teleoperate through
`ScriptedSource` (the same shaping and rate limits as a person) and the WBC command.

An expert is a list of phases. Each phase sets a world-frame EE target (converted to the command
frame of `wbc.controller.command_frame`, the one the controllers map it back with), a gripper
state and a base twist, and ends when the EE is there (or a timeout passes). Per-episode
randomness (seeded): grasp offsets, approach heights, phase timing, and the source's smooth
operator noise. Recoveries: a grasp that comes up empty, a plate that did not click or a door that
did not open sends the expert back to the approach phase (a bounded number of times), as a person
would retry.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from envs import robot
from envs.math import axis_angle_to_mat, mat_to_quat, wrap_angle, yaw_of_mat
from envs.scenes.base import Scene, SceneVariant, body_pos, held, joint_qpos
from envs.scenes.button_press import TRAVEL
from wbc.command import Command
from wbc.controller import command_frame
from wbc.task import CommandConfig
from wbc.teleop.mapping import TeleopConfig
from wbc.teleop.shaping import RateLimits
from wbc.teleop.sources import OperatorNoise, ScriptedSource

TOP_DOWN = axis_angle_to_mat([0, 1, 0], np.pi / 2)  # gripper x axis pointing down
FORWARD = np.eye(3)


def top_down(yaw: float) -> np.ndarray:
    """(3, 3) gripper pointing down, jaws closing along world (-sin yaw, cos yaw)."""
    return axis_angle_to_mat([0, 0, 1], yaw) @ TOP_DOWN


@dataclasses.dataclass(frozen=True)
class Phase:
    """One step of a script.

    Attributes:
      name: for logs.
      target: (model, data) -> ((3,) EE world position, (3, 3) EE world rotation), or None to
        hold the current target (the last world target with `ExpertConfig.hold_world`, else the
        last command).
      gripper: 0 open / 1 closed (None keeps the previous).
      tol: position tolerance [m] that ends the phase (None: only the timeout ends it).
      timeout: [s].
      min_time: [s] the phase lasts at least this long (settling, closing the jaws).
      check: optional (model, data) -> bool; False at the end of this phase triggers a retry.
      base_tol: [m] the phase also waits until the trunk is this close to the expert's base goal
        (`ScriptedExpert.base_goal`; the joystick drives it there).
      ee_speed: [m/s] the operator's hand speed in this phase (None: `ExpertConfig.rate`), e.g.
        slow for the last centimetres to an object.
      pushed_tol: [m] the phase gives up (logged "pushed", then a retry like a failed check) when
        the expert's object (`ScriptedExpert.watched`) has moved this far horizontally since the
        phase began: the hand is pushing it, and a person backs off and re-aims instead of
        chasing it. None: never. With retries spent, the phase goes on.
    """

    name: str
    target: Callable[[Any, Any], tuple[np.ndarray, np.ndarray]] | None
    gripper: float | None = None
    tol: float | None = 0.015
    timeout: float = 3.0
    min_time: float = 0.0
    check: Callable[[Any, Any], bool] | None = None
    base_tol: float | None = None
    ee_speed: float | None = None
    pushed_tol: float | None = None


@dataclasses.dataclass(frozen=True)
class BaseHold:
    """Station keeping through the joystick: a person nudges it when the robot creeps.

    The expert anchors the base (trunk xy and heading) when it engages and commands a twist
    proportional to the drift from that anchor, in the trunk's yaw frame, beyond a deadzone. A
    whole-body policy moves its feet while it pitches or crouches for the arm; without this, the
    base walks over low targets and puts them outside the workspace the WBC was trained on.

    Attributes:
      enabled: on for controllers whose base moves (`expert_config_for` turns it on for the
        learned WBC); the decoupled baseline stands still and ignores twist.
      gain: [1/s] commanded speed per metre of drift.
      yaw_gain: [1/s] commanded yaw rate per radian of heading drift.
      deadzone: [m] drift the operator does not react to.
      yaw_deadzone: [rad].
      max_speed: [m/s] cap on the corrective speed.
      max_yaw_rate: [rad/s].
    """

    enabled: bool = False
    gain: float = 1.5
    yaw_gain: float = 1.5
    deadzone: float = 0.02
    yaw_deadzone: float = 0.03
    max_speed: float = 0.3
    max_yaw_rate: float = 0.5

    def twist(
        self, anchor_xy: np.ndarray, anchor_yaw: float, xy: np.ndarray, yaw: float
    ) -> np.ndarray:
        """(3,) corrective [vx, vy, yaw rate] in the trunk's yaw frame."""
        c, s = np.cos(yaw), np.sin(yaw)
        err = np.array([[c, s], [-s, c]]) @ (np.asarray(anchor_xy) - np.asarray(xy))
        dist = float(np.linalg.norm(err))
        speed = min(self.gain * max(dist - self.deadzone, 0.0), self.max_speed)
        v = err / dist * speed if dist > 0 else np.zeros(2)
        yaw_err = wrap_angle(anchor_yaw - yaw)
        w = np.sign(yaw_err) * min(
            self.yaw_gain * max(abs(yaw_err) - self.yaw_deadzone, 0.0), self.max_yaw_rate
        )
        return np.array([v[0], v[1], w])


@dataclasses.dataclass(frozen=True)
class ExpertConfig:
    """Scripted-operator knobs.

    Attributes:
      noise: operator noise of the scripted source.
      rate: rate limits (slower than a person's peak, like careful teleop).
      max_retries: recoveries per episode.
      offset_std: std [m] of the per-episode grasp/contact point offset.
      timing_jitter: relative jitter of phase min-times.
      command: command-frame definition; must match the controller's (`DecoupledController`'s
        `command_cfg`, or the WBC checkpoint's `task.command`).
      base_hold: joystick station keeping and base positioning (see `BaseHold`).
      servo_gain: [1/s] the operator's visual servoing: the commanded EE target moves by this
        times the EE error per second (integral action), so a controller's steady offset is
        corrected the way a person corrects what they see. 0 commands the target as is. An
        expert whose `servo` is False (the shelf's) never servos.
      servo_max: [m] bound on that correction.
      servo_contact_leak: [1/s] while the hand touches a fixed surface (a table, the floor, a
        shelf board: geoms welded to the world), the correction stops pushing it down: its
        downward part decays at this rate instead of integrating, as a person stops pressing
        when the gripper meets the table. Without it, the correction built against a policy's
        free-space height bias presses the hand into the table (90-270 N in a logged `wbc-v4`
        grasp) and shoves the trunk back while the jaws close. 0: off.
      pushed_tol: [m] a pick's approach (`above`, `down`) gives up and retries when the object
        has moved this far horizontally since the phase began (`Phase.pushed_tol`). None: the
        hand follows the object wherever it is pushed.
      hold_world: a phase without a target (closing the jaws, letting go) keeps the hand at the
        last world target, re-expressed in the command frame each step, as a person keeps a hand
        still on an object while the robot under it moves. False keeps the last command, fixed
        in the trunk's frame, so the hand goes wherever the trunk drifts.
    """

    noise: OperatorNoise = dataclasses.field(default_factory=OperatorNoise)
    rate: RateLimits = dataclasses.field(
        default_factory=lambda: RateLimits(ee_speed=0.35, ee_angular_speed=1.5)
    )
    max_retries: int = 2
    offset_std: float = 0.004
    timing_jitter: float = 0.2
    command: CommandConfig = dataclasses.field(default_factory=CommandConfig)
    base_hold: BaseHold = dataclasses.field(default_factory=BaseHold)
    servo_gain: float = 0.0
    servo_max: float = 0.08
    servo_contact_leak: float = 0.0
    pushed_tol: float | None = None
    hold_world: bool = False


def expert_config_for(controller: object) -> ExpertConfig:
    """Expert settings for `controller`: its command frame (`command_cfg`, e.g. a WBC
    checkpoint's `task.command`; the default frame for controllers that do not name one), and,
    for controllers whose base moves (`moves_base`, the learned WBC), joystick base control,
    visual servoing and world-fixed holds. The decoupled baseline stands still and integrates its
    own IK error.

    `hold_world` is on for the learned WBC because an operator keeps the hand on the object
    while the robot under it moves. With `wbc-v4` it changes the success rates by no more than
    the seed noise: tabletop, ground, trash and door 32 against 25 of 120 I.D. episodes, 24
    against 25 O.O.D. (docs/BENCHMARKS.md, "World-fixed holds"). `servo_contact_leak` is on
    for it too: the servo stops pressing the hand into the table (docs/BENCHMARKS.md,
    "contact-aware servoing"; the rates move within the seed noise)."""
    moves_base = bool(getattr(controller, "moves_base", False))
    return ExpertConfig(
        command=getattr(controller, "command_cfg", None) or CommandConfig(),
        base_hold=BaseHold(enabled=moves_base),
        servo_gain=1.0 if moves_base else 0.0,
        servo_contact_leak=5.0 if moves_base else 0.0,
        hold_world=moves_base,
    )


def base_pose(model, data) -> tuple[np.ndarray, float]:
    """Trunk (xy (2,), heading [rad]) in the world."""
    trunk = model.body(robot.TRUNK_BODY).id
    return data.xpos[trunk][:2].copy(), yaw_of_mat(data.xmat[trunk].reshape(3, 3))


def world_to_command(
    model: mujoco.MjModel, data: mujoco.MjData, pos: np.ndarray, rot: np.ndarray, cfg: CommandConfig
) -> tuple[np.ndarray, np.ndarray]:
    """World EE pose -> EE pose in the command frame (`wbc.controller.command_frame`).

    Args:
      pos: (3,) world EE position.
      rot: (3, 3) world EE rotation.
      cfg: the command-frame definition (`frame_forward`, `frame_height`).

    Returns:
      (position (3,), quaternion (4,)) in the command frame of the robot's trunk.
    """
    origin, frame_rot = command_frame(data, model.body(robot.TRUNK_BODY).id, cfg)
    return frame_rot.T @ (np.asarray(pos) - origin), mat_to_quat(frame_rot.T @ rot)


def hand_and_fixed_geoms(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(ngeom,) masks, a property of the model only: the hand's geoms (the arm's last link and
    everything under it) and the geoms welded to the world (floor, tables, walls, shelf boards;
    not objects or doors)."""
    hand_root = robot.RobotIndex.from_model(model).link06_body
    under = np.zeros(model.nbody, bool)
    for b in range(model.nbody):  # parents come before children in a compiled model
        under[b] = b == hand_root or (b > 0 and under[model.body_parentid[b]])
    return under[model.geom_bodyid], model.body_weldid[model.geom_bodyid] == 0


def hand_on_fixed_surface(data: mujoco.MjData, masks: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether the hand touches a geom welded to the world (`masks`: `hand_and_fixed_geoms`)."""
    hand, fixed = masks
    g1, g2 = data.contact.geom1[: data.ncon], data.contact.geom2[: data.ncon]
    return bool(np.any((hand[g1] & fixed[g2]) | (hand[g2] & fixed[g1])))


def ee_pose(model, data) -> tuple[np.ndarray, np.ndarray]:
    i = model.site(robot.EE_SITE).id
    return data.site_xpos[i].copy(), data.site_xmat[i].reshape(3, 3).copy()


class ScriptedExpert:
    """Runs a phase script for one scene variant; `command(t, model, data)` each control step.

    `events` logs how each phase ended, and `phase` is the one running (or "done"), so a failed
    episode tells where it failed: a phase that timed out (the controller did not get the hand
    there), a check that failed (the object not in the jaws), an attempt given up because the hand
    pushed the object away (`Phase.pushed_tol`), or a phase cut by the time limit."""

    watched: str | None = None  # body whose displacement `Phase.pushed_tol` watches
    # Whether this operator servos the hand onto its targets (`ExpertConfig.servo_gain`). The
    # servo corrects an offset the controller leaves, and through the learned WBC it also moves
    # the command the legs answer to, so the trunk crouches for a floor target the arm alone
    # cannot reach (without it the ground and trash grasps at `--arm-residual-gain 0` succeed in
    # 14 and 11 fewer of 60 episodes: docs/BENCHMARKS.md, "The shelf through the WBC").
    servo: bool = True

    def __init__(
        self, scene: Scene, variant: SceneVariant, cfg: ExpertConfig | None = None, seed: int = 0
    ):
        self.scene, self.variant = scene, variant
        self.cfg = cfg if cfg is not None else ExpertConfig()
        self.rng = np.random.default_rng(seed)
        self.source = ScriptedSource(TeleopConfig(rate=self.cfg.rate), self.cfg.noise, seed=seed)
        self.offset = self.rng.normal(0.0, self.cfg.offset_std, 3)
        self.phases = self.script()
        self.retries = 0
        # (time [s], phase, "reached" | "timeout" | "check_failed" | "pushed"): where an
        # attempt went wrong (experiments/expert_success.py sums them per task).
        self.events: list[tuple[float, str, str]] = []
        self._i, self._t0, self._min = 0, 0.0, 0.0
        self._started = False

    def script(self) -> list[Phase]:
        raise NotImplementedError

    def restart_index(self) -> int:
        """Phase to go back to on a failed check."""
        return 0

    def base_goal(self, xy: np.ndarray, yaw: float) -> tuple[np.ndarray, float]:
        """Where the joystick holds the base, given the pose at engagement (default: there)."""
        return xy, yaw

    @property
    def phase(self) -> str:
        return self.phases[self._i].name if self._i < len(self.phases) else "done"

    @property
    def finished(self) -> bool:
        return self._i >= len(self.phases)

    def reset(self, model, data) -> Command:
        cmd = self.source.reset()
        # Start from where the arm is, so the first command does not jump.
        p, R = ee_pose(model, data)
        pos, quat = world_to_command(model, data, p, R, self.cfg.command)
        self.source._command = dataclasses.replace(
            cmd, ee_pos=pos.astype(np.float32), ee_quat=quat.astype(np.float32)
        )
        self.source.set_target(ee_pos=pos, ee_quat=quat, gripper=0.0)
        self._anchor = self.base_goal(*base_pose(model, data))
        self._servo, self._t_last = np.zeros(3), 0.0
        self._held: tuple[np.ndarray, np.ndarray] | None = None  # last world target
        self._surfaces = hand_and_fixed_geoms(model)  # once per model, not per control step
        self._i, self._t0 = 0, 0.0
        self.events = []
        self._enter(0.0)
        return self.source._command

    def _enter(self, t: float) -> None:
        self._t0 = t
        self._watched_xy: np.ndarray | None = None  # where `watched` was as the phase began
        if self._i < len(self.phases):
            ph = self.phases[self._i]
            rate = self.cfg.rate
            if ph.ee_speed is not None:
                rate = dataclasses.replace(rate, ee_speed=min(ph.ee_speed, rate.ee_speed))
            self.source.cfg = dataclasses.replace(self.source.cfg, rate=rate)
            self._min = ph.min_time * (1 + self.rng.uniform(-1, 1) * self.cfg.timing_jitter)

    def command(self, t: float, model, data) -> Command:
        dt, self._t_last = max(t - self._t_last, 0.0), t
        if self.cfg.base_hold.enabled:
            xy, yaw = base_pose(model, data)
            self.source.set_target(base_twist=self.cfg.base_hold.twist(*self._anchor, xy, yaw))
        if not self.finished:
            ph = self.phases[self._i]
            ee = ee_pose(model, data)[0]
            target = ph.target(model, data) if ph.target is not None else None
            if target is not None:
                self._held = target
            elif self.cfg.hold_world:
                target = self._held
            if target is not None:
                pos, rot = target
                if self.servo and self.cfg.servo_gain > 0:
                    err = np.asarray(pos) - ee
                    servo = self._servo + self.cfg.servo_gain * dt * err
                    leak = self.cfg.servo_contact_leak
                    if (
                        leak > 0
                        and self._servo[2] < 0
                        and hand_on_fixed_surface(data, self._surfaces)
                    ):
                        servo[2] = self._servo[2] * np.exp(-leak * dt)  # ease off, not deeper
                    n = float(np.linalg.norm(servo))
                    self._servo = servo * min(1.0, self.cfg.servo_max / n) if n > 0 else servo
                cpos, cquat = world_to_command(
                    model, data, np.asarray(pos) + self._servo, rot, self.cfg.command
                )
                self.source.set_target(ee_pos=cpos, ee_quat=cquat)
            if ph.gripper is not None:
                self.source.set_target(gripper=ph.gripper)
            elapsed = t - self._t0
            reached = True
            if ph.tol is not None and ph.target is not None:
                reached = np.linalg.norm(ee - target[0]) < ph.tol
            if ph.base_tol is not None:
                xy, _ = base_pose(model, data)
                reached = reached and float(np.linalg.norm(xy - self._anchor[0])) < ph.base_tol
            if self._pushed(ph, model, data) and self._retry(t):  # with retries spent, go on
                self.events.append((t, ph.name, "pushed"))
            elif elapsed >= self._min and (reached or elapsed > ph.timeout):
                self.events.append((t, ph.name, "reached" if reached else "timeout"))
                failed = ph.check is not None and not ph.check(model, data)
                if failed:
                    self.events.append((t, ph.name, "check_failed"))
                if not (failed and self._retry(t)):
                    self._i += 1
                    self._enter(t)
        return self.source.command(t)

    def _pushed(self, ph: Phase, model, data) -> bool:
        """Whether `watched` moved more than `ph.pushed_tol` since the phase began."""
        if ph.pushed_tol is None or self.watched is None:
            return False
        xy = body_pos(model, data, self.watched)[:2]
        if self._watched_xy is None:
            self._watched_xy = xy
        return float(np.linalg.norm(xy - self._watched_xy)) > ph.pushed_tol

    def _retry(self, t: float) -> bool:
        """Back to `restart_index` if retries are left; False when they are spent."""
        if self.retries >= self.cfg.max_retries:
            return False
        self.retries += 1
        self._i = self.restart_index()
        self._enter(t)
        return True


# ------------------------------------------------------------------------------------------------
# Per-scene experts
# ------------------------------------------------------------------------------------------------


def grasp_yaw(obj) -> float:
    """Gripper yaw that closes the jaws across the object's narrow horizontal side."""
    yaw = obj.yaw
    if obj.shape == "box" and obj.size[0] < obj.size[1]:
        yaw -= np.pi / 2
    return wrap_angle(2 * yaw) / 2  # the parallel gripper is symmetric under a half turn


def oblique(heading: float, pitch: float) -> np.ndarray:
    """(3, 3) gripper approach axis along `heading` tilted `pitch` [rad] below the horizontal
    (pi/2 is `top_down(heading)`), jaws closing horizontally."""
    return axis_angle_to_mat([0, 0, 1], heading) @ axis_angle_to_mat([0, 1, 0], pitch)


def finger_boxes(
    model: mujoco.MjModel, data: mujoco.MjData
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The colliding finger boxes in the EE site's frame: (centre (3,), rotation (3, 3), half
    sizes (3,)) each, at the current finger opening."""
    site = model.site(robot.EE_SITE).id
    p, R = data.site_xpos[site], data.site_xmat[site].reshape(3, 3)
    boxes = []
    for joint in robot.FINGER_JOINTS:
        b = model.jnt_bodyid[model.joint(joint).id]  # the body each finger joint moves
        body = model.body(b).name
        for g in range(model.ngeom):
            if model.geom_bodyid[g] != b or model.geom_contype[g] == 0:
                continue
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
                raise ValueError(
                    f"finger geom {g} of {body!r} is not a box; finger_drop assumes boxes"
                )
            Rg = data.geom_xmat[g].reshape(3, 3)
            boxes.append((R.T @ (data.geom_xpos[g] - p), R.T @ Rg, model.geom_size[g].copy()))
    if not boxes:
        raise ValueError(f"no colliding finger geoms on the bodies of {robot.FINGER_JOINTS}")
    return boxes


def finger_drop(boxes, rot: np.ndarray) -> float:
    """How far [m] the fingers reach below the EE site when the EE has world rotation `rot`."""
    lowest = min(float((rot @ c)[2] - np.abs((rot @ q)[2]) @ h) for c, q, h in boxes)
    return -lowest


class PickExpert(ScriptedExpert):
    """Pick: above (or behind, along the approach axis), in, close, lift.

    `standoff` None is a top-down grasp from where the robot stands (tabletop). With a standoff,
    the expert first walks the base (joystick) to face the object with the arm base that far from
    it horizontally, then grasps along the line from the arm base, tilted down: the pointing pose
    the WBC was trained on, as a teleoperator of the whole-body robot grasps from the floor. A
    top-down grasp at the floor close to the feet folds the Z1's wrist to its limits instead.
    """

    lift = 0.18
    approach = 0.12
    standoff: float | None = None
    final_speed: float | None = None  # [m/s] of the last approach (None: the expert's rate)
    # [m] the finger tips stay this far above the surface the object rests on. The tips reach
    # 3 cm past the EE site: aiming the site at a small object's centre pressed them into the
    # table or floor, and a whole-body controller then moved its base against that contact.
    surface_clearance = 0.008

    @property
    def _standoff(self) -> float | None:
        return self.standoff if self.cfg.base_hold.enabled else None

    def base_goal(self, xy: np.ndarray, yaw: float) -> tuple[np.ndarray, float]:
        if self._standoff is None:
            return xy, yaw
        o = self.variant.obj(self.variant.target)
        arm_base = np.asarray(xy) + self.cfg.command.frame_forward * np.array(
            [np.cos(yaw), np.sin(yaw)]
        )
        to_obj = np.asarray(o.pos[:2]) - arm_base
        heading = float(np.arctan2(to_obj[1], to_obj[0]))
        u = np.array([np.cos(heading), np.sin(heading)])
        goal = np.asarray(o.pos[:2]) - (self._standoff + self.cfg.command.frame_forward) * u
        return goal, heading

    def _grasp_rot(self, o, dz: float) -> np.ndarray:
        if self._standoff is None:
            return top_down(grasp_yaw(o) + self._yaw_noise)
        _, heading = self._anchor
        pitch = float(np.arctan2(self.cfg.command.frame_height - (o.pos[2] + dz), self._standoff))
        return oblique(heading + self._yaw_noise, pitch)

    def pick_phases(self) -> list[Phase]:
        v = self.variant
        o = v.obj(v.target)
        name = o.name
        self._yaw_noise = self.rng.normal(0, 0.05)
        approach = self.approach * self.rng.uniform(0.9, 1.2)
        # Grasp a bit below the top for tall objects, at the centre for flat ones, but high
        # enough that the finger tips clear the support (`surface_clearance`).
        centre_dz = max(o.half_height - 0.02, 0.0) * 0.5
        support_z = o.pos[2] - o.half_height
        self._dz: float | None = None

        def grasp_dz(m, d) -> float:
            if self._dz is None:
                boxes = finger_boxes(m, d)
                dz = centre_dz
                for _ in range(2):  # the tilt of an oblique grasp depends on the height
                    lowest = o.pos[2] + dz - finger_drop(boxes, self._grasp_rot(o, dz))
                    dz += max(support_z + self.surface_clearance - lowest, 0.0)
                self._dz = dz
            return self._dz

        def obj_pos(m, d):
            return body_pos(m, d, name) + self.offset * np.array([1, 1, 0])

        def pre(m, d):  # back along the approach axis (straight above for top-down)
            dz = grasp_dz(m, d)
            R = self._grasp_rot(o, dz)
            return obj_pos(m, d) + [0, 0, dz] - R[:, 0] * approach, R

        def grasp(m, d):
            dz = grasp_dz(m, d)
            return obj_pos(m, d) + [0, 0, dz], self._grasp_rot(o, dz)

        def lift(m, d):
            return self._lift_target(m, d), self.grasp_rot(m, d)

        # (model, data) -> the grasp's hand rotation, for the phases after the pick (carrying).
        self.grasp_rot = lambda m, d: self._grasp_rot(o, grasp_dz(m, d))

        self.watched, pushed = name, self.cfg.pushed_tol
        walk = [Phase("walk", None, gripper=0.0, tol=None, timeout=4.0, base_tol=0.06)]
        return [
            *(walk if self._standoff is not None else []),
            Phase("above", pre, gripper=0.0, tol=0.02, timeout=4.0, pushed_tol=pushed),
            Phase("down", grasp, tol=0.012, timeout=3.0, min_time=0.3, ee_speed=self.final_speed,
                  pushed_tol=pushed),
            Phase("close", None, gripper=1.0, tol=None, timeout=0.6, min_time=0.6),
            Phase("lift", lift, tol=0.03, timeout=3.0, check=lambda m, d: held(m, d, name)),
        ]  # fmt: skip

    def _lift_target(self, m, d):
        o = self.variant.obj(self.variant.target)
        return np.array([o.pos[0], o.pos[1], o.pos[2] + self.lift])

    def restart_index(self) -> int:
        return 0


class TabletopExpert(PickExpert):
    def script(self):
        return [*self.pick_phases(), Phase("hold", None, tol=None, timeout=1.0, min_time=1.0)]


class GroundExpert(PickExpert):
    lift = 0.25
    standoff = 0.55
    final_speed = 0.08

    def script(self):
        return [*self.pick_phases(), Phase("hold", None, tol=None, timeout=1.0, min_time=1.0)]


class TrashExpert(PickExpert):
    lift = 0.3
    standoff = 0.55
    final_speed = 0.08

    carry_top_down = False  # turn the hand top-down on the way to the bin (else keep the grasp's)

    def script(self):
        v = self.variant
        above_bin = np.array([v.bin_xy[0], v.bin_xy[1], v.bin_height + 0.12])
        phases = self.pick_phases()

        def rot(m, d):
            return top_down(0.0) if self.carry_top_down else self.grasp_rot(m, d)

        return [
            *phases,
            Phase("to_bin", lambda m, d: (above_bin, rot(m, d)), tol=0.03, timeout=5.0),
            Phase("drop", None, gripper=0.0, tol=None, timeout=0.8, min_time=0.8),
            Phase(
                "away", lambda m, d: (above_bin + [-0.1, 0, 0.1], rot(m, d)), tol=0.04, timeout=2.0
            ),
        ]


class ButtonExpert(ScriptedExpert):
    """Closed fist in front of the plate, push through it, hold, back off."""

    def script(self):
        v = self.variant
        y, z = v.button_yz
        tip = 0.03  # finger tips lie this far ahead of the EE site
        off = self.offset * np.array([0, 2, 2])
        R = FORWARD
        pre = np.array([v.face_x - tip - 0.08, y, z]) + off
        press = np.array([v.face_x - tip + TRAVEL + 0.012, y, z]) + off
        return [
            Phase("close", None, gripper=1.0, tol=None, timeout=0.4, min_time=0.4),
            Phase("front", lambda m, d: (pre, R), tol=0.02, timeout=4.0),
            Phase("press", lambda m, d: (press, R), tol=0.01, timeout=2.0, min_time=0.8,
                  check=lambda m, d: self.scene.success(m, d, v)),
            Phase("back", lambda m, d: (pre, R), tol=0.03, timeout=2.0),
        ]  # fmt: skip

    def restart_index(self) -> int:
        return 1


class DoorExpert(ScriptedExpert):
    """Grasp the pull bar, push it along the door's arc, let go, back off."""

    def script(self):
        v = self.variant
        s = v.hinge_side
        r = v.width - v.handle_inset  # handle's distance from the hinge axis
        bar_offset = 0.05  # the bar stands off the panel towards the robot

        def handle(angle: float) -> np.ndarray:
            # Door frame rotates about +z*s at (door_x, hinge_y); handle at (-bar, -s*r) in it.
            c, sn = np.cos(s * angle), np.sin(s * angle)
            local = np.array([-bar_offset, -s * r])
            return np.array(
                [
                    v.door_x + c * local[0] - sn * local[1],
                    v.hinge_y + sn * local[0] + c * local[1],
                    v.handle_z,
                ]
            )

        def rot(angle):
            return axis_angle_to_mat([0, 0, 1], s * angle)

        def push(m, d):
            a = joint_qpos(m, d, "door_hinge") + 0.12
            return handle(a) + self.offset * [0, 1, 1], rot(a)

        pre = handle(0.0) + np.array([-0.08, 0, 0])
        return [
            Phase("front", lambda m, d: (pre, FORWARD), gripper=0.0, tol=0.02, timeout=4.0),
            Phase("reach", lambda m, d: (handle(0.0) + self.offset * [0, 1, 1], FORWARD), tol=0.012, timeout=2.0),
            Phase("grip", None, gripper=1.0, tol=None, timeout=0.5, min_time=0.5),
            Phase("push", push, tol=None, timeout=4.0, min_time=2.5,
                  check=lambda m, d: self.scene.success(m, d, v)),
            Phase("release", None, gripper=0.0, tol=None, timeout=0.5, min_time=0.5),
            Phase("back", lambda m, d: (pre, FORWARD), tol=0.03, timeout=2.0),
        ]  # fmt: skip

    def restart_index(self) -> int:
        return 0


class ShelfExpert(ScriptedExpert):
    """Front grasp on the source level, pull out, move to the destination level, place, release.

    The operator goes in slowly (`in_speed`), lifts the object well clear of the board before
    pulling it out (`lift`), and carries it at `carry_speed`. Through `wbc-v4` (its IK arm alone)
    at the expert's full rate the hand reached the object with centimetres of sideways error and
    knocked it deeper into the shelf, and a 3 cm lift let the board's front edge strip the object
    out of the jaws on the way out (docs/BENCHMARKS.md, "The shelf through the WBC").
    """

    # No servo: the integral built while the hand lags on its way in (and while the trunk
    # sways) overshot the grasp point by centimetres and pushed the item deeper into the shelf;
    # the arm reaches shelf heights without it (docs/BENCHMARKS.md, "The shelf through the WBC").
    servo = False
    in_speed = 0.08  # [m/s] the hand into the shelf, to the object
    lift = 0.06  # [m] above the grasp point before pulling out
    carry_speed = 0.15  # [m/s] out of the shelf, to the other level, onto it

    def script(self):
        v = self.variant
        o = v.obj(v.target)
        name = o.name
        R = FORWARD
        out_x = v.front_x - 0.1
        dst_z = v.levels[v.dest] + o.half_height + 0.02
        dst_y = o.pos[1] + self.rng.uniform(-0.03, 0.03)
        place_x = v.front_x + 0.09

        # The palm sits 4 cm behind the EE site: stop where it meets the object's front face,
        # rather than at its centre (deep books would be pushed into the shelf).
        x_extent = (
            o.size[0]
            if o.shape == "box"
            else o.size[0] + (o.size[1] if o.shape == "capsule" else 0.0)
        )

        def grasp_at(obj_pos) -> np.ndarray:
            return (
                np.asarray(obj_pos)
                + [-max(x_extent - 0.035, 0.0), 0.0, 0.0]
                + self.offset * [0, 1, 0.5]
            )

        self._grasp = grasp_at(o.pos)

        def front(m, d):
            # Out in front, the operator aims at where the object is now (a retry after a push
            # or a fall re-aims); the grasp point is then held while the hand goes in.
            self._grasp = grasp_at(body_pos(m, d, name))
            return np.array([out_x, self._grasp[1], self._grasp[2]]), R

        lift, carry = np.array([0.0, 0.0, self.lift]), self.carry_speed
        return [
            Phase("front", front, gripper=0.0, tol=0.02, timeout=4.0),
            Phase("in", lambda m, d: (self._grasp, R), tol=0.012, timeout=5.0, ee_speed=self.in_speed),
            Phase("close", None, gripper=1.0, tol=None, timeout=0.6, min_time=0.6),
            Phase("lift", lambda m, d: (self._grasp + lift, R), tol=0.015,
                  timeout=1.5, check=lambda m, d: held(m, d, name)),
            Phase("out", lambda m, d: (np.array([out_x, *self._grasp[1:]]) + lift, R), tol=0.02, timeout=5.0,
                  ee_speed=carry),
            Phase("level", lambda m, d: (np.array([out_x, dst_y, dst_z + 0.01]), R), tol=0.02, timeout=6.0,
                  ee_speed=carry),
            Phase("place", lambda m, d: (np.array([place_x - max(x_extent - 0.035, 0.0), dst_y, dst_z]), R),
                  tol=0.015, timeout=5.0, ee_speed=carry),
            Phase("release", None, gripper=0.0, tol=None, timeout=0.6, min_time=0.6),
            Phase("back", lambda m, d: (np.array([out_x - 0.05, dst_y, dst_z + 0.02]), R), tol=0.03, timeout=2.5),
        ]  # fmt: skip


EXPERTS: dict[str, type[ScriptedExpert]] = {
    "tabletop_grasp": TabletopExpert,
    "ground_grasp": GroundExpert,
    "trash_pickup": TrashExpert,
    "button_press": ButtonExpert,
    "door_open": DoorExpert,
    "shelf_rearrange": ShelfExpert,
}


def make_expert(
    scene: Scene, variant: SceneVariant, cfg: ExpertConfig | None = None, seed: int = 0
) -> ScriptedExpert:
    """The scripted expert of `scene.name`."""
    if scene.name not in EXPERTS:
        raise ValueError(f"no scripted expert for scene {scene.name!r}; have {sorted(EXPERTS)}")
    return EXPERTS[scene.name](scene, variant, cfg, seed)
