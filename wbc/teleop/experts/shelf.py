"""The shelf expert: front grasp, pull out, move to the other level, place."""

from __future__ import annotations

import numpy as np

from envs.scenes.base import body_pos, held
from wbc.teleop.experts.config import Phase
from wbc.teleop.experts.poses import FORWARD
from wbc.teleop.experts.script import ScriptedExpert


class ShelfExpert(ScriptedExpert):
    """Front grasp on the source level, pull out, move to the destination level, place, release.

    The operator goes in slowly (`in_speed`), lifts the object well clear of the board before
    pulling it out (`lift`), and carries it at `carry_speed`: at the expert's full rate the hand
    reached the object with centimetres of sideways error and knocked it deeper into the shelf,
    and a low lift let the board's front edge strip the object out of the jaws on the way out.
    """

    # No servo: the integral built while the hand lags on its way in (and while the trunk
    # sways) overshot the grasp point by centimetres and pushed the item deeper into the shelf;
    # the arm reaches shelf heights without it.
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
