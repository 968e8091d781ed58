"""Teleoperation: VR hand tracking, terminal keys and scripted experts -> WBC commands.

`mapping` implements eq. (1) of the WildLMa paper with pinch gripper, virtual joystick and a
clutch; `shaping` clips and rate-limits every source's output; `stream` reads recorded
OpenTeleVision-layout VR streams (docs/TELEOP_STREAM.md) and `transforms` their y-up frames;
`sources` puts them behind one `CommandSource` interface; `experts` are the scripted operators
and `rollout` runs an episode in C MuJoCo.
"""

from wbc.teleop.hands import OperatorFrame, hysteresis, pinch_distance, synthetic_landmarks
from wbc.teleop.mapping import (
    TeleopConfig,
    TeleopState,
    ee_from_wrist,
    init_state,
    joystick_twist,
    relative_wrist_pose,
    teleop_step,
)
from wbc.teleop.shaping import RateLimits, Workspace, make_command, shape_command
from wbc.teleop.sources import (
    CommandSource,
    KeyBindings,
    KeyboardSource,
    OperatorNoise,
    ScriptedSource,
    TerminalKeys,
    VRStreamSource,
)
from wbc.teleop.stream import VRStream, from_arrays, load_stream, save_stream

__all__ = [
    "CommandSource",
    "KeyBindings",
    "KeyboardSource",
    "OperatorFrame",
    "OperatorNoise",
    "RateLimits",
    "ScriptedSource",
    "TeleopConfig",
    "TeleopState",
    "TerminalKeys",
    "VRStream",
    "VRStreamSource",
    "Workspace",
    "ee_from_wrist",
    "from_arrays",
    "hysteresis",
    "init_state",
    "joystick_twist",
    "load_stream",
    "make_command",
    "pinch_distance",
    "relative_wrist_pose",
    "save_stream",
    "shape_command",
    "synthetic_landmarks",
    "teleop_step",
]
