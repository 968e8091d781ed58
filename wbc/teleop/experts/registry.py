"""Scene name -> scripted expert."""

from __future__ import annotations

from envs.scenes.base import Scene, SceneVariant
from wbc.teleop.experts.articulated import ButtonExpert, DoorExpert
from wbc.teleop.experts.body_pose import BodyPoseOperator, with_body_pose
from wbc.teleop.experts.config import ExpertConfig
from wbc.teleop.experts.pick import GroundExpert, TabletopExpert, TrashExpert
from wbc.teleop.experts.script import ScriptedExpert
from wbc.teleop.experts.shelf import ShelfExpert

EXPERTS: dict[str, type[ScriptedExpert]] = {
    "tabletop_grasp": TabletopExpert,
    "ground_grasp": GroundExpert,
    "trash_pickup": TrashExpert,
    "button_press": ButtonExpert,
    "door_open": DoorExpert,
    "shelf_rearrange": ShelfExpert,
}


def make_expert(
    scene: Scene,
    variant: SceneVariant,
    cfg: ExpertConfig | None = None,
    seed: int = 0,
    controller: object | None = None,
) -> ScriptedExpert | BodyPoseOperator:
    """The scripted expert of `scene.name`; operated the decoupled way (a body pose for the
    target's height first, then the arm: `BodyPoseOperator`) when `controller` takes a body pose
    (`wbc.body_pose.BodyPoseController`). Any other controller, or none, gets the expert as is."""
    if scene.name not in EXPERTS:
        raise ValueError(f"no scripted expert for scene {scene.name!r}; have {sorted(EXPERTS)}")
    expert = EXPERTS[scene.name](scene, variant, cfg, seed)
    if controller is not None and hasattr(controller, "set_body_pose"):
        return with_body_pose(expert, controller)
    return expert
