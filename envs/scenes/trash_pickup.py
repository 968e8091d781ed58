"""Trash pick-up: pick a piece of trash off the floor and drop it into a bin.

Success: the trash lies inside the bin (within its inner walls, below the rim) and the gripper
has let go of it.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from envs.scenes.base import (
    Scene,
    SceneVariant,
    add_box,
    body_pos,
    held,
    sample_appearance,
    set_free_pose,
)
from envs.scenes.objects import TRASH_ID, TRASH_OOD, draw, place_apart

WALL = 0.008  # bin wall half thickness


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrashVariant(SceneVariant):
    """Adds the bin: centre (x, y), inner half size, rim height, colour, kind."""

    bin_xy: tuple[float, float]
    bin_half: float
    bin_height: float
    bin_rgba: tuple[float, float, float, float]
    bin_kind: str


class TrashPickup(Scene):
    name = "trash_pickup"
    skill = "pick_and_drop"
    episode_seconds = 16.0

    def _sample(self, rng: np.random.Generator, seed: int, split: str) -> TrashVariant:
        ood = split == "ood"
        if ood:
            kind = str(rng.choice(["basket", "recycling bin", "box"]))
            half, height = float(rng.uniform(0.1, 0.16)), float(rng.uniform(0.12, 0.26))
            side = float(rng.choice([-1.0, 1.0]))
            bin_xy = (float(rng.uniform(0.5, 0.65)), side * float(rng.uniform(0.33, 0.42)))
            rgba = (*[float(c) for c in rng.uniform(0.1, 0.9, 3)], 1.0)
        else:
            kind, half, height = "trash bin", 0.13, 0.18
            side = -1.0
            bin_xy = (float(rng.uniform(0.56, 0.6)), float(rng.uniform(-0.37, -0.33)))
            rgba = (0.25, 0.25, 0.3, 1.0)
        n = int(rng.integers(1, 3) if ood else 1)
        objs = draw(rng, TRASH_OOD if ood else TRASH_ID, split, n, "trash")
        y_range = (-side * 0.0, -side * 0.22) if ood else (0.0, 0.08)
        objs = place_apart(
            rng, objs, (0.55, 0.72) if ood else (0.59, 0.64), tuple(sorted(y_range)), 0.0
        )
        return TrashVariant(
            split=split,
            seed=seed,
            appearance=sample_appearance(rng, split),
            objects=tuple(objs),
            target=objs[0].name,
            task_text=f"put the {objs[0].label} in the {kind}",
            bin_xy=bin_xy,
            bin_half=half,
            bin_height=height,
            bin_rgba=rgba,
            bin_kind=kind,
        )

    def _add_fixtures(self, spec: mujoco.MjSpec, v: TrashVariant) -> None:
        wb, (x, y), h, a = spec.worldbody, v.bin_xy, v.bin_height, v.bin_half
        add_box(wb, "bin_bottom", (a + WALL, a + WALL, WALL), (x, y, WALL), v.bin_rgba)
        add_box(wb, "bin_wall_px", (WALL, a + WALL, h / 2), (x + a + WALL, y, h / 2), v.bin_rgba)
        add_box(wb, "bin_wall_nx", (WALL, a + WALL, h / 2), (x - a - WALL, y, h / 2), v.bin_rgba)
        add_box(wb, "bin_wall_py", (a + WALL, WALL, h / 2), (x, y + a + WALL, h / 2), v.bin_rgba)
        add_box(wb, "bin_wall_ny", (a + WALL, WALL, h / 2), (x, y - a - WALL, h / 2), v.bin_rgba)

    def in_bin(self, model, data, v: TrashVariant, name: str) -> bool:
        p = body_pos(model, data, name)
        (x, y), a = v.bin_xy, v.bin_half
        return bool(abs(p[0] - x) < a and abs(p[1] - y) < a and p[2] < v.bin_height)

    def success(self, model, data, variant: TrashVariant) -> bool:
        return self.in_bin(model, data, variant, variant.target) and not held(
            model, data, variant.target, radius=0.03
        )

    def set_success_state(self, model, data, v: TrashVariant) -> None:
        o = v.obj(v.target)
        set_free_pose(
            model, data, o.name, (v.bin_xy[0], v.bin_xy[1], 2 * WALL + o.half_height), o.quat
        )
        mujoco.mj_forward(model, data)

    def task_texts(self, v: TrashVariant):
        return (v.obj(v.target).label, v.bin_kind)  # place(object=..., receptacle=...)

    def fixtures(self, v: TrashVariant):
        return [{"name": "bin", "kind": v.bin_kind, "receptacle": True,
                 "position": [round(v.bin_xy[0], 3), round(v.bin_xy[1], 3), 0.0]}]  # fmt: skip

    def relations(self, v: TrashVariant):
        rel = [{"subject": o.name, "relation": "on", "object": "floor"} for o in v.objects]
        return rel + [{"subject": v.target, "relation": "goal_in", "object": "bin"}]
