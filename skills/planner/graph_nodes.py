"""Scene-graph elements (abstract nodes, waypoints) and `validate`, the rules a graph of them obeys.

`SceneGraph` (in `scene_graph`) runs `validate` on construction; builders and readers that assemble
nodes before a graph exists use it to report every problem at once.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence

from skills.interface import Pose2D

# Abstract levels, top to bottom. A child's level must be strictly below its parent's.
LEVELS = ("building", "floor", "room")


class SceneGraphError(ValueError):
    """A scene graph (or its JSON) is malformed; `problems` lists each issue."""

    def __init__(self, problems: Sequence[str]):
        self.problems = tuple(problems)
        super().__init__("invalid scene graph:\n" + "\n".join(f"  - {p}" for p in self.problems))


@dataclasses.dataclass(frozen=True)
class AbstractNode:
    """A building, floor or room.

    Attributes:
      id: unique id across nodes and waypoints.
      level: one of LEVELS.
      name: short name used in prompts ("hallway").
      description: free text (what the area is, what is there).
      parent: id of the enclosing abstract node, None for a top-level node.
    """

    id: str
    level: str
    name: str
    description: str = ""
    parent: str | None = None


@dataclasses.dataclass(frozen=True)
class Waypoint:
    """A pose-level node: where the robot stands to act.

    Attributes:
      id: unique id across nodes and waypoints.
      parent: id of the enclosing abstract node (usually a room).
      pose: base pose to stand at (heading faces what is to be manipulated).
      description: free text (a vision-language model's caption during initial mapping).
      objects: object names visible / reachable from this pose.
    """

    id: str
    parent: str
    pose: Pose2D
    description: str = ""
    objects: tuple[str, ...] = ()


def validate(
    nodes: Iterable[AbstractNode], waypoints: Iterable[Waypoint], edges: Iterable[tuple[str, str]]
) -> list[str]:
    """Every problem of a graph, as messages (empty if valid)."""
    nodes, waypoints, edges = tuple(nodes), tuple(waypoints), tuple(edges)
    problems: list[str] = []
    seen: dict[str, str] = {}
    for kind, n in [("node", n) for n in nodes] + [("waypoint", w) for w in waypoints]:
        if not n.id:
            problems.append(f"a {kind} has an empty id")
        elif n.id in seen:
            problems.append(f"duplicate id {n.id!r} (a {seen[n.id]} and a {kind})")
        else:
            seen[n.id] = kind
    level_of = {n.id: n.level for n in nodes}
    for n in nodes:
        if n.level not in LEVELS:
            problems.append(f"node {n.id!r} has unknown level {n.level!r}; levels are {LEVELS}")
        if n.parent is None:
            continue
        if n.parent not in seen:
            problems.append(f"node {n.id!r} has unknown parent {n.parent!r}")
        elif n.parent not in level_of:
            problems.append(f"node {n.id!r} has a waypoint ({n.parent!r}) as parent")
        elif (
            n.level in LEVELS
            and level_of[n.parent] in LEVELS
            and LEVELS.index(level_of[n.parent]) >= LEVELS.index(n.level)
        ):
            problems.append(
                f"node {n.id!r} ({n.level}) cannot be inside {n.parent!r} ({level_of[n.parent]})"
            )
    for w in waypoints:
        if w.parent not in seen:
            problems.append(f"waypoint {w.id!r} has unknown parent {w.parent!r}")
        elif w.parent not in level_of:
            problems.append(f"waypoint {w.id!r} has a waypoint ({w.parent!r}) as parent")
    has_wp: set[str] = set()
    parent_of = {n.id: n.parent for n in nodes}
    for w in waypoints:
        p: str | None = w.parent
        hops = 0
        while p is not None and p not in has_wp and hops <= len(nodes):
            has_wp.add(p)
            p, hops = parent_of.get(p), hops + 1
    for n in nodes:
        if n.id not in has_wp:
            problems.append(
                f"{n.level} {n.id!r} has no waypoints below it (nothing to navigate to)"
            )
    if not waypoints:
        problems.append("the graph has no waypoints")
    wp_ids = {w.id for w in waypoints}
    seen_edges: set[frozenset[str]] = set()
    adj: dict[str, set[str]] = {w: set() for w in wp_ids}
    for i, (a, b) in enumerate(edges):
        bad = False
        for x in (a, b):
            if x not in seen:
                problems.append(f"edge {i} ({a!r}, {b!r}) names unknown node {x!r}")
                bad = True
            elif x not in wp_ids:
                problems.append(
                    f"edge {i} ({a!r}, {b!r}): {x!r} is a {level_of[x]}; edges join waypoints"
                )
                bad = True
        if a == b:
            problems.append(f"edge {i} joins {a!r} to itself")
            bad = True
        key = frozenset((a, b))
        if key in seen_edges and not bad:
            problems.append(f"edge {i} ({a!r}, {b!r}) is a duplicate")
        seen_edges.add(key)
        if not bad:
            adj[a].add(b)
            adj[b].add(a)
    if waypoints and not problems:
        start = waypoints[0].id
        reached = {start}
        stack = [start]
        while stack:
            for v in adj[stack.pop()]:
                if v not in reached:
                    reached.add(v)
                    stack.append(v)
        lost = [w.id for w in waypoints if w.id not in reached]
        if lost:
            problems.append(
                f"waypoints {lost} are disconnected from {start!r} (no path along edges)"
            )
    return problems
