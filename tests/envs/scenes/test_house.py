"""The house: registration, stations built by their scenes' own builders, step detectors of the
trash and shelf tasks, the shipped graph and model, and reachability of the graph's waypoints.

The model is built once for the module (both tasks share it: the task only picks the target).
"""

import json

import mujoco
import numpy as np
import pytest

from envs import robot
from envs.scenes import SCENES, WORLDS, make_scene
from envs.scenes import house_layout as layout
from envs.scenes.base import place_in_gripper, set_free_pose
from envs.scenes.door_open import DoorOpen
from envs.scenes.house import GRAPH_PATH, STAGES, XML_PATH, House, base_pose, latch
from skills.planner.builder import export_scenes, from_layout
from skills.planner.scene_graph import SceneGraph

ROBOT_HALF_WIDTH = 0.3  # [m] B1 + Z1 seen from above, beside its centre line
WALL_CLEARANCE = 0.6  # [m] paths this far from walls lie in corridors at least 1.2 m wide


@pytest.fixture(scope="module")
def house():
    h = House("trash")
    v = h.sample(0, "id")
    model, data = h.build(v)
    return h, v, model, data


@pytest.fixture(scope="module")
def graph(house):
    h, v, _, _ = house
    return SceneGraph.from_dict(export_scenes([from_layout(h.scene_graph(v))]))


def test_registered_beside_the_skill_scenes():
    assert WORLDS == ("house",)
    assert "house" not in SCENES and len(SCENES) == 6
    assert isinstance(make_scene("house"), House)
    assert make_scene("house", task="shelf").task == "shelf"
    with pytest.raises(ValueError, match="house task must be one of"):
        make_scene("house", task="dishes")
    a, b = House("trash").sample(0, "id"), House("shelf").sample(0, "id")
    assert a.objects == b.objects and a.stances == b.stances  # one model serves both tasks
    assert a.target.startswith("trash_") and b.target.startswith("shelf_")
    assert House().sample(3, "ood") == House().sample(3, "ood") != House().sample(3, "id")


def test_robot_spawns_in_the_hallway(house):
    _, v, model, data = house
    x, y, yaw = base_pose(model, data)
    start = next(s for s in v.stances if s.id == "hallway/start")
    assert (x, y, yaw) == pytest.approx((start.x, start.y, start.yaw), abs=1e-6)
    x0, y0, x1, y1 = layout.ROOMS[0].bounds
    assert layout.ROOMS[0].name == "hallway" and x0 < x < x1 and y0 < y < y1
    idx = robot.RobotIndex.from_model(model)
    np.testing.assert_allclose(data.qpos[idx.leg_qpos], robot.DEFAULT_LEG_POS)


def _fixture_geoms(scene, variant, prefix=""):
    """name -> (pos, size, rgba) of the fixtures the scene's own builder makes for `variant`."""
    spec = mujoco.MjSpec()
    scene._add_fixtures(spec, variant)
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return {
        prefix + m.geom(i).name: (d.geom_xpos[i].copy(), m.geom_size[i].copy(), m.geom_rgba[i])
        for i in range(m.ngeom)
    }


def test_stations_are_the_scenes_own_fixtures_moved_to_their_stance(house):
    h, v, model, data = house
    offsets = {s.station: (s.x, s.y, 0.0) for s in v.stances if s.station}
    sources = {  # station -> (its scene, the name prefix of a second copy)
        "bin": ("trash_pickup", ""),
        "second_bin": ("trash_pickup", "second_"),
        "shelf": ("shelf_rearrange", ""),
        "table": ("tabletop_grasp", ""),
        "door": ("door_open", ""),
        "button": ("button_press", ""),
    }
    checked = 0
    for station, (name, prefix) in sources.items():
        scene = make_scene(name)
        for g_name, (pos, size, rgba) in _fixture_geoms(scene, scene.sample(0), prefix).items():
            g = model.geom(g_name).id
            np.testing.assert_allclose(data.geom_xpos[g], pos + offsets[station], atol=1e-9)
            np.testing.assert_array_equal(model.geom_size[g], size)
            np.testing.assert_array_equal(model.geom_rgba[g], rgba)
            checked += 1
    assert checked > 30
    # The trash lies in front of the hallway's trash stance, as in its scene in front of the robot.
    local = make_scene("trash_pickup").sample(0)
    trash_local = local.obj(local.target).pos
    s = next(s for s in v.stances if s.station == "trash")
    np.testing.assert_allclose(
        v.obj(v.target).pos, (trash_local[0] + s.x, trash_local[1] + s.y, trash_local[2])
    )
    # The door panel fills the east wall's opening; the button post stands against the wall.
    assert v.door.door_x + 0.02 == pytest.approx(layout.EAST_FACE)
    assert v.button.post_x + 0.1 == pytest.approx(layout.EAST_FACE)


def _teleport(model, data, x, y, yaw=0.0):
    a = model.jnt_qposadr[model.joint(robot.ROOT_JOINT).id]
    data.qpos[a : a + 2] = (x, y)
    data.qpos[a + 3 : a + 7] = (np.cos(yaw / 2), 0, 0, np.sin(yaw / 2))
    mujoco.mj_forward(model, data)


def _stance(v, station):
    return next(s for s in v.stances if s.station == station)


def test_trash_steps(house):
    h, v, model, data = house
    h.reset(model, data, v)
    done = (False,) * 4
    assert h.stage_states(model, data, v) == dict.fromkeys(STAGES["trash"], False)
    for _ in range(100):  # settle with the stand-still targets
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos)) and not h.success(model, data, v)
    h.reset(model, data, v)
    s = _stance(v, "trash")
    _teleport(model, data, s.x, s.y)
    done = latch(done, h.stage_states(model, data, v))
    assert done == (True, False, False, False)  # found
    _teleport(model, data, s.x, s.y, yaw=np.pi)
    assert not h.stage_states(model, data, v)["find"]  # behind the robot is not found
    _teleport(model, data, s.x, s.y)
    place_in_gripper(model, data, v.target)
    done = latch(done, h.stage_states(model, data, v))
    assert done == (True, True, False, False)  # picked: held, lifted off the floor
    for station in ("bin", "second_bin"):
        b = _stance(v, station)
        _teleport(model, data, b.x, b.y)
        place_in_gripper(model, data, v.target)
        assert h.stage_states(model, data, v)["carry"], station
    done = latch(done, h.stage_states(model, data, v))
    assert done == (True, True, True, False)
    h.set_success_state(model, data, v)
    done = latch(done, h.stage_states(model, data, v))
    assert done == (True, True, True, True) and h.success(model, data, v)
    # Into the second bin counts too; a place without the steps before it does not latch.
    h.reset(model, data, v)
    o = v.obj(v.target)
    set_free_pose(model, data, o.name, (*v.second_bin.bin_xy, 0.05), o.quat)
    mujoco.mj_forward(model, data)
    assert h.success(model, data, v)
    assert latch((False,) * 4, h.stage_states(model, data, v)) == (False,) * 4


def test_shelf_steps(house):
    _, _, model, data = house
    h = House("shelf")
    v = h.sample(0, "id")
    h.reset(model, data, v)
    assert not any(h.stage_states(model, data, v).values())
    s = _stance(v, "shelf")
    _teleport(model, data, s.x, s.y)
    done = latch((False,) * 3, h.stage_states(model, data, v))
    assert done == (True, False, False)
    place_in_gripper(model, data, v.target)
    done = latch(done, h.stage_states(model, data, v))
    assert done == (True, True, False)
    h.set_success_state(model, data, v)
    assert latch(done, h.stage_states(model, data, v)) == (True,) * 3
    assert v.task_text in h.task_texts(v)


def test_door_and_button_detectors_run_unchanged(house):
    h, v, model, data = house
    h.reset(model, data, v)
    door = DoorOpen()
    assert not door.success(model, data, v.door)
    door.set_success_state(model, data, v.door)
    assert door.success(model, data, v.door)
    h.reset(model, data, v)


def test_shipped_graph_and_model_are_current(house, graph):
    h, v, model, _ = house
    assert json.loads(GRAPH_PATH.read_text()) == graph.to_dict(), (
        "regenerate: see the envs/scenes/house.py docstring"
    )
    shipped = mujoco.MjModel.from_xml_path(str(XML_PATH))
    assert (shipped.ngeom, shipped.nbody, shipped.nq, shipped.nu) == (
        model.ngeom, model.nbody, model.nq, model.nu)  # fmt: skip
    # XML keeps 6 significant digits.
    home = robot.HOME_KEY
    np.testing.assert_allclose(shipped.key(home).qpos, model.key(home).qpos, atol=1e-5)
    np.testing.assert_allclose(shipped.geom_size, model.geom_size, atol=1e-5)
    np.testing.assert_allclose(shipped.geom_pos, model.geom_pos, atol=1e-5)


def test_graph_names_are_the_scenes_id_words(house, graph):
    h, v, _, _ = house
    words = {
        "trash": [o.label for o in v.trash.objects],
        "bin": [v.trash.bin_kind],
        "second_bin": [v.second_bin.bin_kind],
        "shelf": [o.label for o in v.shelf.objects],
        "table": [o.label for o in v.table.objects] + ["table"],
        "toys": [o.label for o in v.toys.objects],
        "door": ["door"],
        "button": ["door button"],
    }
    shelf_v = make_scene("shelf_rearrange").sample(0, "id")
    texts = {  # the skills' own words: their scene's task texts (and the shelf's instruction)
        "shelf": " | ".join(make_scene("shelf_rearrange").task_texts(shelf_v) + (shelf_v.task_text,)),
        "door": " | ".join(make_scene("door_open").task_texts(make_scene("door_open").sample(0))),
        "button": " | ".join(make_scene("button_press").task_texts(
            make_scene("button_press").sample(0))),
        "bin": make_scene("trash_pickup").sample(0).task_text,
    }  # fmt: skip
    texts["second_bin"] = texts["bin"]
    for s in v.stances:
        listed = graph.waypoint(s.id).objects
        if s.station is None:
            assert listed == (), s.id
            continue
        for name in listed:
            assert name in words[s.station] or name in texts.get(s.station, ""), (s.id, name)
        assert set(words[s.station]) <= set(listed) or s.station == "shelf", s.id
    assert {"bottom shelf", "middle shelf"} <= set(graph.waypoint("living_room/shelf").objects)
    assert all("I.D." not in n and n == n.lower() for w in graph.waypoints for n in w.objects)


def _obstacles(model, data):
    """(lo, hi, is_wall) 2-D boxes of everything the robot must not walk through: static and
    hinged fixtures and the movable objects (not the robot, not the floor)."""
    robot_root = model.body(robot.TRUNK_BODY).rootid
    out = []
    for g in range(model.ngeom):
        b = model.geom_bodyid[g]
        if model.geom(g).name == robot.FLOOR_GEOM or model.body_rootid[b] == robot_root:
            continue
        if not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        half = np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_size[g]
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
            half = np.full(3, model.geom_rbound[g])
        c = data.geom_xpos[g]
        name = model.geom(g).name
        out.append((c[:2] - half[:2], c[:2] + half[:2], name.startswith(("wall_", "closet_"))))
    return out


def _clearance(p, boxes):
    """Distance from point p to each box (0 inside)."""
    lo = np.array([b[0] for b in boxes])
    hi = np.array([b[1] for b in boxes])
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return np.linalg.norm(d, axis=1)


def test_waypoints_are_reachable_along_clear_straight_lines(house, graph):
    h, v, model, data = house
    h.reset(model, data, v)
    boxes = _obstacles(model, data)
    walls = np.array([b[2] for b in boxes])
    assert walls.sum() > 10 and (~walls).sum() > 20
    for a, b in graph.edges:
        pa, pb = graph.waypoint(a).pose, graph.waypoint(b).pose
        n = max(2, int(np.hypot(pb.x - pa.x, pb.y - pa.y) / 0.02))
        for t in np.linspace(0.0, 1.0, n):
            p = np.array([pa.x + t * (pb.x - pa.x), pa.y + t * (pb.y - pa.y)])
            c = _clearance(p, boxes)
            assert c[walls].min() >= WALL_CLEARANCE - 1e-9, (a, b, p, "wall")
            assert c[~walls].min() >= ROBOT_HALF_WIDTH, (a, b, p, "furniture or object")
    # Every waypoint is reached from the spawn along edges.
    for w in graph.waypoints:
        assert graph.shortest_path("hallway/start", w.id)[-1] == w.id


def test_doorways_and_corridors_are_wide_enough(house):
    h, v, model, data = house
    walls = [b for b in _obstacles(model, data) if b[2]]
    for d in layout.DOORWAYS:
        assert d.width >= 1.0
        # The wall really is open over the doorway's width, at its line.
        for x in np.linspace(d.x_span[0] + 0.01, d.x_span[1] - 0.01, 20):
            assert _clearance(np.array([x, d.y]), walls).min() > 0.0, (d.rooms, x)
    for r in layout.ROOMS:
        x0, y0, x1, y1 = r.bounds
        assert min(x1 - x0, y1 - y0) >= 1.2, r.name


@pytest.mark.parametrize("split", ["id", "ood"])
def test_every_variant_fits_its_rooms(split):
    """Without building: the door opening stays in the hallway's east wall and every object
    lies in its station's room, for both samplers (the layout is fixed, the scenes vary)."""
    rooms = {r.name: r.bounds for r in layout.ROOMS}
    h = House()
    for seed in range(8):
        v = h.sample(seed, split)
        lo, hi = h.door_span(v)
        assert rooms["hallway"][1] < lo < hi < rooms["hallway"][3], (seed, lo, hi)
        room_of = {s.station: s.room for s in v.stances if s.station}
        for station, items in h.listed(v).items():
            x0, y0, x1, y1 = rooms[room_of[station]]
            for name, (x, y) in items:
                assert x0 < x < x1 and y0 < y < y1, (seed, station, name, x, y)


def _touching(model, data):
    """Names of the non-robot geoms (other than the floor) the robot touches."""
    robot_root = model.body(robot.TRUNK_BODY).rootid
    floor = model.geom(robot.FLOOR_GEOM).id
    out = set()
    for c in data.contact[: data.ncon]:
        ours = [model.body_rootid[model.geom_bodyid[g]] == robot_root for g in (c.geom1, c.geom2)]
        if any(ours) and not all(ours) and floor not in (c.geom1, c.geom2):
            out.add(model.geom(c.geom2 if ours[0] else c.geom1).name)
    return out


def test_the_robot_stands_at_every_waypoint_as_in_its_scene(house):
    """Standing at a waypoint, the robot touches only what its station's own scene has it touch
    at the start (nothing: every scene keeps its fixtures clear of the settling robot), and
    nothing elsewhere."""
    h, v, model, data = house
    sources = {"trash": "trash_pickup", "bin": "trash_pickup", "second_bin": "trash_pickup",
               "shelf": "shelf_rearrange", "table": "tabletop_grasp", "toys": "ground_grasp",
               "door": "door_open", "button": "button_press"}  # fmt: skip
    expected = {}
    for station, name in sources.items():
        scene = make_scene(name)
        expected[station] = _touching(*scene.build(scene.sample(0)))
    assert expected["door"] == set() == expected["button"]
    for s in v.stances:
        h.reset(model, data, v)
        _teleport(model, data, s.x, s.y, s.yaw)
        assert _touching(model, data) == expected.get(s.station, set()), s.id
    h.reset(model, data, v)


@pytest.mark.parametrize("split", ["id", "ood"])
def test_every_house_variant_gives_a_valid_graph(split):
    """Stances move with their station's variant (the door's with door_x): an explicit edge the
    radius rule also makes is one edge, so no seed's graph is refused."""
    for task in ("trash", "shelf"):
        h = House(task)
        for seed in range(30):
            g = SceneGraph.from_dict(
                export_scenes([from_layout(h.scene_graph(h.sample(seed, split)))])
            )
            assert len(g.edges) == len({frozenset(e) for e in g.edges}), (task, seed)
