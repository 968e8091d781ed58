"""Sim2sim: an exported WBC artifact holding an EE target in C MuJoCo through the runtime.

One episode is what deployment does: the C MuJoCo sim driver (the robot with full collisions on
a floor, from the standing keyframe), `runtime.loop.ControlLoop` with the artifact's safety
config (stand-up to the default pose, then the policy), and the exported step called through
`runtime.policy.ArtifactPolicy`. The EE error is the MJX evaluation's own measure
(`wbc.eval.transfer.StateMeter`: `wbc.task.rewards.tracking_metrics` on the robot's state, the
distance between the EE site and the commanded position in the command frame, which follows the
trunk), averaged over the episode's last `measure_seconds`. The closed-loop transfer check of a
policy over the whole grid is `wbc.eval.transfer`.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from envs import robot
from runtime.artifact import Artifact
from runtime.drivers.sim import MujocoDriver, SimConfig
from runtime.loop import ControlLoop
from runtime.policy import ArtifactPolicy
from runtime.safety import Mode, Operator, SafetyConfig, tilt
from wbc.command import Command
from wbc.eval.transfer import state_meter
from wbc.export.artifact import ExportConfig
from wbc.task.config import CommandConfig

FALL_HEIGHT = 0.25  # m: a trunk lower than this has fallen, whatever safety did

# The thresholds the exporter writes into the manifest's safety section (`ExportConfig`, why
# there), as `SafetyConfig` overrides for controllers that run without an artifact. Code that has
# an artifact reads them from it (`SafetyConfig.from_manifest`).
DEPLOY_SAFETY = ExportConfig().safety


@dataclasses.dataclass(frozen=True)
class Episode:
    """Attributes:
    ee_err: mean EE position error over the measured window [m].
    ee_world_z: mean EE height over that window [m].
    fell: the trunk dropped below `FALL_HEIGHT`, tilted past safety's limit, or safety damped.
    reasons: why safety entered DAMPING, if it did.
    max_speed_ratio: the largest |joint speed| / its rated limit seen under the policy.
    """

    ee_err: float
    ee_world_z: float
    fell: bool
    reasons: tuple[str, ...]
    max_speed_ratio: float


def hold_target(
    artifact: Artifact,
    command_cfg: CommandConfig,
    ee_pos: np.ndarray,
    ee_quat: np.ndarray,
    *,
    seconds: float = 6.0,
    measure_seconds: float = 2.0,
    stand_seconds: float = 0.5,
    gripper: float = 0.0,
    safety: dict | None = None,
    model: mujoco.MjModel | None = None,
) -> Episode:
    """Stand up, then run the policy on a fixed command (zero twist) for `seconds`.

    Args:
      safety: `SafetyConfig` overrides of the artifact's limits (tighter only) and thresholds.
      model: the robot model the sim driver steps (None: its default, full collisions; e.g.
        `wbc.eval.transfer.ReferencePhysics().build(task)`); the driver edits its gains.
    """
    spec = artifact.manifest.robot
    assert spec is not None
    cfg = SafetyConfig.from_manifest(
        artifact.manifest,
        str(artifact.directory / "manifest.json"),
        **{"stand_up_seconds": stand_seconds, **(safety or {})},
    )
    driver = MujocoDriver(model, cfg=SimConfig(control_dt=spec.control_dt))
    clock = driver.clock
    ready = int(np.ceil(stand_seconds / spec.control_dt)) + 1
    cmd = {"twist": np.zeros(3), "ee_pos": np.asarray(ee_pos), "ee_quat": np.asarray(ee_quat),
           "gripper": np.array([gripper])}  # fmt: skip
    loop = ControlLoop(
        driver, ArtifactPolicy(artifact), cfg, clock,
        lambda k, now: Operator(stand_up=k == 0, start_policy=k >= ready),
        lambda: (cmd, clock.now()),
    )  # fmt: skip
    loop.run(ready)
    idx = robot.RobotIndex.from_model(driver.model)
    window = int(round(measure_seconds / spec.control_dt))
    steps = int(round(seconds / spec.control_dt))
    qpos, qvel, fell, speed = [], [], False, 0.0
    for t in range(steps):
        loop.run(1)
        d = driver.data
        speed = max(speed, float(np.max(np.abs(driver.observe().joint_vel) / cfg.dq_max)))
        fell |= bool(
            d.xpos[idx.trunk_body][2] < FALL_HEIGHT or tilt(d.xquat[idx.trunk_body]) > cfg.max_tilt
        )
        if t >= steps - window:
            qpos.append(d.qpos.copy())
            qvel.append(d.qvel.copy())
    log = loop.log
    fell |= any(m == Mode.DAMPING for m in log.modes)
    command = Command(base_twist=cmd["twist"], ee_pos=cmd["ee_pos"], ee_quat=cmd["ee_quat"],
                      gripper=np.asarray(gripper))  # fmt: skip
    m = state_meter(command_cfg)(np.stack(qpos), np.stack(qvel), command)
    return Episode(
        ee_err=float(np.mean(m["track/ee_pos_err"])),
        ee_world_z=float(np.mean(m["track/ee_world_z"])),
        fell=fell,
        reasons=tuple(log.reasons),
        max_speed_ratio=speed,
    )
