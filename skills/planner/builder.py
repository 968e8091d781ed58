"""Scene-graph builders: from the initial mapping run, and from sim scene descriptions.

WildLMa's "initial mapping" walks the robot through the building once; SLAM gives the waypoint
poses and a vision-language model captions each stop and lists its objects. `build_from_mapping`
turns that sequence into a `SceneGraph`: consecutive stops are joined (the robot walked between
them, so they are physically adjacent) and stops of one room within `connect_radius` are joined too.

`export_scenes` is the sim scene exporter: each `SceneDescription` (one floor: rooms, waypoints
with poses, objects with positions, doorways between rooms) becomes a floor under its building;
objects are attached to the nearest waypoint of their room. It returns the documented JSON object
(and writes it if given a path), so the MuJoCo scenes can ship their graph beside their XML.

`from_layout` reads the JSON layout a sim world prints (`python -m envs.scenes house`: rooms,
standing poses, positioned objects, doorways, extra edges) into a `SceneDescription`; the planner
never imports the sim, so the two meet in that JSON:

    python -m envs.scenes house | python -m skills.planner.builder - envs/scenes/house_graph.json
"""

from __future__ import annotations

import dataclasses
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from skills.interface import Pose2D
from skills.planner.graph_nodes import AbstractNode, SceneGraphError, Waypoint
from skills.planner.scene_graph import SceneGraph


@dataclasses.dataclass(frozen=True)
class MappedStop:
    """One stop of the mapping run.

    Attributes:
      pose: SLAM pose of the base at the stop.
      room: name of the room the stop is in (from the operator or a room classifier).
      caption: the vision-language model's description of what the robot sees.
      objects: object names the vision-language model listed.
    """

    pose: Pose2D
    room: str
    caption: str = ""
    objects: tuple[str, ...] = ()


def build_from_mapping(
    stops: Sequence[MappedStop],
    *,
    building: str = "building",
    floor: str = "floor_1",
    room_descriptions: Mapping[str, str] | None = None,
    connect_radius: float = 2.5,
    extra_edges: Sequence[tuple[int, int]] = (),
) -> SceneGraph:
    """A one-floor graph from the mapping run's stops.

    Args:
      stops: stops in the order the robot visited them.
      building: building node id and name.
      floor: floor node id and name.
      room_descriptions: optional free text per room name.
      connect_radius: stops of the same room closer than this [m] get an edge.
      extra_edges: (i, j) index pairs into `stops` to join as well (e.g. a doorway the run skipped).

    Returns:
      The validated graph; waypoint ids are "<room>/wp<k>" with k counting within the room.
    """
    if not stops:
        raise SceneGraphError(["the mapping run has no stops"])
    room_descriptions = dict(room_descriptions or {})
    rooms = list(dict.fromkeys(s.room for s in stops))
    unknown = set(room_descriptions) - set(rooms)
    if unknown:
        raise SceneGraphError([f"room_descriptions name rooms with no stops: {sorted(unknown)}"])
    nodes = [
        AbstractNode(building, "building", building),
        AbstractNode(floor, "floor", floor, parent=building),
    ]
    nodes += [
        AbstractNode(r, "room", r.replace("_", " "), room_descriptions.get(r, ""), parent=floor)
        for r in rooms
    ]
    count: dict[str, int] = {}
    ids = []
    waypoints = []
    for s in stops:
        k = count.get(s.room, 0)
        count[s.room] = k + 1
        wid = f"{s.room}/wp{k}"
        ids.append(wid)
        waypoints.append(Waypoint(wid, s.room, s.pose, s.caption, tuple(s.objects)))
    edges: list[tuple[str, str]] = []
    seen: set[frozenset[str]] = set()

    def add(a: str, b: str) -> None:
        if a != b and frozenset((a, b)) not in seen:
            seen.add(frozenset((a, b)))
            edges.append((a, b))

    for i in range(1, len(stops)):
        add(ids[i - 1], ids[i])
    for i in range(len(stops)):
        for j in range(i + 1, len(stops)):
            same_room = stops[i].room == stops[j].room
            if same_room and stops[i].pose.distance(stops[j].pose) <= connect_radius:
                add(ids[i], ids[j])
    for i, j in extra_edges:
        if not (0 <= i < len(stops) and 0 <= j < len(stops)):
            raise SceneGraphError([f"extra edge ({i}, {j}) indexes outside the {len(stops)} stops"])
        add(ids[i], ids[j])
    return SceneGraph(tuple(nodes), tuple(waypoints), tuple(edges))


@dataclasses.dataclass(frozen=True)
class SceneWaypoint:
    """A standing pose in a sim scene.

    Attributes:
      name: unique within its room; the waypoint id is "<room>/<name>".
      x, y, yaw: the base pose [m, m, rad] in the scene's world frame.
      description: free text; generated from the room and objects if empty.
      objects: object names reachable from here (objects with positions are added automatically).
    """

    name: str
    x: float
    y: float
    yaw: float = 0.0
    description: str = ""
    objects: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class SceneObject:
    """An object of a sim scene, attached to the nearest waypoint of its room.

    Attributes:
      name: the object's name as the planner and the skills' text encoder see it.
      x, y: position [m] in the scene's world frame.
      room: the room it is in (None: any room, nearest waypoint overall).
    """

    name: str
    x: float
    y: float
    room: str | None = None


@dataclasses.dataclass(frozen=True)
class SceneRoom:
    """A room: its name (the room's node id), description and standing poses."""

    name: str
    waypoints: tuple[SceneWaypoint, ...]
    description: str = ""


@dataclasses.dataclass(frozen=True)
class SceneDescription:
    """One sim scene, exported as one floor of a building.

    Attributes:
      name: the floor's node id.
      rooms: the rooms with their waypoints.
      objects: positioned objects (attached to the nearest waypoint within `object_radius`).
      connections: waypoint id pairs ("<room>/<name>") joined across rooms (doorways).
      building: id of the building node (scenes with the same building share it).
      description: free text for the floor node.
      connect_radius: waypoints of the same room closer than this [m] are joined.
      object_radius: an object farther than this [m] from every candidate waypoint is an error.
    """

    name: str
    rooms: tuple[SceneRoom, ...]
    objects: tuple[SceneObject, ...] = ()
    connections: tuple[tuple[str, str], ...] = ()
    building: str = "building"
    description: str = ""
    connect_radius: float = 3.0
    object_radius: float = 2.0

    def __post_init__(self):
        if self.connect_radius <= 0 or self.object_radius <= 0:
            raise ValueError(
                f"SceneDescription {self.name!r}: connect_radius and object_radius must be > 0"
            )
        if not self.rooms:
            raise ValueError(f"SceneDescription {self.name!r} has no rooms")


def _auto_description(room: SceneRoom, objects: Sequence[str]) -> str:
    where = f"in the {room.name.replace('_', ' ')}"
    return f"{where}, next to the {', the '.join(objects)}" if objects else where


def export_scenes(
    scenes: Sequence[SceneDescription], path: str | Path | None = None
) -> dict[str, Any]:
    """The scene-graph JSON object of sim scenes (one floor each).

    Args:
      scenes: scene descriptions; several may share a building.
      path: if given, the JSON is also written there.

    Returns:
      The documented JSON object (validated: building a SceneGraph from it succeeds).
    """
    problems: list[str] = []
    nodes: list[AbstractNode] = []
    waypoints: list[Waypoint] = []
    edges: list[tuple[str, str]] = []
    buildings: list[str] = []
    for scene in scenes:
        if scene.building not in buildings:
            buildings.append(scene.building)
            nodes.append(AbstractNode(scene.building, "building", scene.building.replace("_", " ")))
        nodes.append(
            AbstractNode(
                scene.name, "floor", scene.name.replace("_", " "), scene.description, scene.building
            )
        )
        attached: dict[str, list[str]] = {}
        all_wps = [(r, w) for r in scene.rooms for w in r.waypoints]
        for obj in scene.objects:
            cands = [(r, w) for r, w in all_wps if obj.room is None or r.name == obj.room]
            if not cands:
                problems.append(f"object {obj.name!r} names unknown room {obj.room!r}")
                continue
            r, w = min(cands, key=lambda rw: (rw[1].x - obj.x) ** 2 + (rw[1].y - obj.y) ** 2)
            d = ((w.x - obj.x) ** 2 + (w.y - obj.y) ** 2) ** 0.5
            if d > scene.object_radius:
                problems.append(
                    f"object {obj.name!r} at ({obj.x}, {obj.y}) is {d:.2f} m from the nearest "
                    f"waypoint {r.name}/{w.name} (> object_radius {scene.object_radius})"
                )
                continue
            attached.setdefault(f"{r.name}/{w.name}", []).append(obj.name)
        for room in scene.rooms:
            nodes.append(
                AbstractNode(
                    room.name, "room", room.name.replace("_", " "), room.description, scene.name
                )
            )
            for w in room.waypoints:
                wid = f"{room.name}/{w.name}"
                objs = tuple(dict.fromkeys((*w.objects, *attached.get(wid, ()))))
                desc = w.description or _auto_description(room, objs)
                waypoints.append(Waypoint(wid, room.name, Pose2D(w.x, w.y, w.yaw), desc, objs))
            for i, a in enumerate(room.waypoints):
                for b in room.waypoints[i + 1 :]:
                    if ((a.x - b.x) ** 2 + (a.y - b.y) ** 2) ** 0.5 <= scene.connect_radius:
                        edges.append((f"{room.name}/{a.name}", f"{room.name}/{b.name}"))
        # An explicit connection the radius rule already made (a variant's stance moved within
        # reach, e.g. the door's with its door_x) is the same edge, not a duplicate to refuse.
        by_radius = {frozenset(e) for e in edges}
        edges.extend((a, b) for a, b in scene.connections if frozenset((a, b)) not in by_radius)
    if problems:
        raise SceneGraphError(problems)
    graph = SceneGraph(tuple(nodes), tuple(waypoints), tuple(edges))
    d = graph.to_dict()
    if path is not None:
        Path(path).write_text(json.dumps(d, indent=2) + "\n")
    return d


def from_layout(layout: Mapping[str, Any]) -> SceneDescription:
    """The `SceneDescription` of a sim world's layout JSON.

    Args:
      layout: {"floor", "building", "description", "rooms": [{name, description}], "waypoints":
        [{room, name, x, y, yaw, description?}], "objects": [{name, x, y, room}], "doorways":
        [{waypoints: [a, b]}], "edges": [[a, b]], "connect_radius", "object_radius"?}; other
        keys (the sim's own: bounds, stations, widths) are ignored.

    Raises:
      SceneGraphError: a required key is missing or a waypoint names an unknown room.
    """
    missing = [k for k in ("floor", "rooms", "waypoints") if k not in layout]
    if missing:
        raise SceneGraphError([f"the layout has no {k!r}" for k in missing])
    rooms = {r["name"]: r for r in layout["rooms"]}
    unknown = sorted({w["room"] for w in layout["waypoints"]} - set(rooms))
    if unknown:
        raise SceneGraphError([f"waypoints name unknown rooms {unknown}"])
    by_room: dict[str, list[SceneWaypoint]] = {name: [] for name in rooms}
    for w in layout["waypoints"]:
        by_room[w["room"]].append(
            SceneWaypoint(
                w["name"],
                float(w["x"]),
                float(w["y"]),
                float(w.get("yaw", 0.0)),
                w.get("description", ""),
            )
        )
    connections = [tuple(d["waypoints"]) for d in layout.get("doorways", ())]
    connections += [tuple(e) for e in layout.get("edges", ())]
    return SceneDescription(
        name=layout["floor"],
        building=layout.get("building", "building"),
        description=layout.get("description", ""),
        rooms=tuple(
            SceneRoom(name, tuple(by_room[name]), r.get("description", ""))
            for name, r in rooms.items()
        ),
        objects=tuple(
            SceneObject(o["name"], float(o["x"]), float(o["y"]), o.get("room"))
            for o in layout.get("objects", ())
        ),
        connections=tuple(connections),  # type: ignore[arg-type]
        connect_radius=float(layout.get("connect_radius", 3.0)),
        object_radius=float(layout.get("object_radius", 2.0)),
    )


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m skills.planner.builder LAYOUT.json|- OUT.json`: export a layout's graph."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 2:
        print("usage: python -m skills.planner.builder LAYOUT.json|- OUT.json", file=sys.stderr)
        return 2
    text = sys.stdin.read() if args[0] == "-" else Path(args[0]).read_text()
    export_scenes([from_layout(json.loads(text))], args[1])
    print(f"wrote {args[1]}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
