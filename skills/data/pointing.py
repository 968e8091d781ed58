"""Where the task's target is in each camera image: the pointing head's training signal.

The localisation head (`ACTConfig.target_weight`) is taught the target's 3-D position from the
encoder's state token; the pointing head (`ACTConfig.point_weight`) is taught *which image token*
shows the target, per camera: the grounding of the object words in the image, supervised densely
from the simulator, where the policy's own tokens carry it. Both are training-only: the deployed
chunk never reads them, so deploy needs no simulator state.

A frame's label is the target's spawn position (`skills.data.privileged.spawn_position`, the
scene rebuilt from the episode's seed) projected into each camera at the frame's recorded robot
pose (MuJoCo's pinhole camera: `fovy`, square pixels, row 0 at the top as `CameraRenderer`
renders). There is no label (-1) where the point is behind the camera or outside the image, and
from the first close of the gripper on (the object then moves with the hand). Occlusion is not
modelled: a token behind the arm still names the target's direction.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from envs import robot
from envs.render import CameraConfig
from skills.data.episodes import EpisodeData
from skills.data.privileged import episode_scene, target_position
from wbc.command import GRIPPER_CLOSED

CAMERAS = dict(CameraConfig().cameras)  # data name -> MJCF camera, as the demos were rendered


def project(model: mujoco.MjModel, data: mujoco.MjData, camera: int, point) -> np.ndarray:
    """(row, col) of a world point in the camera's image, as fractions of its height and width
    ([0, 1) inside the image; NaN behind the camera). Needs the camera pose of `data`
    (`mj_kinematics` + `mj_camlight`, or `mj_forward`)."""
    rel = np.asarray(point, np.float64) - data.cam_xpos[camera]
    x, y, z = data.cam_xmat[camera].reshape(3, 3).T @ rel  # camera frame: looks along -z, y up
    if z >= 0.0:
        return np.full(2, np.nan)
    f = 0.5 / math.tan(math.radians(model.cam_fovy[camera]) / 2)  # per unit of image height
    return np.array([0.5 - f * y / -z, 0.5 + f * x / -z])


def target_pixels(
    episodes: Sequence[EpisodeData], cameras: Sequence[str] = ("head", "wrist")
) -> np.ndarray:
    """(N, n_cam, 2) float32: each frame's target (row, col) fraction in each camera, all
    episodes' frames concatenated; NaN where out of view or from the first close on.

    Raises:
      ValueError: an unknown camera, an episode without task or seed, or of another qpos width.
    """
    from wbc.teleop.rollout import robot_state_index

    unknown = [c for c in cameras if c not in CAMERAS]
    if unknown:
        raise ValueError(f"pointing labels: unknown camera(s) {unknown}; known {sorted(CAMERAS)}")
    out, scenes = [], {}
    for i, ep in enumerate(episodes):
        scene = episode_scene(ep, i, "pointing labels", scenes)
        if ep.qpos.shape[1] < robot.RECORDED_QPOS:
            raise ValueError(
                f"pointing labels: episode {i} has qpos width {ep.qpos.shape[1]}, expected at "
                f"least our robot's {robot.RECORDED_QPOS}"
            )
        variant = scene.sample(int(ep.seed), ep.split)
        model, data = scene.build(variant)
        point = target_position(model, data, variant)
        qi, _ = robot_state_index(model)
        cams = [model.camera(CAMERAS[c]).id for c in cameras]
        closed = np.flatnonzero(np.asarray(ep.action)[:, -1] >= GRIPPER_CLOSED)
        first_close = int(closed[0]) if len(closed) else ep.length
        px = np.full((ep.length, len(cams), 2), np.nan, np.float32)
        for t in range(first_close):
            data.qpos[qi] = ep.qpos[t, : robot.RECORDED_QPOS]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            for j, cam in enumerate(cams):
                rc = project(model, data, cam, point)
                if np.all((rc >= 0.0) & (rc < 1.0)):
                    px[t, j] = rc
        out.append(px)
    return np.concatenate(out) if out else np.zeros((0, len(cameras), 2), np.float32)


def pixel_tokens(pixels: np.ndarray, grid: tuple[int, int]) -> np.ndarray:
    """(N, n_cam) int32: the row-major index of the (gh, gw) image token holding each (row, col)
    fraction of `target_pixels`; -1 where there is none."""
    gh, gw = grid
    px = np.asarray(pixels, np.float64)
    ok = np.all(np.isfinite(px), axis=-1)
    rows = np.clip(np.floor(np.nan_to_num(px[..., 0]) * gh), 0, gh - 1).astype(np.int32)
    cols = np.clip(np.floor(np.nan_to_num(px[..., 1]) * gw), 0, gw - 1).astype(np.int32)
    return np.where(ok, rows * gw + cols, -1).astype(np.int32)
