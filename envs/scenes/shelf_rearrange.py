"""Shelf rearrangement: move a book or toy from one shelf level to another.

Success: the target rests on the destination level (within the shelf, height band of that board)
and the gripper has let go of it.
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
    with_pos,
)
from envs.scenes.objects import SHELF_ID, SHELF_OOD, draw, place_apart

BOARD = 0.01  # board half thickness
LEVEL_NAMES = ("bottom", "middle", "top", "fourth")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ShelfVariant(SceneVariant):
    """Adds the shelf: front x, centre y, depth, half width, board top heights, source and
    destination level indices, colour."""

    front_x: float
    center_y: float
    depth: float
    half_width: float
    levels: tuple[float, ...]
    source: int
    dest: int
    rgba: tuple[float, float, float, float]


class ShelfRearrange(Scene):
    name = "shelf_rearrange"
    skill = "rearrange"
    episode_seconds = 16.0

    def _sample(self, rng: np.random.Generator, seed: int, split: str) -> ShelfVariant:
        ood = split == "ood"
        options = ((0.72, 0.97), (0.7, 0.9, 1.1), (0.74, 1.02))
        levels = (0.75, 1.0) if not ood else options[int(rng.integers(len(options)))]
        src, dst = (int(i) for i in rng.permutation(len(levels))[:2])
        front = float(rng.uniform(0.73, 0.8) if ood else rng.uniform(0.75, 0.77))
        depth = 0.26
        cy = float(rng.uniform(-0.1, 0.1) if ood else 0.0)
        n = int(rng.integers(2, 4) if ood else rng.integers(1, 3))
        objs = draw(rng, SHELF_OOD if ood else SHELF_ID, split, n, "item")
        objs = [dataclasses.replace(o, yaw=0.0) for o in objs]  # books stand facing the robot
        x_range = (front + 0.07, front + 0.1)
        target = place_apart(rng, objs[:1], x_range, (cy - 0.12, cy + 0.12), levels[src])
        others = []
        for i, o in enumerate(objs[1:]):
            lvl = levels[(src + 1 + i) % len(levels)]
            others += place_apart(rng, [o], x_range, (cy + 0.2, cy + 0.3), lvl)
        rgba = (
            (0.65, 0.5, 0.35, 1.0)
            if not ood
            else (*[float(c) for c in rng.uniform(0.2, 0.9, 3)], 1.0)
        )
        t = target[0]
        return ShelfVariant(
            split=split,
            seed=seed,
            appearance=sample_appearance(rng, split),
            objects=(t, *others),
            target=t.name,
            task_text=f"move the {t.label} from the {LEVEL_NAMES[src]} shelf to the {LEVEL_NAMES[dst]} shelf",
            front_x=front,
            center_y=cy,
            depth=depth,
            half_width=0.42,
            levels=levels,
            source=src,
            dest=dst,
            rgba=rgba,
        )

    def _add_fixtures(self, spec: mujoco.MjSpec, v: ShelfVariant) -> None:
        wb, cx = spec.worldbody, v.front_x + v.depth / 2
        top = v.levels[-1] + 0.3
        for i, z in enumerate(v.levels):
            add_box(
                wb,
                f"shelf_board{i}",
                (v.depth / 2, v.half_width, BOARD),
                (cx, v.center_y, z - BOARD),
                v.rgba,
            )
        add_box(wb, "shelf_roof", (v.depth / 2, v.half_width, BOARD), (cx, v.center_y, top), v.rgba)
        for k, sy in enumerate((-1, 1)):
            add_box(wb, f"shelf_side{k}", (v.depth / 2, BOARD, top / 2),
                    (cx, v.center_y + sy * (v.half_width + BOARD), top / 2), v.rgba)  # fmt: skip
        add_box(wb, "shelf_back", (BOARD, v.half_width, top / 2), (v.front_x + v.depth + BOARD, v.center_y, top / 2),
                v.rgba)  # fmt: skip

    def on_level(self, model, data, v: ShelfVariant, name: str, level: int) -> bool:
        o = v.obj(name)
        p = body_pos(model, data, name)
        z_ok = v.levels[level] < p[2] < v.levels[level] + 2 * o.half_height + 0.03
        x_ok = v.front_x < p[0] < v.front_x + v.depth
        y_ok = abs(p[1] - v.center_y) < v.half_width
        return bool(z_ok and x_ok and y_ok)

    def success(self, model, data, variant: ShelfVariant) -> bool:
        return self.on_level(model, data, variant, variant.target, variant.dest) and not held(
            model, data, variant.target, radius=0.03
        )

    def set_success_state(self, model, data, v: ShelfVariant) -> None:
        o = v.obj(v.target)
        p = with_pos(
            o, (v.front_x + 0.1, v.center_y - 0.05, v.levels[v.dest] + o.half_height + 0.001)
        )
        set_free_pose(model, data, o.name, p.pos, o.quat)
        mujoco.mj_forward(model, data)

    def task_texts(self, v: ShelfVariant):
        return (v.obj(v.target).label, f"{LEVEL_NAMES[v.dest]} shelf")  # place(object, receptacle)

    def fixtures(self, v: ShelfVariant):
        return [{"name": f"shelf_{LEVEL_NAMES[i]}", "kind": "shelf_level", "height": round(z, 3)}
                for i, z in enumerate(v.levels)]  # fmt: skip

    def relations(self, v: ShelfVariant):
        rel = []
        for o in v.objects:
            lvl = int(np.argmin([abs(o.pos[2] - o.half_height - z) for z in v.levels]))
            rel.append({"subject": o.name, "relation": "on", "object": f"shelf_{LEVEL_NAMES[lvl]}"})
        rel.append(
            {"subject": v.target, "relation": "goal_on", "object": f"shelf_{LEVEL_NAMES[v.dest]}"}
        )
        return rel
