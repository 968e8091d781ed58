"""Scene registry: task name -> scene class.

`SCENES` are the skill scenes (one task each, the robot at the origin); `WORLDS` are larger
worlds built from them (the house) for long-horizon tasks. `make_scene` makes either.
"""

from __future__ import annotations

from typing import Any

from envs.scenes.base import Scene
from envs.scenes.button_press import ButtonPress
from envs.scenes.door_open import DoorOpen
from envs.scenes.ground_grasp import GroundGrasp
from envs.scenes.house import House
from envs.scenes.shelf_rearrange import ShelfRearrange
from envs.scenes.tabletop_grasp import TabletopGrasp
from envs.scenes.trash_pickup import TrashPickup

_REGISTRY: dict[str, type[Scene]] = {
    cls.name: cls
    for cls in (TabletopGrasp, ButtonPress, GroundGrasp, DoorOpen, ShelfRearrange, TrashPickup)
}
SCENES: tuple[str, ...] = tuple(_REGISTRY)
_WORLDS: dict[str, type[Scene]] = {House.name: House}
WORLDS: tuple[str, ...] = tuple(_WORLDS)


def make_scene(name: str, **kwargs: Any) -> Scene:
    """The scene registered under `name` (one of `SCENES` or `WORLDS`); kwargs go to its class
    (e.g. `make_scene("house", task="shelf")`)."""
    cls = _REGISTRY.get(name) or _WORLDS.get(name)
    if cls is None:
        known = ", ".join((*SCENES, *WORLDS))
        raise ValueError(f"unknown scene {name!r}; registered: {known}")
    return cls(**kwargs)
