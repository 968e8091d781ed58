"""Every registered scene: loads, renders both cameras at the requested size, its success
detector fires on a hand-made success state and not on the initial (or settled) state, and its
I.D. and O.O.D. samplers differ."""

import json

import mujoco
import numpy as np
import pytest

from envs import robot
from envs.render import CameraConfig, CameraRenderer
from envs.scenes import SCENES, make_scene


def test_registry_has_the_papers_skills():
    assert set(SCENES) == {
        "tabletop_grasp", "button_press", "ground_grasp", "door_open", "shelf_rearrange", "trash_pickup",
    }  # fmt: skip
    with pytest.raises(ValueError, match="unknown scene"):
        make_scene("juggling")
    with pytest.raises(ValueError, match="split"):
        make_scene("tabletop_grasp").sample(0, "test")


@pytest.mark.parametrize("name", SCENES)
@pytest.mark.parametrize("split", ["id", "ood"])
def test_scene_success_detector(name, split):
    scene = make_scene(name)
    for seed in range(3):
        v = scene.sample(seed, split)
        model, data = scene.build(v)
        assert not scene.success(model, data, v), "success on the initial state"
        for _ in range(50):  # settle under gravity with the stand-still targets
            mujoco.mj_step(model, data)
        assert np.all(np.isfinite(data.qpos))
        assert not scene.success(model, data, v), "success after settling"
        scene.reset(model, data, v)
        scene.set_success_state(model, data, v)
        assert scene.success(model, data, v), "no success on the hand-made success state"
        json.dumps(scene.scene_graph(v))  # JSON-able
        texts = scene.task_texts(v)  # the planner's object words, each named in the instruction
        assert texts and all(t and t in v.task_text for t in texts), (texts, v.task_text)


@pytest.mark.parametrize("name", SCENES)
def test_scene_renders_both_cameras(name):
    scene = make_scene(name)
    v = scene.sample(0, "id")
    model, data = scene.build(v)
    cfg = CameraConfig(width=96, height=64, depth=True)
    with CameraRenderer(model, cfg) as r:
        rgb, depth = r.render(data)
    assert set(rgb) == {"head", "wrist"} and set(depth) == {"head", "wrist"}
    for cam in rgb:
        assert rgb[cam].shape == (64, 96, 3) and rgb[cam].dtype == np.uint8
        assert rgb[cam].std() > 3, f"{cam} image is flat"
        assert depth[cam].shape == (64, 96) and 0.0 < depth[cam].min() < depth[cam].max() < 20.0


@pytest.mark.parametrize("name", SCENES)
def test_id_and_ood_samplers_differ(name):
    scene = make_scene(name)
    ids = [scene.sample(s, "id") for s in range(8)]
    oods = [scene.sample(s, "ood") for s in range(8)]
    assert scene.sample(3, "id") == ids[3]  # deterministic
    # Background / lighting always differ in distribution.
    id_walls = {v.appearance.wall_rgb1 for v in ids}
    ood_walls = {v.appearance.wall_rgb1 for v in oods}
    assert not id_walls & ood_walls
    id_light = np.array([v.appearance.light_dir for v in ids])
    ood_light = np.array([v.appearance.light_dir for v in oods])
    assert np.abs(id_light[:, 2]).min() > np.abs(ood_light[:, 2]).max()  # overhead vs low light
    # Object sets (labels) do not overlap where the scene has objects.
    id_labels = {o.label for v in ids for o in v.objects}
    ood_labels = {o.label for v in oods for o in v.objects}
    assert not id_labels & ood_labels
    # Something about the placement / fixture changes too.
    assert ids[0] != oods[0]


def test_scene_model_has_robot_and_home_key():
    scene = make_scene("tabletop_grasp")
    model, data = scene.build(scene.sample(0, "id"))
    assert model.key(robot.HOME_KEY).qpos.shape == (model.nq,)
    idx = robot.RobotIndex.from_model(model)
    np.testing.assert_allclose(data.qpos[idx.leg_qpos], robot.DEFAULT_LEG_POS)
    # Movable objects use primitives the MJX collider supports (no cylinders / ellipsoids).
    for g in range(model.ngeom):
        if model.geom_contype[g] or model.geom_conaffinity[g]:
            assert model.geom_type[g] not in (
                mujoco.mjtGeom.mjGEOM_CYLINDER,
                mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            )


def test_button_plates_lie_beyond_the_resting_finger_tips():
    """No sampled plate sits within REST_CLEARANCE of where the settling robot's tips reach."""
    from envs.scenes.button_press import REST_CLEARANCE, REST_FRONT_X

    scene = make_scene("button_press")
    for split in ("id", "ood"):
        gaps = [scene.sample(s, split).face_x - REST_FRONT_X for s in range(500)]
        assert min(gaps) >= REST_CLEARANCE - 1e-9, (split, min(gaps))
    ood = [scene.sample(s, "ood").face_x for s in range(500)]
    ind = [scene.sample(s, "id").face_x for s in range(500)]
    assert max(ood) > max(ind) + 0.03  # O.O.D. plates also lie further than any shown


def test_door_panels_lie_beyond_the_resting_finger_tips():
    """A nearer panel is pushed open by the settling robot before the skill acts."""
    from envs.scenes.button_press import REST_CLEARANCE, REST_FRONT_X

    scene = make_scene("door_open")
    faces = {
        split: [scene.sample(s, split).handle_face_x for s in range(500)] for split in ("id", "ood")
    }
    for split, xs in faces.items():
        assert min(xs) - REST_FRONT_X >= REST_CLEARANCE - 1e-9, (split, min(xs))
    assert max(faces["ood"]) > max(faces["id"]) + 0.03  # O.O.D. doors also stand further
