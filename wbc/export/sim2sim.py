"""Sim2sim: an exported WBC artifact holding an EE target in C MuJoCo through the runtime.

One episode is what deployment does: the C MuJoCo sim driver (the robot with full collisions on
a floor, from the standing keyframe), `runtime.loop.ControlLoop` with the artifact's safety
config (stand-up to the default pose, then the policy), and the exported step called through
`runtime.policy.ArtifactPolicy`. The EE error is measured as `wbc.eval` measures it in MJX: the
distance between the EE site and the commanded pose's position (the command frame follows the
trunk), averaged over the episode's last `measure_seconds`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs import robot
from runtime.artifact import Artifact
from runtime.drivers.sim import MujocoDriver, SimConfig
from runtime.loop import ControlLoop
from runtime.policy import ArtifactPolicy
from runtime.safety import Mode, Operator, SafetyConfig, tilt
from wbc.controller import command_frame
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
) -> Episode:
    """Stand up, then run the policy on a fixed command (zero twist) for `seconds`.

    Args:
      safety: `SafetyConfig` overrides of the artifact's limits (tighter only) and thresholds.
    """
    spec = artifact.manifest.robot
    assert spec is not None
    cfg = SafetyConfig.from_manifest(
        artifact.manifest,
        str(artifact.directory / "manifest.json"),
        **{"stand_up_seconds": stand_seconds, **(safety or {})},
    )
    driver = MujocoDriver(cfg=SimConfig(control_dt=spec.control_dt))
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
    errs, zs, fell, speed = [], [], False, 0.0
    for t in range(steps):
        loop.run(1)
        d = driver.data
        speed = max(speed, float(np.max(np.abs(driver.observe().joint_vel) / cfg.dq_max)))
        origin, rot = command_frame(d, idx.trunk_body, command_cfg)
        ee = d.site_xpos[idx.ee_site]
        fell |= bool(
            d.xpos[idx.trunk_body][2] < FALL_HEIGHT or tilt(d.xquat[idx.trunk_body]) > cfg.max_tilt
        )
        if t >= steps - window:
            errs.append(float(np.linalg.norm(origin + rot @ np.asarray(ee_pos) - ee)))
            zs.append(float(ee[2]))
    log = loop.log
    fell |= any(m == Mode.DAMPING for m in log.modes)
    return Episode(
        ee_err=float(np.mean(errs)),
        ee_world_z=float(np.mean(zs)),
        fell=fell,
        reasons=tuple(log.reasons),
        max_speed_ratio=speed,
    )
