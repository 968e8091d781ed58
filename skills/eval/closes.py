"""Where a learned or scripted pick closes the gripper, relative to its target: the hand's
offset from the target at the first close, the nearest distractor, the target's forward and
lateral offset in the trunk's frame, and the hand's nearest approach around the close (a late,
early or missed close), fed every command a policy or an expert sends (`CloseRecorder`)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from envs import robot
from envs.math import yaw_of_mat
from envs.scenes.base import SceneVariant
from wbc.command import GRIPPER_CLOSED


def target_body(model: mujoco.MjModel, variant: SceneVariant) -> int | None:
    """The body id of the variant's target where it is one of its movable objects (a pick's);
    None for a fixture (a door, a button plate), whose body origin is no grasp point."""
    name = getattr(variant, "target", None)
    if not isinstance(name, str) or name not in {o.name for o in variant.objects}:
        return None
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    return None if body < 0 else int(body)


def hand_offset(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> tuple[float, float]:
    """(horizontal, vertical) offset [m] of the EE site from a body's position."""
    d = data.site_xpos[model.site(robot.EE_SITE).id] - data.xpos[body]
    return float(np.linalg.norm(d[:2])), float(d[2])


def hand_distance(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> float:
    """3-D distance [m] of the EE site from a body's position."""
    return math.hypot(*hand_offset(model, data, body))


def target_ahead(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> tuple[float, float]:
    """(forward, lateral) [m] of a body's position from the EE site, in the trunk's yaw frame."""
    d = data.xpos[body] - data.site_xpos[model.site(robot.EE_SITE).id]
    yaw = float(yaw_of_mat(data.xmat[model.body(robot.TRUNK_BODY).id].reshape(3, 3)))
    c, s = math.cos(yaw), math.sin(yaw)
    return float(c * d[0] + s * d[1]), float(-s * d[0] + c * d[1])


def other_bodies(model: mujoco.MjModel, variant: SceneVariant) -> list[int]:
    """Body ids of the variant's movable objects other than its target."""
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, o.name) for o in variant.objects]
    return [int(b) for o, b in zip(variant.objects, ids, strict=True)
            if b >= 0 and o.name != variant.target]  # fmt: skip


# [m] a hand this close (3-D, EE site to the target body's origin) has the object between the
# open jaws; the demonstrators close within 1.2 cm horizontally.
REACH_M = 0.025
# [s] after the first close, how long the hand's approach is still watched: the jaws take about
# half a second to shut, so a hand that arrives in that time may still catch the object.
AFTER_CLOSE_S = 1.0
CLOSE_TIMINGS = ("on_time", "late", "early", "missed")  # `close_timing`'s answers


class CloseRecorder:
    """Where the hand was when the gripper was first commanded closed (>= `GRIPPER_CLOSED` after an open
    command), for a pick's target: fed every command a policy or an expert sends, so a learned
    skill's grasps and the demonstrator's compare.

    Besides, the hand's nearest approach to the target with the jaws still open (before the
    first close) and in the `AFTER_CLOSE_S` after it, which tells a late close (the hand had
    been within `REACH_M` and moved on), an early one (it got there only after the close) and a
    miss (never there) apart: `close_timing`.

    Attributes:
      offset: (horizontal, vertical) [m] of the EE site from the target then (None: not yet, or
        the variant's target is no movable object).
      other: the EE site's horizontal distance [m] to the nearest other movable object then
        (None: no such object).
      ahead: (forward, lateral) [m] of the target from the EE site then (`target_ahead`).
      nearest_before: (distance [m], seconds before the close) of the hand's nearest approach
        (3-D) while open; None until the first close.
      nearest_after: (distance [m], seconds after the close) of the nearest approach in the
        `AFTER_CLOSE_S` after it (the close's own command excluded; None: none fed yet).
    """

    def __init__(self, model: mujoco.MjModel, variant: SceneVariant):
        self.target = target_body(model, variant)
        self.others = other_bodies(model, variant) if self.target is not None else []
        self.offset: tuple[float, float] | None = None
        self.other: float | None = None
        self.ahead: tuple[float, float] | None = None
        self.nearest_before: tuple[float, float] | None = None
        self.nearest_after: tuple[float, float] | None = None
        self._was_open = True
        self._open_best: tuple[float, float] = (math.inf, 0.0)  # (distance, t)
        self._t_close: float | None = None

    def update(
        self, gripper: float, model: mujoco.MjModel, data: mujoco.MjData, t: float = 0.0
    ) -> None:
        """Feed one command's gripper value, with the state it is sent from, at time `t` [s]."""
        closing = float(gripper) >= GRIPPER_CLOSED
        if self.target is None:
            self._was_open = not closing
            return
        dist = hand_distance(model, data, self.target)
        if self._t_close is None:
            if not closing and dist < self._open_best[0]:
                self._open_best = (dist, t)
            if closing and self._was_open:
                self._t_close = t
                self.offset = hand_offset(model, data, self.target)
                self.ahead = target_ahead(model, data, self.target)
                if self.others:
                    self.other = min(hand_offset(model, data, b)[0] for b in self.others)
                if math.isfinite(self._open_best[0]):
                    self.nearest_before = (self._open_best[0], t - self._open_best[1])
        elif t - self._t_close <= AFTER_CLOSE_S and (
            self.nearest_after is None or dist < self.nearest_after[0]
        ):
            self.nearest_after = (dist, t - self._t_close)
        self._was_open = not closing


def close_timing(
    offset: tuple[float, float] | None,
    nearest_before: tuple[float, float] | None,
    nearest_after: tuple[float, float] | None,
    reach: float = REACH_M,
) -> str | None:
    """How a close relates to the hand's approach: "on_time" (the hand within `reach` as the
    close began: `offset`, the recorder's (horizontal, vertical) then), "late" (it had been
    within reach before, with the jaws open, and moved on), "early" (it came within reach only in
    the second after the close), "missed" (never within reach around the close); None where no
    close was recorded."""
    if offset is None:
        return None
    if math.hypot(*offset) < reach:
        return "on_time"
    if nearest_before is not None and nearest_before[0] < reach:
        return "late"
    if nearest_after is not None and nearest_after[0] < reach:
        return "early"
    return "missed"
