"""Door opening: push a hinged door open by its handle.

The panel hangs on a vertical hinge (`door_hinge`, positive = opening away from the robot), hinge
friction and (O.O.D.) a weak closing spring that the friction holds; the door counts as open past `OPEN_ANGLE`.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from envs.scenes.base import (
    Scene,
    SceneVariant,
    add_box,
    joint_qpos,
    sample_appearance,
    set_joint_qpos,
)
from envs.scenes.button_press import REST_CLEARANCE, REST_FRONT_X

OPEN_ANGLE = 0.3  # [rad]
DOOR_HEIGHT = 1.6
THICK = 0.02  # panel half thickness
HANDLE_OFFSET = 0.05  # [m] pull bar centre in front of the panel plane
HANDLE_HALF = 0.012  # [m] pull bar half section
# Closed-panel plane x ranges [m]. The settling robot's finger tips reach REST_FRONT_X (the
# button's constant: same robot, same settle) and touch the pull bar at I.D. heights, so a nearer
# door is pushed before the skill acts (0.38 rad at 0.725, 0.065 at 0.81; open is 0.3): the bar's
# face keeps REST_CLEARANCE from the tips. O.O.D. doors also stand further than any shown.
_NEAREST_DOOR_X = REST_FRONT_X + REST_CLEARANCE + HANDLE_OFFSET + HANDLE_HALF
_DOOR_X_ID = (_NEAREST_DOOR_X, _NEAREST_DOOR_X + 0.04)
_DOOR_X_OOD = (_NEAREST_DOOR_X, _NEAREST_DOOR_X + 0.09)


@dataclasses.dataclass(frozen=True, kw_only=True)
class DoorVariant(SceneVariant):
    """Adds the door: closed-panel plane x, hinge side (+1 left, -1 right), hinge y, width,
    handle height and offset from the free edge, colours, closer stiffness and damping."""

    door_x: float
    hinge_side: int
    hinge_y: float
    width: float
    handle_z: float
    handle_inset: float
    panel_rgba: tuple[float, float, float, float]
    frame_rgba: tuple[float, float, float, float]
    handle_rgba: tuple[float, float, float, float]
    stiffness: float
    damping: float

    @property
    def handle_face_x(self) -> float:
        """x of the pull bar's face, the door's part nearest the robot."""
        return self.door_x - HANDLE_OFFSET - HANDLE_HALF

    @property
    def free_edge_y(self) -> float:
        return self.hinge_y - self.hinge_side * self.width

    @property
    def handle_y(self) -> float:
        return self.free_edge_y + self.hinge_side * self.handle_inset


class DoorOpen(Scene):
    name = "door_open"
    skill = "open_door"
    episode_seconds = 12.0

    def _sample(self, rng: np.random.Generator, seed: int, split: str) -> DoorVariant:
        ood = split == "ood"
        side = int(rng.choice([-1, 1])) if ood else 1
        width = float(rng.uniform(0.5, 0.75) if ood else rng.uniform(0.55, 0.62))
        handle_y = float(rng.uniform(-0.12, 0.12) if ood else rng.uniform(-0.05, 0.05))
        inset = float(rng.uniform(0.06, 0.12))
        hinge_y = handle_y + side * (width - inset)
        panel = (*[float(c) for c in (rng.uniform(0.2, 0.9, 3) if ood else (0.6, 0.45, 0.3))], 1.0)
        return DoorVariant(
            split=split,
            seed=seed,
            appearance=sample_appearance(rng, split),
            objects=(),
            target="door",
            task_text="open the door",
            door_x=float(rng.uniform(*(_DOOR_X_OOD if ood else _DOOR_X_ID))),
            hinge_side=side,
            hinge_y=hinge_y,
            width=width,
            handle_z=float(rng.uniform(0.74, 1.0) if ood else rng.uniform(0.8, 0.88)),
            handle_inset=inset,
            panel_rgba=panel,
            frame_rgba=(0.9, 0.9, 0.88, 1.0) if not ood else (0.3, 0.3, 0.35, 1.0),
            handle_rgba=(0.75, 0.75, 0.78, 1.0) if not ood else (0.1, 0.1, 0.1, 1.0),
            stiffness=float(rng.uniform(0.0, 0.5) if ood else 0.0),
            damping=float(rng.uniform(0.5, 3.0) if ood else 1.0),
        )

    def _add_fixtures(self, spec: mujoco.MjSpec, v: DoorVariant) -> None:
        s, x = v.hinge_side, v.door_x
        wb = spec.worldbody
        # Frame: posts beyond the hinge and the free edge, a lintel, and a wall either side.
        for name, y in (
            ("frame_hinge", v.hinge_y + s * 0.04),
            ("frame_free", v.free_edge_y - s * 0.04),
        ):
            add_box(wb, name, (0.05, 0.03, DOOR_HEIGHT / 2 + 0.05), (x + 0.03, y, DOOR_HEIGHT / 2 + 0.05),
                    v.frame_rgba)  # fmt: skip
        mid = (v.hinge_y + v.free_edge_y) / 2
        add_box(wb, "frame_top", (0.05, v.width / 2 + 0.07, 0.05), (x + 0.03, mid, DOOR_HEIGHT + 0.1),
                v.frame_rgba)  # fmt: skip
        for name, y in (
            ("wall_hinge", v.hinge_y + s * 0.57),
            ("wall_free", v.free_edge_y - s * 0.57),
        ):
            add_box(wb, name, (0.03, 0.5, 1.0), (x + 0.05, y, 1.0), v.frame_rgba, collide=False)
        door = wb.add_body(name="door", pos=[x, v.hinge_y, 0.0])
        door.add_joint(
            name="door_hinge",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 0, float(s)],
            range=[0, 1.6],
            stiffness=v.stiffness,
            springref=0.0,
            damping=v.damping,
            frictionloss=0.2,
        )
        panel = add_box(door, "door_panel", (THICK, v.width / 2 - 0.005, DOOR_HEIGHT / 2 - 0.01),
                        (THICK, -s * v.width / 2, DOOR_HEIGHT / 2 + 0.01), v.panel_rgba)  # fmt: skip
        panel.mass = 8.0
        hy = -s * (v.width - v.handle_inset)
        # A vertical pull bar on two standoffs, facing the robot.
        add_box(door, "door_handle", (HANDLE_HALF, 0.012, 0.08), (-HANDLE_OFFSET, hy, v.handle_z),
                v.handle_rgba)  # fmt: skip
        for k, dz in enumerate((-0.06, 0.06)):
            add_box(door, f"door_handle_post{k}", (0.02, 0.008, 0.008), (-0.025, hy, v.handle_z + dz),
                    v.handle_rgba)  # fmt: skip

    def success(self, model, data, variant: DoorVariant) -> bool:
        return joint_qpos(model, data, "door_hinge") > OPEN_ANGLE

    def set_success_state(self, model, data, variant: DoorVariant) -> None:
        set_joint_qpos(model, data, "door_hinge", 0.5)
        mujoco.mj_forward(model, data)

    def task_texts(self, variant):
        return ("door",)  # open_door(object=...)

    def fixtures(self, v: DoorVariant):
        return [
            {"name": "door", "kind": "hinged_door", "hinge": "left" if v.hinge_side > 0 else "right",
             "position": [round(v.door_x, 3), round((v.hinge_y + v.free_edge_y) / 2, 3), 0.0]},
            {"name": "door_handle", "kind": "handle",
             "position": [round(v.door_x - HANDLE_OFFSET, 3), round(v.handle_y, 3), round(v.handle_z, 3)]},
        ]  # fmt: skip

    def relations(self, v: DoorVariant):
        return [{"subject": "door_handle", "relation": "attached_to", "object": "door"}]
