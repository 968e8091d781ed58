"""The house: the skill scenes placed in one multi-room floor, for long-horizon tasks.

A hallway, a kitchen with a table and two trash bins, a living room with the bookshelf and toys
on the floor, and a closet door with its push button (floor plan: `house_layout`). Each station
is a skill scene's own variant (`make_scene(name).sample(seed, split)`), translated so its robot
origin lands on the station's standing pose (`placement.translate`), its fixtures built by the
scene's own builder (a second copy, the spare bin, into a child spec attached under a name
prefix). So the robot meets exactly what the skill was trained on at every stop, and the
scenes' success detectors run unchanged.

Two tasks, as in WildLMa's long-horizon trials, each with detectors per step:

  trash: find (the trash in reach), pick (held and lifted), carry (held, in reach of a bin),
         place (in a bin and let go) - the trash lies in the hallway, the bins stand in the kitchen;
  shelf: find (the item in reach), pick (held, off its level), place (on the other level).

`scene_graph(variant)` is the layout the planner's `skills.planner.builder.from_layout` reads:
rooms, standing poses, positioned objects under the names the skills were trained on, doorways.
The graph and the model of `sample(0, "id")` ship beside this file (`house_graph.json`,
`house.xml`); regenerate both with

    python -m envs.scenes house --xml envs/scenes/house.xml \
        | python -m skills.planner.builder - envs/scenes/house_graph.json
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from envs import robot
from envs.scenes import house_layout as layout
from envs.scenes.base import Scene, SceneVariant, add_box, body_pos, held, sample_appearance
from envs.scenes.button_press import ButtonPress, ButtonVariant
from envs.scenes.door_open import DOOR_HEIGHT, HANDLE_OFFSET, DoorOpen, DoorVariant
from envs.scenes.ground_grasp import GroundGrasp
from envs.scenes.placement import rename_objects, translate
from envs.scenes.shelf_rearrange import LEVEL_NAMES, ShelfRearrange, ShelfVariant
from envs.scenes.tabletop_grasp import TabletopGrasp, TabletopVariant
from envs.scenes.trash_pickup import TrashPickup, TrashVariant

HERE = Path(__file__).parent
GRAPH_PATH = HERE / "house_graph.json"
XML_PATH = HERE / "house.xml"
TASKS = ("trash", "shelf")
STAGES = {"trash": ("find", "pick", "carry", "place"), "shelf": ("find", "pick", "place")}
REACH = 1.0  # [m] base centre to an object the arm can act on from a standing pose
FIELD_OF_VIEW = math.radians(60)  # half angle of "in front of the robot"
DOOR_FRAME = 0.07  # the door scene's frame posts reach this far beyond the hinge / free edge


@dataclasses.dataclass(frozen=True, kw_only=True)
class HouseVariant(SceneVariant):
    """The task and every station's variant in world coordinates (objects renamed per station).

    `second_bin` shares the trash and target of `trash` (either bin takes the trash); only
    `trash` adds the trash objects to the model. `stances` are the standing poses; the door's
    and the button's x follow their variant (the door meets the east wall, the post stands
    against it).
    """

    task: str
    stances: tuple[layout.Stance, ...]
    trash: TrashVariant
    second_bin: TrashVariant
    shelf: ShelfVariant
    table: TabletopVariant
    toys: SceneVariant
    door: DoorVariant
    button: ButtonVariant


def _door_stance_x(v: DoorVariant) -> float:
    """The door scene's wall face (door_x + 0.02) lands on the east wall's face."""
    return layout.EAST_FACE - 0.02 - v.door_x


def _button_stance_x(v: ButtonVariant) -> float:
    """The back of the button post (post_x + 0.1) stands against the east wall."""
    return layout.EAST_FACE - 0.1 - v.post_x


def _placed(v: SceneVariant, station: str, prefix: str, objects_at: str | None = None):
    """`v` with objects renamed by `prefix`, moved to the station's stance (its objects to
    `objects_at`'s stance if given)."""
    s = layout.stance(station)
    at = layout.stance(objects_at) if objects_at else s
    return translate(rename_objects(v, prefix), s.x, s.y, objects_at=(at.x, at.y))


class House(Scene):
    name = "house"
    skill = "long_horizon"
    episode_seconds = 300.0
    backdrop = False

    def __init__(self, task: str = "trash"):
        if task not in TASKS:
            raise ValueError(f"house task must be one of {TASKS}, got {task!r}")
        self.task = task

    # ---- sampling ------------------------------------------------------------------------------

    def _sample(self, rng: np.random.Generator, seed: int, split: str) -> HouseVariant:
        trash = TrashPickup().sample(seed, split)
        door = DoorOpen().sample(seed, split)
        button = ButtonPress().sample(seed, split)
        s_door, s_button = layout.stance("door"), layout.stance("button")
        placed_trash = _placed(trash, "bin", "trash_", objects_at="trash")
        shelf = _placed(ShelfRearrange().sample(seed, split), "shelf", "shelf_")
        table = _placed(TabletopGrasp().sample(seed, split), "table", "table_")
        toys = _placed(GroundGrasp().sample(seed, split), "toys", "toys_")
        focus = placed_trash if self.task == "trash" else shelf
        x = {"door": _door_stance_x(door), "button": _button_stance_x(button)}
        stances = tuple(
            dataclasses.replace(s, x=x[s.station]) if s.station in x else s for s in layout.STANCES
        )
        return HouseVariant(
            split=split,
            seed=seed,
            appearance=sample_appearance(rng, split),
            objects=(*placed_trash.objects, *shelf.objects, *table.objects, *toys.objects),
            target=focus.target,
            task_text="clean the trash in the hallway" if self.task == "trash" else shelf.task_text,
            task=self.task,
            stances=stances,
            trash=placed_trash,
            second_bin=_placed(trash, "second_bin", "trash_", objects_at="trash"),
            shelf=shelf,
            table=table,
            toys=toys,
            door=translate(door, _door_stance_x(door), s_door.y),  # type: ignore[arg-type]
            button=translate(button, _button_stance_x(button), s_button.y),  # type: ignore[arg-type]
        )

    # ---- building ------------------------------------------------------------------------------

    def _stations(self, v: HouseVariant) -> tuple[tuple[Scene, SceneVariant, str], ...]:
        """(scene, world variant, name prefix of its fixtures) per station with fixtures."""
        return (
            (TrashPickup(), v.trash, ""),
            (TrashPickup(), v.second_bin, "second_"),
            (ShelfRearrange(), v.shelf, ""),
            (TabletopGrasp(), v.table, ""),
            (DoorOpen(), v.door, ""),
            (ButtonPress(), v.button, ""),
        )

    def door_span(self, v: HouseVariant) -> tuple[float, float]:
        """(y_lo, y_hi) of the east wall's opening: the door with its frame."""
        ys = (v.door.hinge_y, v.door.free_edge_y)
        return (min(ys) - DOOR_FRAME, max(ys) + DOOR_FRAME)

    def _add_fixtures(self, spec: mujoco.MjSpec, v: HouseVariant) -> None:
        floor = spec.geom(robot.FLOOR_GEOM)
        (x0, y0, x1, y1) = (-1.5, -1.5, layout.EAST_FACE + 1.5, 6.5)
        floor.pos = [(x0 + x1) / 2, (y0 + y1) / 2, 0.0]
        floor.size = [(x1 - x0) / 2, (y1 - y0) / 2, 0.05]
        rgba = (*v.appearance.wall_rgb1, 1.0)
        for name, half, centre in layout.wall_boxes(self.door_span(v), DOOR_HEIGHT + 0.15):
            add_box(spec.worldbody, name, half, centre, rgba)
        for scene, variant, prefix in self._stations(v):
            if not prefix:
                scene._add_fixtures(spec, variant)
                continue
            # A second copy of a fixture: built alone, then attached under a name prefix.
            child = mujoco.MjSpec()
            scene._add_fixtures(child, variant)
            spec.attach(child, prefix=prefix, frame=spec.worldbody.add_frame())

    # ---- detectors -----------------------------------------------------------------------------

    def in_reach(self, model: mujoco.MjModel, data: mujoco.MjData, xy) -> bool:
        """Whether `xy` is within REACH of the base and in front of it (FIELD_OF_VIEW)."""
        x, y, yaw = base_pose(model, data)
        dx, dy = float(xy[0]) - x, float(xy[1]) - y
        bearing = math.atan2(dy, dx) - yaw
        bearing = math.atan2(math.sin(bearing), math.cos(bearing))
        return math.hypot(dx, dy) <= REACH and abs(bearing) <= FIELD_OF_VIEW

    def stage_states(
        self, model: mujoco.MjModel, data: mujoco.MjData, v: HouseVariant
    ) -> dict[str, bool]:
        """Each step of the variant's task, as it stands now (`latch` orders them over time)."""
        target = v.target
        found = self.in_reach(model, data, body_pos(model, data, target)[:2])
        if v.task == "trash":
            bins = (v.trash, v.second_bin)
            holding = held(model, data, target)
            return {
                "find": found,
                "pick": GroundGrasp().success(model, data, v.trash),
                "carry": holding and any(self.in_reach(model, data, b.bin_xy) for b in bins),
                "place": any(TrashPickup().success(model, data, b) for b in bins),
            }
        shelf = ShelfRearrange()
        off_source = not shelf.on_level(model, data, v.shelf, target, v.shelf.source)
        return {
            "find": found,
            "pick": held(model, data, target) and off_source,
            "place": shelf.success(model, data, v.shelf),
        }

    def success(self, model, data, variant: HouseVariant) -> bool:
        return self.stage_states(model, data, variant)[STAGES[variant.task][-1]]

    def set_success_state(self, model, data, v: HouseVariant) -> None:
        if v.task == "trash":
            TrashPickup().set_success_state(model, data, v.trash)
        else:
            ShelfRearrange().set_success_state(model, data, v.shelf)

    def task_texts(self, v: HouseVariant) -> tuple[str, ...]:
        if v.task == "trash":
            return (v.task_text, v.obj(v.target).label, v.trash.bin_kind)
        return (v.task_text, v.obj(v.target).label, f"{LEVEL_NAMES[v.shelf.dest]} shelf")

    # ---- the planner's view --------------------------------------------------------------------

    def listed(self, v: HouseVariant) -> dict[str, list[tuple[str, tuple[float, float]]]]:
        """Station -> (name, position) of what the robot acts on there, in the skills' words."""

        def objs(sv: SceneVariant):
            return [(o.label, (o.pos[0], o.pos[1])) for o in sv.objects]

        shelf_xy = (v.shelf.front_x + v.shelf.depth / 2, v.shelf.center_y)
        return {
            "trash": objs(v.trash),
            "bin": [(v.trash.bin_kind, v.trash.bin_xy)],
            "second_bin": [(v.second_bin.bin_kind, v.second_bin.bin_xy)],
            "shelf": objs(v.shelf) + [(f"{n} shelf", shelf_xy) for n in _levels(v.shelf)],
            "table": objs(v.table) + [("table", v.table.table_xy)],
            "toys": objs(v.toys),
            "door": [("door", (v.door.door_x - HANDLE_OFFSET, v.door.handle_y))],
            "button": [("door button", (v.button.post_x, v.button.button_yz[0]))],
        }

    def scene_graph(self, v: HouseVariant) -> dict[str, Any]:
        """The layout for `skills.planner.builder.from_layout` (JSON-able)."""
        stances = v.stances
        room_of = {s.station: s.room for s in stances if s.station}
        objects = [
            {"name": n, "room": room_of[st], "x": round(float(xy[0]), 3),
             "y": round(float(xy[1]), 3), "station": st}
            for st, items in self.listed(v).items() for n, xy in items
        ]  # fmt: skip
        return {
            "scene": self.name,
            "split": v.split,
            "seed": v.seed,
            "task": v.task_text,
            "target": v.target,
            "building": "house",
            "floor": "house_floor",
            "description": "one floor: a hallway, a kitchen and a living room",
            "rooms": [
                {"name": r.name, "description": r.description, "bounds": list(r.bounds)}
                for r in layout.ROOMS
            ],
            "waypoints": [
                {
                    "room": s.room,
                    "name": s.name,
                    "x": round(s.x, 3),
                    "y": round(s.y, 3),
                    "yaw": s.yaw,
                    "station": s.station,
                }
                for s in stances
            ],  # fmt: skip
            "objects": objects,
            "doorways": [
                {
                    "rooms": list(d.rooms),
                    "waypoints": list(d.waypoints),
                    "x_span": list(d.x_span),
                    "y": d.y,
                    "width": round(d.width, 3),
                }
                for d in layout.DOORWAYS
            ],  # fmt: skip
            "edges": [list(e) for e in layout.EDGES],
            "connect_radius": layout.CONNECT_RADIUS,
        }


def _levels(v: ShelfVariant) -> tuple[str, ...]:
    return tuple(LEVEL_NAMES[i] for i in range(len(v.levels)))


def base_pose(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, float, float]:
    """(x, y, yaw) of the robot's base."""
    a = model.jnt_qposadr[model.joint(robot.ROOT_JOINT).id]
    x, y = data.qpos[a : a + 2]
    w, qx, qy, qz = data.qpos[a + 3 : a + 7]
    yaw = math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return float(x), float(y), yaw


def latch(done: tuple[bool, ...], now: dict[str, bool]) -> tuple[bool, ...]:
    """Steps achieved so far, in order: a step counts once it holds after all earlier ones did.

    Args:
      done: the latched steps so far (all False at the start), in `STAGES` order.
      now: `House.stage_states` of this instant.
    """
    out, before = [], True
    for d, ok in zip(done, now.values(), strict=True):
        d = d or (before and ok)
        out.append(d)
        before = d
    return tuple(out)
