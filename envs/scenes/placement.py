"""Placement of a scene variant elsewhere on the floor: the variant translated in x and y.

A scene samples its fixtures and objects around the robot's standing pose at the origin. A larger
world (the house) puts several scenes at other standing poses; translating the variant, rather
than the built geometry, keeps the scene's own builder and success detector working unchanged,
since both read their positions from the variant. Only translations are supported: the
detectors test axis-aligned extents (a shelf's depth along x), so every placed scene keeps the
robot facing +x.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from envs.scenes.base import Obj, SceneVariant, with_pos

# Positional fields of the scenes' variants -> which axes their components are. Anything else
# (sizes, heights, colours) is unchanged by a translation.
_POSITION_FIELDS: dict[str, str] = {
    "table_xy": "xy",  # TabletopVariant
    "bin_xy": "xy",  # TrashVariant
    "front_x": "x",  # ShelfVariant
    "center_y": "y",
    "door_x": "x",  # DoorVariant (free_edge_y and handle_y follow hinge_y)
    "hinge_y": "y",
    "post_x": "x",  # ButtonVariant
    "button_yz": "yz",
}


def _shift(value, axes: str, dx: float, dy: float):
    d = {"x": dx, "y": dy, "z": 0.0}
    if len(axes) == 1:
        return float(value) + d[axes]
    return tuple(float(v) + d[a] for v, a in zip(value, axes, strict=True))


def translate_objects(objects: Sequence[Obj], dx: float, dy: float) -> tuple[Obj, ...]:
    return tuple(with_pos(o, (o.pos[0] + dx, o.pos[1] + dy, o.pos[2])) for o in objects)


def translate(
    variant: SceneVariant,
    dx: float,
    dy: float,
    *,
    objects_at: tuple[float, float] | None = None,
) -> SceneVariant:
    """`variant` with its fixtures moved by (dx, dy) [m] and its objects by `objects_at`
    (default the same (dx, dy)), e.g. trash on a hallway floor and its bin in the kitchen."""
    changes = {
        f.name: _shift(getattr(variant, f.name), _POSITION_FIELDS[f.name], dx, dy)
        for f in dataclasses.fields(variant)
        if f.name in _POSITION_FIELDS
    }
    ox, oy = objects_at if objects_at is not None else (dx, dy)
    changes["objects"] = translate_objects(variant.objects, ox, oy)
    return dataclasses.replace(variant, **changes)


def rename_objects(variant: SceneVariant, prefix: str) -> SceneVariant:
    """Objects (and the target, if it is one) named `prefix + name`: unique in a shared model."""
    names = {o.name for o in variant.objects}
    objects = tuple(dataclasses.replace(o, name=prefix + o.name) for o in variant.objects)
    target = prefix + variant.target if variant.target in names else variant.target
    return dataclasses.replace(variant, objects=objects, target=target)
