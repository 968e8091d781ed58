"""Task texts: the words a skill policy reads, one source for recording, relabelling and deploy.

WildLMa conditions a skill on the object words the planner passes ("red cube", "door button",
"door"), not on the instruction. The source of truth is each scene's `task_texts(variant)`
(`envs.scenes`): demonstrations record it (`experiments/collect_demos.py`), `skills.data.relabel`
rewrites old episodes with it, and `skill_request` turns it into the `SkillRequest` the planner's
executor would send for that scene's skill, whose `texts(spec)` is what the policy gets at
deploy. `SCENE_SKILLS` names the registry skill each scene trains; its text arguments
(`skills.registry`) give the order.

The two pick-and-place scenes train `place(object, receptacle)`: their demonstrations pick the
object and put it down in one episode, and `place` is the call that carries both words.
"""

from __future__ import annotations

from collections.abc import Mapping

from envs.scenes import SCENES, make_scene
from envs.scenes.base import SceneVariant
from skills.interface import SkillRequest, SkillSpec
from skills.registry import default_registry

SCENE_SKILLS: Mapping[str, str] = {
    "tabletop_grasp": "pick",
    "ground_grasp": "pick",
    "button_press": "press_button",
    "door_open": "open_door",
    "trash_pickup": "place",
    "shelf_rearrange": "place",
}


def scene_skill(task: str) -> SkillSpec:
    """The registry spec of the skill the scene `task` trains."""
    if task not in SCENE_SKILLS:
        raise ValueError(f"no skill for scene {task!r}; scenes with skills: {sorted(SCENE_SKILLS)}")
    return default_registry().spec(SCENE_SKILLS[task])


def task_texts(task: str, seed: int, split: str) -> tuple[str, ...]:
    """The texts of the scene `task`'s variant (seed, split): what episodes record."""
    if task not in SCENES:
        raise ValueError(f"unknown scene {task!r}; scenes: {', '.join(SCENES)}")
    scene = make_scene(task)
    return tuple(scene.task_texts(scene.sample(int(seed), split)))


def skill_args(task: str, variant: SceneVariant) -> dict[str, str]:
    """The text arguments the planner passes to the scene's skill, by the skill's arg names.

    Raises:
      ValueError: the scene's texts do not match the skill's text arguments one to one.
    """
    spec = scene_skill(task)
    texts = tuple(make_scene(task).task_texts(variant))
    if len(texts) != len(spec.text_args):
        raise ValueError(
            f"scene {task!r} gives texts {texts} but skill {spec.name!r} takes {spec.text_args}"
        )
    return dict(zip(spec.text_args, texts, strict=True))


def skill_request(task: str, variant: SceneVariant, **kwargs) -> SkillRequest:
    """The `SkillRequest` of the scene's skill on this variant (kwargs: target, timeout_s, ...);
    `request.texts(scene_skill(task))` is what the policy reads at deploy."""
    return SkillRequest(args=skill_args(task, variant), **kwargs)
