"""Synthetic demos: a learnable toy 'reach the object' dataset for smoke runs and tests."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from envs import robot
from skills.data.episodes import CAMERAS, EpisodeData, write_episode

_SYNTH_OBJECTS = (("red ball", (230, 40, 40)), ("blue box", (40, 60, 230)))


def make_synthetic_episode(
    seed: int,
    *,
    length: int = 40,
    image_hw: tuple[int, int] = (32, 32),
    cameras: Sequence[str] = CAMERAS,
    fps: float = 25.0,
) -> EpisodeData:
    """A toy 'reach the object' demo that an image-conditioned policy can learn.

    A coloured square sits at a random spot; the arm's qpos moves to it over the episode; the action
    is a WBC command whose EE target is the object position and whose twist is the remaining offset;
    the gripper closes over the last quarter. The object's position is visible only in the images
    (the head camera sees it at its position, the wrist camera sees the remaining offset), so the
    policy must use them. qpos has our robot's recorded layout (`envs.robot.RECORDED_QPOS`: root,
    legs, arm, fingers), so training on it runs the robot's proprio path; the root stands at a
    random world position and yaw per episode, which the policy state must not see.

    Args:
      seed: picks the object, its position and the start pose.
      length: T.
      image_hw: (H, W) of every camera.
      cameras: camera names.
      fps: the recorded frame rate (collect_demos' default).

    Returns:
      The episode (command == action).
    """
    rng = np.random.default_rng(seed)
    h, w = image_hw
    name, colour = _SYNTH_OBJECTS[seed % len(_SYNTH_OBJECTS)]
    target = rng.uniform(-0.8, 0.8, size=2)
    start = rng.uniform(-0.3, 0.3, size=2)
    s = np.linspace(0.0, 1.0, length)[:, None]
    pos = start + (target - start) * (3 * s**2 - 2 * s**3)  # (T, 2) smooth reach
    remaining = target - pos  # (T, 2)
    gripper = (s[:, 0] > 0.75).astype(np.float32)
    yaw = rng.uniform(-np.pi, np.pi)
    root = np.concatenate([rng.uniform(-2, 2, 2), [robot.STANDING_HEIGHT],
                           [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]])  # fmt: skip
    n_legs, n_arm = len(robot.LEG_JOINTS), len(robot.ARM_JOINTS)
    wiggle = 0.1 * np.sin(np.arange(length)[:, None] * 0.1 + np.arange(n_legs + n_arm - 2))
    joints = np.array(robot.DEFAULT_LEG_POS + robot.DEFAULT_ARM_POS[2:]) + wiggle
    fingers = robot.GRIPPER_OPEN * (1.0 - gripper)[:, None].repeat(len(robot.FINGER_JOINTS), 1)
    # legs, then the arm's waist / shoulder carrying the planar position, the rest of the arm
    qpos = np.concatenate(
        [root[None].repeat(length, 0), joints[:, :n_legs], pos, joints[:, n_legs:], fingers], 1
    )  # (T, RECORDED_QPOS)
    qvel = np.concatenate([np.zeros((length, 6)), np.gradient(qpos[:, 7:], axis=0)], 1)
    action = np.concatenate(
        [
            remaining,
            np.zeros((length, 1)),  # twist
            target[None].repeat(length, 0),
            np.full((length, 1), 0.3),  # ee_pos
            np.tile([1.0, 0.0, 0.0, 0.0], (length, 1)),  # ee_quat
            gripper[:, None],
        ],
        axis=1,
    ).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w]
    images = {}
    for cam in cameras:
        frames = np.full((length, h, w, 3), 90, np.uint8)
        for t in range(length):
            p = target if cam == cameras[0] else 0.5 * remaining[t]
            cy, cx = (p[1] + 1) / 2 * (h - 1), (p[0] + 1) / 2 * (w - 1)
            blob = (np.abs(yy - cy) <= h / 8) & (np.abs(xx - cx) <= w / 8)
            frames[t][blob] = colour
        images[cam] = frames
    return EpisodeData(
        qpos=qpos,
        qvel=qvel,
        images=images,
        action=action,
        command=action,
        task_texts=(name,),
        task="reach",
        seed=seed,
        fps=fps,
    )


def write_synthetic_dataset(
    data_dir: str | os.PathLike,
    *,
    n_episodes: int = 8,
    length: int = 40,
    image_hw: tuple[int, int] = (32, 32),
    cameras: Sequence[str] = CAMERAS,
    seed: int = 0,
) -> list[Path]:
    """Write `n_episodes` synthetic episodes (`make_synthetic_episode`) to `data_dir`."""
    paths = []
    for i in range(n_episodes):
        ep = make_synthetic_episode(seed + i, length=length, image_hw=image_hw, cameras=cameras)
        if i == n_episodes - 1 and n_episodes > 1:
            ep = dataclasses.replace(ep, split="val")
        p = Path(data_dir) / f"episode_{i}.hdf5"
        write_episode(p, ep)
        paths.append(p)
    return paths
