"""The house's floor plan: rooms, walls with their doorways, and the standing poses.

World frame: the robot spawns at the origin facing +x, at the west end of the hallway. All
lengths in metres; walls are 0.1 m thick and 2 m high.

    y
    6 +-------------------------+-------------------------+
      |  kitchen                |  living_room            |
      |  table        2nd bin   |  toys                   |
      |  centre                 |          centre   shelf |
      |               bin       |                         |
    1 +------[ 1.2 m ]----------+------[ 1.2 m ]----------+
      | start    trash                            button  |door]closet
   -1 +---------------------------------------------------+
     -1         1.6            4            6.1           9     x

Every task stands where its own scene puts the robot (the scene's origin), so each station's
standing pose faces +x. The door and its push button sit in the hallway's east wall; the door
opens into a closet, so the navigation graph never passes it. Free corridors: the hallway is 2 m
wide, doorways 1.2 m, and the straight segments between joined standing poses keep clear of
walls and furniture (tests check it on the built model).
"""

from __future__ import annotations

import dataclasses

WALL_HALF = 0.05  # half thickness
WALL_HEIGHT = 2.0
EAST_FACE = 9.0  # x of the inner face of the east wall, where the door and the button post sit
CLOSET_DEPTH = 0.85  # behind the door: room for a panel that swings open by 1.6 rad
CONNECT_RADIUS = 2.0  # standing poses of one room closer than this are joined


@dataclasses.dataclass(frozen=True)
class Room:
    """A room: its name, a description for the planner and its free floor (x0, y0, x1, y1)."""

    name: str
    description: str
    bounds: tuple[float, float, float, float]


@dataclasses.dataclass(frozen=True)
class Stance:
    """Where the robot stands: room, name (the waypoint is "room/name"), pose, station there.

    `station` names the task whose scene is placed with its robot origin at this pose (None: a
    passage). The door and button stances get their x from the variant (see `House`).
    """

    room: str
    name: str
    x: float
    y: float
    yaw: float = 0.0
    station: str | None = None

    @property
    def id(self) -> str:
        return f"{self.room}/{self.name}"


@dataclasses.dataclass(frozen=True)
class Doorway:
    """An opening in a wall of constant y between two rooms, and the poses it joins."""

    rooms: tuple[str, str]
    waypoints: tuple[str, str]
    x_span: tuple[float, float]
    y: float

    @property
    def width(self) -> float:
        return self.x_span[1] - self.x_span[0]


ROOMS = (
    Room("hallway", "a long hallway with a closet door and its push button at the east end",
         (-1.0, -1.0, EAST_FACE, 1.0)),
    Room("kitchen", "a kitchen with a table and two trash bins", (-1.0, 1.1, 3.95, 6.0)),
    Room("living_room", "a living room with a bookshelf and toys on the floor",
         (4.05, 1.1, EAST_FACE, 6.0)),
)  # fmt: skip

STANCES = (
    Stance("hallway", "start", 0.0, 0.0),
    Stance("hallway", "kitchen_door", 1.6, 0.4),
    Stance("hallway", "trash", 2.6, -0.4, station="trash"),
    Stance("hallway", "living_room_door", 6.1, 0.4),
    Stance("hallway", "door", EAST_FACE - 0.8, 0.2, station="door"),
    Stance("hallway", "button", EAST_FACE - 0.93, -0.4, station="button"),
    Stance("kitchen", "door", 1.6, 1.8),
    Stance("kitchen", "bin", 2.2, 2.8, station="bin"),
    Stance("kitchen", "second_bin", 2.2, 4.6, station="second_bin"),
    Stance("kitchen", "centre", -0.3, 3.3),
    Stance("kitchen", "table", -0.3, 5.0, station="table"),
    Stance("living_room", "door", 6.1, 1.8),
    Stance("living_room", "centre", 6.1, 3.4),
    Stance("living_room", "shelf", 7.8, 3.6, station="shelf"),
    Stance("living_room", "toys", 5.0, 4.8, station="toys"),
)

DOORWAYS = (
    Doorway(("hallway", "kitchen"), ("hallway/kitchen_door", "kitchen/door"), (1.0, 2.2), 1.05),
    Doorway(
        ("hallway", "living_room"),
        ("hallway/living_room_door", "living_room/door"),
        (5.5, 6.7),
        1.05,
    ),
)

# Joins beyond CONNECT_RADIUS along clear straight lines (the hallway's length, the kitchen's
# detour around its table).
EDGES = (
    ("hallway/kitchen_door", "hallway/living_room_door"),
    ("hallway/living_room_door", "hallway/door"),
    ("hallway/living_room_door", "hallway/button"),
    ("kitchen/door", "kitchen/centre"),
)


def stance(station: str) -> Stance:
    """The standing pose of a station."""
    for s in STANCES:
        if s.station == station:
            return s
    raise KeyError(f"no stance for station {station!r}")


def _wall_x(name: str, y: float, x0: float, x1: float, gaps=()) -> list[tuple]:
    """Boxes (name, half, centre) of a wall along x at `y`, from x0 to x1, with gaps."""
    out, edges = [], [x0, *[v for g in sorted(gaps) for v in g], x1]
    for k in range(0, len(edges), 2):
        a, b = edges[k], edges[k + 1]
        out.append((f"{name}{k // 2}", ((b - a) / 2, WALL_HALF, WALL_HEIGHT / 2),
                    ((a + b) / 2, y, WALL_HEIGHT / 2)))  # fmt: skip
    return out


def _wall_y(name: str, x: float, y0: float, y1: float, gaps=()) -> list[tuple]:
    """Boxes of a wall along y at `x` (the transpose of `_wall_x`)."""
    return [(n, (h[1], h[0], h[2]), (x, c[0], c[2])) for n, h, c in _wall_x(name, x, y0, y1, gaps)]


def wall_boxes(door_span: tuple[float, float], door_top: float) -> list[tuple[str, tuple, tuple]]:
    """Every wall box (name, half extents, centre) of the house.

    Args:
      door_span: (y_lo, y_hi) of the opening in the east wall, frame included.
      door_top: height of the top of the door frame; a header fills the wall above it.
    """
    t, big = WALL_HALF, EAST_FACE + 2 * WALL_HALF + 0.01
    east_x = EAST_FACE + 0.01 + t  # 1 cm behind the door's own wall panels: no z-fighting
    lo, hi = door_span
    closet_x = east_x + t + CLOSET_DEPTH + t
    boxes = [
        *_wall_x("wall_south", -1.0 - t, -1.0 - 2 * t, big),
        *_wall_x("wall_north", 6.0 + t, -1.0 - 2 * t, big),
        *_wall_y("wall_west", -1.0 - t, -1.0 - 2 * t, 6.0 + 2 * t),
        *_wall_x("wall_hall", 1.05, -1.0, EAST_FACE + 0.01, gaps=[d.x_span for d in DOORWAYS]),
        *_wall_y("wall_partition", 4.0, 1.1, 6.0),
        *_wall_y("wall_east", east_x, -1.0 - 2 * t, 6.0 + 2 * t, gaps=[(lo, hi)]),
        ("wall_east_header", (t, (hi - lo) / 2, (WALL_HEIGHT - door_top) / 2),
         (east_x, (lo + hi) / 2, (WALL_HEIGHT + door_top) / 2)),
        *_wall_x("closet_south", lo - 0.1 - t, east_x + t, closet_x + t),
        *_wall_x("closet_north", hi + 0.1 + t, east_x + t, closet_x + t),
        *_wall_y("closet_east", closet_x, lo - 0.1 - 2 * t, hi + 0.1 + 2 * t),
    ]  # fmt: skip
    return boxes
