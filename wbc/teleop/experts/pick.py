"""Pick experts: tabletop (top-down from where the robot stands), ground (walk to a standoff,
grasp along the pointing line) and trash (a ground pick carried to the bin)."""

from __future__ import annotations

import numpy as np

from envs.scenes.base import body_pos, held
from wbc.teleop.experts.config import Phase
from wbc.teleop.experts.poses import finger_boxes, finger_drop, grasp_yaw, oblique, top_down
from wbc.teleop.experts.script import ScriptedExpert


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
        p = self.cfg.pause_before_close
        pause = [Phase("pause", None, gripper=0.0, tol=None, timeout=p, min_time=p)] if p else []
        return [
            *(walk if self._standoff is not None else []),
            Phase("above", pre, gripper=0.0, tol=0.02, timeout=4.0, pushed_tol=pushed),
            Phase("down", grasp, tol=0.012, timeout=3.0, min_time=0.3, ee_speed=self.final_speed,
                  pushed_tol=pushed),
            *pause,
            Phase("close", None, gripper=1.0, tol=None, timeout=0.6, min_time=0.6),
            Phase("lift", lift, tol=0.03, timeout=3.0, check=lambda m, d: held(m, d, name)),
        ]  # fmt: skip

    def script(self):
        return [*self.pick_phases(), Phase("hold", None, tol=None, timeout=1.0, min_time=1.0)]

    def _lift_target(self, m, d):
        o = self.variant.obj(self.variant.target)
        return np.array([o.pos[0], o.pos[1], o.pos[2] + self.lift])


class TabletopExpert(PickExpert):
    """Top-down grasp from where the robot stands."""


class GroundExpert(PickExpert):
    """Walk to a standoff, grasp along the pointing line with a slow last approach."""

    lift = 0.25
    standoff = 0.55
    final_speed = 0.08


class TrashExpert(GroundExpert):
    """A ground pick, lifted higher and carried to the bin, dropped, hand away."""

    lift = 0.3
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
