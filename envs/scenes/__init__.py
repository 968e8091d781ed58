"""Manipulation scenes with the robot: the paper's skills, I.D./O.O.D. samplers, success tests.

`make_scene(name)` returns a `Scene`; `SCENES` lists the skill scenes, `WORLDS` the worlds built
from them (the multi-room house).
"""

from envs.scenes.base import SPLITS, Appearance, Obj, Scene, SceneVariant
from envs.scenes.registry import SCENES, WORLDS, make_scene

__all__ = ["SCENES", "SPLITS", "Appearance", "Obj", "Scene", "SceneVariant", "WORLDS", "make_scene"]
