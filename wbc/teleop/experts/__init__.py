"""Scripted experts: privileged-state operators, one per scene, that teleoperate through
`ScriptedSource` (the same shaping and rate limits as a person) and the WBC command.

`config` holds the settings (`Phase`, `BaseHold`, `ExpertConfig`), `poses` the sim reads and
gripper orientations, `script` the phase runner (`ScriptedExpert`), `pick` / `articulated` /
`shelf` the per-scene experts, `registry` the scene name -> expert map (`make_expert`).
"""
