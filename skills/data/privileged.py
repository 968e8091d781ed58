"""The privileged input: the task target's world position appended to each recorded qpos.

A policy trained with it (`TrainConfig.privileged_target`, proprio "privileged") sees where the
object is without having to find it in the images: a simulator-only bound that separates the
perception's share of the grasp error from the imitation's and the WBC's. The position is the
target's spawn position, the same at training (the scene rebuilt from each demo's seed and
split) and in the closed-loop evaluation (`skills.eval.rollout`); a pick's target only moves once
grasped, when the policy no longer needs it.

`target_offsets` gives the same position as a training signal only, for the localisation head
of `ACTConfig.target_weight`: the deployed policy then needs no simulator state.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np

from envs import robot
from skills.data.episodes import EpisodeData
from skills.data.proprio import PRIVILEGED_QPOS, TARGET_SIZE, privileged_state


def target_position(model: mujoco.MjModel, data: mujoco.MjData, variant) -> np.ndarray:
    """(3,) world position of the variant's movable target in the state `data` holds.

    Raises:
      ValueError: the variant's target is no movable object (a door, a button plate).
    """
    name = getattr(variant, "target", None)
    names = {o.name for o in getattr(variant, "objects", ())}
    if not isinstance(name, str) or name not in names:
        raise ValueError(
            f"privileged target: the scene variant of seed {variant.seed} has no "
            f"movable target (target {name!r}, objects {sorted(names)})"
        )
    return np.asarray(data.xpos[model.body(name).id], np.float32).copy()


def spawn_position(scene, seed: int, split: str) -> np.ndarray:
    """The target's position after `scene.reset` of the (seed, split) variant."""
    variant = scene.sample(int(seed), split)
    model, data = scene.build(variant)  # build resets: objects where the variant puts them
    return target_position(model, data, variant)


def episode_scene(ep: EpisodeData, index: int, purpose: str, scenes: dict):
    """The scene an episode was recorded in (made once per task into `scenes`), to rebuild its
    variant from the episode's seed.

    Raises:
      ValueError: the episode has no task or seed (named by `purpose` and `index`).
    """
    from envs.scenes import make_scene

    if not ep.task or ep.seed < 0:
        raise ValueError(
            f"{purpose}: episode {index} has no task/seed (task {ep.task!r}, seed {ep.seed}); "
            "the scene cannot be rebuilt"
        )
    if ep.task not in scenes:
        scenes[ep.task] = make_scene(ep.task)
    return scenes[ep.task]


def with_target(episodes: Sequence[EpisodeData]) -> list[EpisodeData]:
    """The episodes with their target's spawn position appended to every frame's qpos.

    Raises:
      ValueError: an episode without a task or seed, of another qpos width, or whose scene has
        no movable target.
    """
    out, scenes = [], {}
    for i, ep in enumerate(episodes):
        scene = episode_scene(ep, i, "privileged target", scenes)
        if ep.qpos.shape[1] != robot.RECORDED_QPOS:
            raise ValueError(
                f"privileged target: episode {i} has qpos width {ep.qpos.shape[1]}, expected "
                f"our robot's {robot.RECORDED_QPOS}"
            )
        pos = spawn_position(scene, ep.seed, ep.split)
        qpos = np.concatenate([ep.qpos, np.broadcast_to(pos, (ep.length, TARGET_SIZE))], axis=1)
        out.append(dataclasses.replace(ep, qpos=qpos.astype(np.float32)))
    return out


def target_offsets(episodes: Sequence[EpisodeData]) -> np.ndarray:
    """(N, 3) float32: each frame's target position in the trunk's yaw frame, relative to the
    trunk (the last 3 entries of the "privileged" state), all episodes' frames concatenated.
    Episodes `with_target` already widened (a privileged run) are read as they are, not rebuilt."""
    widened = episodes
    if any(e.qpos.shape[1] != PRIVILEGED_QPOS for e in episodes):
        widened = with_target(episodes)
    return np.concatenate(
        [np.asarray(privileged_state(e.qpos.astype(np.float64)))[:, -TARGET_SIZE:] for e in widened]
    ).astype(np.float32)
