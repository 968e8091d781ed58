"""Text consistency: for every scene, the texts demonstrations record (and training reads) are
exactly what the planner's request passes to that scene's skill at deploy, and they are names
the planner can see in the house's scene graph."""

import numpy as np
import pytest

from envs.scenes import SCENES, make_scene
from envs.scenes.house import House
from skills.act.arrays import episode_texts
from skills.data.episodes import EpisodeData
from skills.data.texts import SCENE_SKILLS, scene_skill, skill_request, task_texts
from skills.registry import default_registry

# The house station where the planner sees each scene's words, per text argument.
STATIONS = {
    "tabletop_grasp": ("table",),
    "ground_grasp": ("toys",),
    "button_press": ("button",),
    "door_open": ("door",),
    "trash_pickup": ("trash", "bin"),
    "shelf_rearrange": ("shelf", "shelf"),
}


def _recorded(task, texts) -> EpisodeData:
    t = 3  # what collect_demos writes: the scene's task_texts
    return EpisodeData(
        qpos=np.zeros((t, 27)), qvel=np.zeros((t, 26)), images={}, action=np.zeros((t, 11)),
        task_texts=texts, task=task,
    )  # fmt: skip


def test_every_scene_has_a_registry_skill():
    assert set(SCENE_SKILLS) == set(SCENES)
    registry = default_registry()
    assert all(skill in registry for skill in SCENE_SKILLS.values())


@pytest.mark.parametrize("split", ["id", "ood"])
@pytest.mark.parametrize("task", SCENES)
def test_training_texts_equal_the_deploy_requests(task, split):
    scene, spec = make_scene(task), scene_skill(task)
    for seed in range(3):
        v = scene.sample(seed, split)
        recorded = scene.task_texts(v)
        assert task_texts(task, seed, split) == recorded  # what relabelling writes
        request = skill_request(task, v)
        deploy = request.texts(spec)
        assert deploy == recorded and set(request.args) == set(spec.text_args)
        # what training feeds the text tower for this episode, at any n_texts
        for n in (1, 2):
            (trained,) = episode_texts([_recorded(task, recorded)], n)
            assert trained == (deploy + (deploy[-1],) * n)[:n]
        # the words are names the planner sees in the house graph, at the skill's station
        house = House("trash")
        listed = house.listed(house.sample(seed, split))
        for word, station in zip(deploy, STATIONS[task], strict=True):
            assert word in [name for name, _ in listed[station]], (task, seed, word, station)
        assert v.task_text not in deploy or deploy == (v.task_text,)  # never the instruction


def test_the_object_word_is_the_target_not_a_distractor():
    for task in ("tabletop_grasp", "ground_grasp", "trash_pickup", "shelf_rearrange"):
        scene = make_scene(task)
        for seed in range(3):
            v = scene.sample(seed, "id")
            assert skill_request(task, v).args["object"] == v.obj(v.target).label


def test_unknown_scenes_are_errors():
    with pytest.raises(ValueError, match="no skill for scene 'reach'"):
        scene_skill("reach")
    with pytest.raises(ValueError, match="unknown scene 'reach'"):
        task_texts("reach", 0, "id")
