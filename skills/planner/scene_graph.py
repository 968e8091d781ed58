"""The hierarchical scene graph the planner searches.

Abstract nodes (building -> floor -> room) sit over pose-level waypoints: where the robot stands to
act, each with a pose (x, y, yaw), a free-text description and an object list. Edges join physically
adjacent waypoints; navigation follows them. The JSON format is documented in docs/SCENE_GRAPH.md;
`SceneGraph.from_dict` / `to_dict` are its reader and writer, and construction validates the graph
(duplicate ids, unknown parents or edge endpoints, edges on abstract nodes, disconnected waypoints),
raising `SceneGraphError` that lists every problem found.
"""

from __future__ import annotations

import dataclasses
import functools
import heapq
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from skills.interface import Pose2D
from skills.planner.graph_nodes import AbstractNode, SceneGraphError, Waypoint, validate

FORMAT = "wildlma-scene-graph"
VERSION = 1


@dataclasses.dataclass(frozen=True)
class NodeView:
    """What a node scorer sees of a candidate node.

    Attributes:
      id: node id.
      level: "building" | "floor" | "room" | "waypoint".
      name: short name.
      description: free text.
      objects: the waypoint's objects, or for abstract nodes the objects of all waypoints below.
    """

    id: str
    level: str
    name: str
    description: str
    objects: tuple[str, ...]

    def text(self) -> str:
        """One sentence for embedding or prompting."""
        parts = [f"{self.name}." if self.name else ""]
        if self.description:
            parts.append(self.description.rstrip(".") + ".")
        if self.objects:
            parts.append("Objects: " + ", ".join(self.objects) + ".")
        return " ".join(p for p in parts if p)


@dataclasses.dataclass(frozen=True)
class SceneGraph:
    """Abstract nodes, waypoints and undirected waypoint edges; validated on construction."""

    nodes: tuple[AbstractNode, ...]
    waypoints: tuple[Waypoint, ...]
    edges: tuple[tuple[str, str], ...]

    def __post_init__(self):
        object.__setattr__(self, "nodes", tuple(self.nodes))
        object.__setattr__(self, "waypoints", tuple(self.waypoints))
        object.__setattr__(self, "edges", tuple(tuple(e) for e in self.edges))
        problems = validate(self.nodes, self.waypoints, self.edges)
        if problems:
            raise SceneGraphError(problems)

    # ---- lookup -------------------------------------------------------------------------------

    @functools.cached_property
    def _by_id(self) -> dict[str, AbstractNode | Waypoint]:
        return {n.id: n for n in (*self.nodes, *self.waypoints)}

    @functools.cached_property
    def _children(self) -> dict[str | None, tuple[str, ...]]:
        kids: dict[str | None, list[str]] = {None: []}
        for n in (*self.nodes, *self.waypoints):
            kids.setdefault(n.parent, []).append(n.id)
        return {k: tuple(v) for k, v in kids.items()}

    @functools.cached_property
    def _adjacency(self) -> dict[str, tuple[str, ...]]:
        adj: dict[str, list[str]] = {w.id: [] for w in self.waypoints}
        for a, b in self.edges:
            adj[a].append(b)
            adj[b].append(a)
        return {k: tuple(v) for k, v in adj.items()}

    def __contains__(self, node_id: object) -> bool:
        return node_id in self._by_id

    def node(self, node_id: str) -> AbstractNode | Waypoint:
        """The node or waypoint `node_id`; unknown ids raise KeyError."""
        try:
            return self._by_id[node_id]
        except KeyError:
            raise KeyError(f"unknown scene-graph node {node_id!r}") from None

    def waypoint(self, node_id: str) -> Waypoint:
        """The waypoint `node_id`; abstract or unknown ids raise KeyError."""
        n = self.node(node_id)
        if not isinstance(n, Waypoint):
            raise KeyError(f"{node_id!r} is a {n.level}, not a waypoint")
        return n

    def is_waypoint(self, node_id: str) -> bool:
        return isinstance(self._by_id.get(node_id), Waypoint)

    def roots(self) -> tuple[str, ...]:
        """Top-level node ids, in file order."""
        return self._children[None]

    def children(self, node_id: str) -> tuple[str, ...]:
        """Ids directly below `node_id` (abstract nodes and waypoints), in file order."""
        self.node(node_id)
        return self._children.get(node_id, ())

    def ancestors(self, node_id: str) -> tuple[str, ...]:
        """Ids from the top-level node down to the parent of `node_id`."""
        out: list[str] = []
        p = self.node(node_id).parent
        while p is not None:
            out.append(p)
            p = self.node(p).parent
        return tuple(reversed(out))

    def waypoints_under(self, node_id: str) -> tuple[str, ...]:
        """Waypoint ids in the subtree of `node_id` (itself if it is a waypoint)."""
        if self.is_waypoint(node_id):
            return (node_id,)
        return tuple(w for c in self.children(node_id) for w in self.waypoints_under(c))

    def neighbors(self, waypoint_id: str) -> tuple[str, ...]:
        self.waypoint(waypoint_id)
        return self._adjacency[waypoint_id]

    def view(self, node_id: str) -> NodeView:
        """The scorer's view of a node (abstract nodes list the objects of the waypoints below)."""
        n = self.node(node_id)
        if isinstance(n, Waypoint):
            room = self.node(n.parent)
            name = f"{room.name} waypoint {n.id.rsplit('/', 1)[-1]}"
            return NodeView(n.id, "waypoint", name, n.description, n.objects)
        objects: dict[str, None] = {}
        for w in self.waypoints_under(node_id):
            objects.update(dict.fromkeys(self.waypoint(w).objects))
        return NodeView(n.id, n.level, n.name, n.description, tuple(objects))

    def nearest_waypoint(self, pose: Pose2D) -> str:
        """The waypoint whose position is closest to `pose`."""
        return min(self.waypoints, key=lambda w: w.pose.distance(pose)).id

    def shortest_path(self, start: str, goal: str) -> tuple[str, ...]:
        """Waypoint ids from `start` to `goal` along edges, shortest in Euclidean length.

        Returns:
          (start, ..., goal); (start,) when start == goal.
        """
        self.waypoint(start)
        self.waypoint(goal)
        dist = {start: 0.0}
        prev: dict[str, str] = {}
        heap = [(0.0, start)]
        while heap:
            d, u = heapq.heappop(heap)
            if u == goal:
                break
            if d > dist[u]:
                continue
            pu = self.waypoint(u).pose
            for v in self._adjacency[u]:
                nd = d + pu.distance(self.waypoint(v).pose)
                if nd < dist.get(v, math.inf):
                    dist[v], prev[v] = nd, u
                    heapq.heappush(heap, (nd, v))
        if goal not in dist:  # unreachable only if validation was bypassed
            raise SceneGraphError([f"no path from {start!r} to {goal!r}"])
        path = [goal]
        while path[-1] != start:
            path.append(prev[path[-1]])
        return tuple(reversed(path))

    # ---- JSON ---------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The documented JSON object (docs/SCENE_GRAPH.md)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "nodes": [
                {
                    "id": n.id,
                    "level": n.level,
                    "name": n.name,
                    "description": n.description,
                    "parent": n.parent,
                }
                for n in self.nodes
            ],
            "waypoints": [
                {
                    "id": w.id,
                    "parent": w.parent,
                    "pose": {"x": w.pose.x, "y": w.pose.y, "yaw": w.pose.yaw},
                    "description": w.description,
                    "objects": list(w.objects),
                }
                for w in self.waypoints
            ],
            "edges": [list(e) for e in self.edges],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SceneGraph:
        """Parse the JSON object; format errors and graph errors both raise SceneGraphError."""
        problems: list[str] = []
        if not isinstance(d, Mapping):
            raise SceneGraphError([f"top level must be a JSON object, got {type(d).__name__}"])
        if d.get("format") != FORMAT:
            problems.append(f"'format' must be {FORMAT!r}, got {d.get('format')!r}")
        if d.get("version") != VERSION:
            problems.append(f"'version' must be {VERSION}, got {d.get('version')!r}")
        nodes = [_parse_node(i, n, problems) for i, n in enumerate(_list(d, "nodes", problems))]
        wps = [_parse_wp(i, w, problems) for i, w in enumerate(_list(d, "waypoints", problems))]
        edges = []
        for i, e in enumerate(_list(d, "edges", problems)):
            if isinstance(e, list | tuple) and len(e) == 2 and all(isinstance(x, str) for x in e):
                edges.append((e[0], e[1]))
            else:
                problems.append(f"edges[{i}] must be a pair of node ids, got {e!r}")
        if problems:
            raise SceneGraphError(problems)
        return cls(tuple(nodes), tuple(wps), tuple(edges))  # type: ignore[arg-type]

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2) + "\n"

    @classmethod
    def from_json(cls, text: str) -> SceneGraph:
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise SceneGraphError([f"not valid JSON: {e}"]) from None
        return cls.from_dict(d)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_json())

    @classmethod
    def load(cls, path: str | Path) -> SceneGraph:
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"scene graph file {p} does not exist")
        try:
            return cls.from_json(p.read_text())
        except SceneGraphError as e:
            raise SceneGraphError([f"{p}: {q}" for q in e.problems]) from None


def _list(d: Mapping[str, Any], key: str, problems: list[str]) -> list[Any]:
    v = d.get(key)
    if not isinstance(v, list):
        problems.append(f"{key!r} must be a list, got {type(v).__name__}")
        return []
    return v


def _str(where: str, v: Any, problems: list[str], *, optional: bool = False) -> str | None:
    if optional and v is None:
        return None
    if not isinstance(v, str):
        problems.append(f"{where} must be a string, got {v!r}")
        return ""
    return v


def _is_object(where: str, v: Any, keys: tuple[str, ...], problems: list[str]) -> bool:
    """Whether `v` is a JSON object; records that it is not, and each key outside `keys`."""
    if not isinstance(v, Mapping):
        problems.append(f"{where} must be an object")
        return False
    problems.extend(f"{where} has unknown key {k!r}" for k in v if k not in keys)
    return True


def _parse_node(i: int, n: Any, problems: list[str]) -> AbstractNode | None:
    if not _is_object(f"nodes[{i}]", n, ("id", "level", "name", "description", "parent"), problems):
        return None
    return AbstractNode(
        id=_str(f"nodes[{i}].id", n.get("id"), problems) or "",
        level=_str(f"nodes[{i}].level", n.get("level"), problems) or "",
        name=_str(f"nodes[{i}].name", n.get("name", n.get("id")), problems) or "",
        description=_str(f"nodes[{i}].description", n.get("description", ""), problems) or "",
        parent=_str(f"nodes[{i}].parent", n.get("parent"), problems, optional=True),
    )


def _parse_wp(i: int, w: Any, problems: list[str]) -> Waypoint | None:
    keys = ("id", "parent", "pose", "description", "objects")
    if not _is_object(f"waypoints[{i}]", w, keys, problems):
        return None
    pose = Pose2D(0.0, 0.0, 0.0)
    p = w.get("pose")
    if not isinstance(p, Mapping) or set(p) != {"x", "y", "yaw"}:
        problems.append(f"waypoints[{i}].pose must be an object with keys x, y, yaw, got {p!r}")
    else:
        try:
            pose = Pose2D(p["x"], p["y"], p["yaw"])
        except ValueError as e:
            problems.append(f"waypoints[{i}].pose: {e}")
    objects = w.get("objects", [])
    if not isinstance(objects, list) or not all(isinstance(o, str) for o in objects):
        problems.append(f"waypoints[{i}].objects must be a list of strings, got {objects!r}")
        objects = []
    return Waypoint(
        id=_str(f"waypoints[{i}].id", w.get("id"), problems) or "",
        parent=_str(f"waypoints[{i}].parent", w.get("parent"), problems) or "",
        pose=pose,
        description=_str(f"waypoints[{i}].description", w.get("description", ""), problems) or "",
        objects=tuple(objects),
    )
