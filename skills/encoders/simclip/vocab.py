"""The corpus vocabulary: named colours, object kinds, fixture names, captions, held-out pairs.

The vocabulary is a superset of what the scenes use: every label of the I.D. and O.O.D. pools
(`envs.scenes.objects`) with the pool's own shape and size, the scenes' fixtures (table, shelf,
bin, door, door handle, ADA button), and extra everyday kinds and shapes, so pretraining knows far
more than a skill's demonstrations show. Colours carry the scenes' palette values under the
scenes' names, plus a few more. A deterministic set of (colour, name) pairs is held out of
training, for testing attribute composition on pairs never seen together.
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from envs.scenes.base import PALETTE_ID, PALETTE_OOD
from envs.scenes.objects import (
    COLOR_NAMES_ID,
    COLOR_NAMES_OOD,
    GRASP_ID,
    GRASP_OOD,
    SHELF_ID,
    SHELF_OOD,
    TRASH_ID,
    TRASH_OOD,
)

# Scene palettes under the scenes' names first, then extra colours for a broader vocabulary.
COLORS: dict[str, tuple[float, float, float]] = {
    **dict(zip(COLOR_NAMES_ID, PALETTE_ID, strict=True)),
    **dict(zip(COLOR_NAMES_OOD, PALETTE_OOD, strict=True)),
    "white": (0.92, 0.92, 0.9),
    "black": (0.08, 0.08, 0.08),
    "gray": (0.5, 0.5, 0.5),
}
COLOR_NAMES: tuple[str, ...] = tuple(COLORS)


@dataclasses.dataclass(frozen=True)
class Kind:
    """One nameable object kind.

    Attributes:
      name: what people call it ("cube", "tennis ball").
      shape: MuJoCo primitive: box, sphere, capsule, cylinder or ellipsoid.
      size: base geom size (half extents / radius / radius and half-length) [m].
      colored: whether captions name its colour ("red cube") or only sometimes ("tennis ball").
    """

    name: str
    shape: str
    size: tuple[float, ...]
    colored: bool


def _pool_kinds() -> list[Kind]:
    """Every label of the scenes' pools, with the pool's shape and size."""
    kinds = {}
    for pool in (GRASP_ID, GRASP_OOD, TRASH_ID, TRASH_OOD, SHELF_ID, SHELF_OOD):
        for label, shape, size, _ in pool:
            colored = "{c}" in label
            name = label.replace("{c} ", "")
            kinds.setdefault(name, Kind(name, shape, tuple(size), colored))
    return list(kinds.values())


# Extra kinds beyond the pools: other shapes, everyday objects and sizes.
_EXTRA = (
    Kind("cylinder", "cylinder", (0.025, 0.035), True),
    Kind("cup", "cylinder", (0.03, 0.04), True),
    Kind("plate", "cylinder", (0.06, 0.006), True),
    Kind("box", "box", (0.05, 0.04, 0.035), True),
    Kind("egg", "ellipsoid", (0.022, 0.022, 0.03), True),
    Kind("brick", "box", (0.05, 0.025, 0.02), True),
    Kind("pillar", "capsule", (0.02, 0.07), True),
    Kind("orange fruit", "sphere", (0.035,), False),
    Kind("apple", "sphere", (0.035,), False),
    Kind("remote control", "box", (0.022, 0.07, 0.01), False),
    Kind("phone", "box", (0.035, 0.07, 0.005), False),
    Kind("water bottle", "capsule", (0.03, 0.08), False),
    Kind("coffee mug", "cylinder", (0.035, 0.045), False),
    Kind("sponge", "box", (0.04, 0.025, 0.015), False),
    Kind("dice", "box", (0.015, 0.015, 0.015), False),
    Kind("pencil", "capsule", (0.006, 0.08), False),
    Kind("baseball", "sphere", (0.037,), False),
    Kind("shoe box", "box", (0.08, 0.05, 0.045), False),
)
KINDS: tuple[Kind, ...] = tuple(_pool_kinds()) + _EXTRA
KIND_NAMES: tuple[str, ...] = tuple(k.name for k in KINDS)
if len(set(KIND_NAMES)) != len(KIND_NAMES):
    raise RuntimeError(f"duplicate kind names in the vocabulary: {KIND_NAMES}")

# Scene fixtures by geom-name prefix -> caption name (their pixels come from those geoms).
FIXTURES: tuple[tuple[str, str], ...] = (
    ("door_handle", "door handle"),
    ("door_panel", "door"),
    ("button_", "ADA button"),
    ("shelf_", "shelf"),
    ("bin_", "bin"),
    ("table_", "table"),
)
FIXTURE_NAMES: tuple[str, ...] = tuple(dict.fromkeys(n for _, n in FIXTURES))

TEMPLATES = ("a {x}", "the {x}", "{x}", "a photo of a {x}", "a {x} in the scene")


def is_held_out(color: str, kind: str) -> bool:
    """Whether (colour, kind name) is a held-out pair: never together in training captions.

    About one colour-kind pair in six, by a stable hash (the same on every machine). The scenes'
    I.D. labels with the I.D. colours are kept in training ("red cube" must be learnt).
    """
    if kind in {"cube", "block", "ball", "bottle"} and color in COLOR_NAMES_ID:
        return False
    return zlib.crc32(f"{color}|{kind}".encode()) % 6 == 0


def object_key(color: str | None, name: str) -> str:
    """The identity a caption names: "red cube", "tennis ball" (colour omitted), "door"."""
    return f"{color} {name}" if color else name


def all_keys() -> tuple[str, ...]:
    """Every nameable key, in a fixed order: colour x kind (coloured or not), kinds, fixtures."""
    keys = [object_key(c, k.name) for k in KINDS for c in COLOR_NAMES]
    keys += [k.name for k in KINDS if not k.colored]
    keys += list(FIXTURE_NAMES)
    return tuple(dict.fromkeys(keys))


def caption(rng: np.random.Generator, key: str, size_word: str = "") -> str:
    """A caption naming `key` with a random template (and an optional size word)."""
    x = f"{size_word} {key}" if size_word else key
    return TEMPLATES[int(rng.integers(len(TEMPLATES)))].format(x=x)
