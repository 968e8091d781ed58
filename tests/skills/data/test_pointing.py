"""The pointing head's labels: the target projected into each camera at each recorded pose."""

import mujoco
import numpy as np
import pytest

from skills.data.episodes import EpisodeData
from skills.data.pointing import CAMERAS, pixel_tokens, project, target_pixels
from skills.data.privileged import target_position
from wbc.teleop.rollout import robot_state_index


@pytest.fixture(scope="module")
def tabletop():
    from envs.scenes import make_scene

    scene = make_scene("tabletop_grasp")
    variant = scene.sample(0, "id")
    model, data = scene.build(variant)
    mujoco.mj_forward(model, data)
    return scene, variant, model, data


def test_the_projection_lands_on_the_rendered_object(tabletop):
    from envs.render import ensure_headless_gl

    _, variant, model, data = tabletop
    ensure_headless_gl()
    cam = model.camera(CAMERAS["head"]).id
    rc = project(model, data, cam, target_position(model, data, variant))
    with mujoco.Renderer(model, 96, 96) as r:
        r.enable_segmentation_rendering()
        r.update_scene(data, camera=cam)
        seg = r.render()
    geoms = np.flatnonzero(model.geom_bodyid == model.body(variant.target).id)
    mask = np.isin(seg[..., 0], geoms) & (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM))
    rows, cols = np.nonzero(mask)
    assert len(rows) > 20  # the head camera sees the table's target at the start
    np.testing.assert_allclose(rc, [rows.mean() / 96, cols.mean() / 96], atol=0.02)
    # Behind the camera: no pixel.
    behind = data.cam_xpos[cam] + data.cam_xmat[cam].reshape(3, 3)[:, 2]  # along +z, backwards
    assert np.all(np.isnan(project(model, data, cam, behind)))


def _episode(model, data, variant, n=6, close_at=4):
    qi, _ = robot_state_index(model)
    qpos = np.repeat(data.qpos[qi][None].astype(np.float32), n, axis=0)
    action = np.zeros((n, 11), np.float32)
    action[close_at:, -1] = 1.0
    return EpisodeData(qpos=qpos, qvel=np.zeros((n, 0), np.float32), images={}, action=action,
                       task="tabletop_grasp", split="id", seed=int(variant.seed))  # fmt: skip


def test_labels_stop_at_the_first_close_and_outside_the_view(tabletop):
    _, variant, model, data = tabletop
    px = target_pixels([_episode(model, data, variant)], ("head", "wrist"))
    assert px.shape == (6, 2, 2)
    cam = model.camera(CAMERAS["head"]).id
    expected = project(model, data, cam, target_position(model, data, variant))
    np.testing.assert_allclose(px[:4, 0], np.broadcast_to(expected, (4, 2)), atol=1e-5)
    assert np.all(np.isnan(px[4:]))  # from the first close on
    assert np.all(np.isnan(px[:, 1]))  # the resting wrist camera looks past the table
    tokens = pixel_tokens(px, (4, 4))
    row, col = int(expected[0] * 4), int(expected[1] * 4)
    np.testing.assert_array_equal(tokens[:, 0], [row * 4 + col] * 4 + [-1, -1])
    assert np.all(tokens[:, 1] == -1)


def test_pixel_tokens_are_row_major_and_clip_the_edge():
    px = np.array([[[0.0, 0.0], [0.99, 0.99]], [[0.5, 0.26], [np.nan, np.nan]]], np.float32)
    np.testing.assert_array_equal(pixel_tokens(px, (2, 4)), [[0, 7], [5, -1]])


def test_bad_episodes_are_named(tabletop):
    _, variant, model, data = tabletop
    ep = _episode(model, data, variant)
    with pytest.raises(ValueError, match="unknown camera"):
        target_pixels([ep], ("left",))
    import dataclasses

    with pytest.raises(ValueError, match="episode 0 has no task/seed"):
        target_pixels([dataclasses.replace(ep, seed=-1)])
    with pytest.raises(ValueError, match="qpos width 5"):
        target_pixels([dataclasses.replace(ep, qpos=ep.qpos[:, :5])])
