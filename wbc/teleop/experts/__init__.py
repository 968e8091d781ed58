"""Scripted experts: privileged-state operators, one per scene, that teleoperate through
`ScriptedSource` (the same shaping and rate limits as a person) and the WBC command.

`config` holds the settings (`Phase`, `BaseHold`, `ExpertConfig`), `poses` the sim reads and
gripper orientations, `script` the phase runner (`ScriptedExpert`), `pick` / `articulated` /
`shelf` the per-scene experts, `registry` the scene name -> expert map (`make_expert`).
"""

# merge shim: re-exports for importers outside this change; the lead rewrites them
from wbc.teleop.experts.articulated import ButtonExpert, DoorExpert
from wbc.teleop.experts.config import BaseHold, ExpertConfig, Phase, expert_config_for
from wbc.teleop.experts.pick import GroundExpert, PickExpert, TabletopExpert, TrashExpert
from wbc.teleop.experts.poses import (
    FORWARD,
    TOP_DOWN,
    base_pose,
    ee_pose,
    finger_boxes,
    finger_drop,
    grasp_yaw,
    hand_and_fixed_geoms,
    hand_on_fixed_surface,
    oblique,
    top_down,
    world_to_command,
)
from wbc.teleop.experts.registry import EXPERTS, make_expert
from wbc.teleop.experts.script import ScriptedExpert
from wbc.teleop.experts.shelf import ShelfExpert

__all__ = [
    "EXPERTS",
    "FORWARD",
    "TOP_DOWN",
    "BaseHold",
    "ButtonExpert",
    "DoorExpert",
    "ExpertConfig",
    "GroundExpert",
    "Phase",
    "PickExpert",
    "ScriptedExpert",
    "ShelfExpert",
    "TabletopExpert",
    "TrashExpert",
    "base_pose",
    "ee_pose",
    "expert_config_for",
    "finger_boxes",
    "finger_drop",
    "grasp_yaw",
    "hand_and_fixed_geoms",
    "hand_on_fixed_surface",
    "make_expert",
    "oblique",
    "top_down",
    "world_to_command",
]
