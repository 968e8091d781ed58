"""The WBC exporter: a `train_wbc` run folder -> a `runtime` artifact of its whole deploy step.

Two functions are exported with `jax.export` (StableHLO, for every platform asked, batch dim
symbolic): `step`, the deploy step of `wbc.export.step`, and `init`, its carry at takeover. The
weights (actor, actor normaliser statistics, gains) are the `params` argument, stored as
safetensors by `runtime.write_artifact`, which also writes the manifest (build, signatures,
robot section) and the golden pairs. The golden pairs are steps of the in-process controller
recorded in the C MuJoCo sim (`wbc.export.recording`), so every `runtime.load` re-checks the
blob against the training-time policy path, not against itself.

The manifest's `safety` section is the exporter's: the robot's joint limits, the target step per
tick, the tilt and the trunk height at which deploy damps (`ExportConfig`). The runtime reads it
(`runtime.safety.SafetyConfig.from_manifest`), so a deploy script holds no limits of its own.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import export

from envs import robot
from runtime import ArtifactFields, Manifest, write_artifact
from runtime.artifact import config_hash, export_function, full_precision
from runtime.robot_io import POLICY_JOINTS, robot_spec, safety_spec
from wbc.controller import WholeBodyPolicyController
from wbc.export.recording import record
from wbc.export.step import ExportedStep, Gains, flat_params, input_shapes
from wbc.policy import load_wbc
from wbc.task.config import FALL_HEIGHT, TaskConfig

REPO_ROOT = Path(__file__).resolve().parents[2]


@dataclasses.dataclass(frozen=True)
class ExportConfig:
    """What to export.

    Attributes:
      arm_residual_gain: the deploy-time scale of the policy's arm residual
        (`WholeBodyPolicyController`); 1 exports the policy as trained.
      platforms: `jax.export` lowering platforms.
      golden_steps: recorded sim steps stored as golden pairs (re-run by every load).
      seed: seed of the recorded command schedule.
      max_target_step: the manifest's largest arm joint target change per tick [rad]. The
        runtime's default (0.1 rad, 5 rad/s at 50 Hz) lets the shipped policy's arm oscillate
        above the Z1's rated speed, which the overspeed rule rightly stops; at 0.04 rad per tick
        (2 rad/s, under the rated 3.14 rad/s) the arm holds its targets (docs/notes/deploy.md).
        MJX training has neither limit.
      max_leg_target_step: the same for the leg joints [rad]. The trained gait moves its leg
        targets by up to ~0.8 rad in one 50 Hz tick (the PD filters it), so the arm's 0.04
        throttles the walk (0.6 m/s commanded: 0.13 m/s walked, docs/notes/deploy.md), while
        0.2 keeps most of it.
      max_tilt: the manifest's tilt stop [rad], under training's fall termination (60 degrees,
        `wbc.task.config.FALL_UPRIGHT`): the policy never acted beyond it.
      min_base_height: the manifest's fall height [m], training's termination height
        (`wbc.task.config.FALL_HEIGHT`): below it the policy is off its training states.
    """

    arm_residual_gain: float = 1.0
    platforms: tuple[str, ...] = ("cpu", "cuda")
    golden_steps: int = 32
    seed: int = 0
    max_target_step: float = 0.04
    max_leg_target_step: float = 0.2
    max_tilt: float = 1.0
    min_base_height: float = FALL_HEIGHT

    def __post_init__(self):
        if not self.platforms:
            raise ValueError("ExportConfig.platforms must name at least one platform")
        if self.golden_steps < 1:
            raise ValueError(f"ExportConfig.golden_steps={self.golden_steps} must be >= 1")
        # The manifest's own checks (`runtime.manifest.check_safety`) run again at write.
        for name in ("max_target_step", "max_leg_target_step"):
            if not 0 < getattr(self, name) <= 1.0:
                raise ValueError(f"ExportConfig.{name}={getattr(self, name)} not in (0, 1]")
        if not 0 < self.max_tilt <= np.pi / 2:
            raise ValueError(f"ExportConfig.max_tilt={self.max_tilt} not in (0, pi/2]")
        if not 0 <= self.min_base_height < 2.0:
            raise ValueError(f"ExportConfig.min_base_height={self.min_base_height} not in [0, 2)")

    @property
    def safety(self) -> dict[str, Any]:
        """The thresholds of the manifest's safety section (`runtime.robot_io.safety_spec`); the
        target steps per joint of `runtime.robot_io.POLICY_JOINTS` (the runtime's order)."""
        steps = tuple(
            self.max_leg_target_step if j in robot.LEG_JOINTS else self.max_target_step
            for j in POLICY_JOINTS
        )
        return {
            "max_target_step": steps,
            "max_tilt": self.max_tilt,
            "min_base_height": self.min_base_height,
        }


def git_commit(root: Path = REPO_ROOT) -> str:
    """HEAD of the repo the exporter runs from, "+dirty" when the tree has changes."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root, capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def exported_functions(
    es: ExportedStep, params: dict[str, np.ndarray], platforms: tuple[str, ...]
) -> dict[str, export.Exported]:
    """`step` (batch dim "B") and `init` exported for `platforms`."""
    (batch,) = export.symbolic_shape("B")
    specs = lambda d: {k: jax.ShapeDtypeStruct(v.shape, v.dtype) for k, v in d.items()}  # noqa: E731
    inputs = {
        k: jax.ShapeDtypeStruct((batch, *s), jnp.float32) for k, s in input_shapes(es.cfg).items()
    }
    return {
        "step": export_function(es.step_fn(), platforms, specs(params), inputs),
        "init": export_function(es.init_fn(), platforms, {}, {}),
    }


def action_scale(task: TaskConfig) -> tuple[float, ...]:
    """Per joint, target change per unit action: the arm's is the residual scale on top of the
    IK prior when the policy has one (`wbc.task.actions.joint_targets`)."""
    arm = robot.ARM_ACTION_SCALE
    if task.arm_prior == "ik":
        arm = (task.arm_residual_scale,) * len(robot.ARM_JOINTS)
    return tuple(float(x) for x in robot.LEG_ACTION_SCALE + tuple(arm))


@full_precision
def export_wbc(
    run_dir: str | Path, out_dir: str | Path, cfg: ExportConfig | None = None
) -> Manifest:
    """Export the policy of `run_dir` (a `train_wbc` run or `checkpoints/wbc`) into `out_dir`.

    Returns:
      The manifest written (`runtime.load(out_dir)` validates it and re-runs the golden pairs).
    """
    cfg = cfg or ExportConfig()
    run_dir = Path(run_dir)
    loaded = load_wbc(run_dir)
    controller = WholeBodyPolicyController(run_dir, arm_residual_gain=cfg.arm_residual_gain)
    es = ExportedStep(controller.cfg, loaded.nets, loaded.normalizer)
    gains = Gains.from_model(es.mj_model)
    params = flat_params(loaded.params, loaded.normalizer, gains)
    exported = exported_functions(es, params, cfg.platforms)
    golden_step = record(controller, cfg.golden_steps, cfg.seed)
    init_out = {k: np.asarray(v) for k, v in es.init_fn()({}, {}).items()}
    run_config = json.loads((run_dir / "config.json").read_text())
    fields = ArtifactFields(
        kind="wbc",
        name=f"wbc/{run_dir.resolve().name}@{loaded.step}",
        git_commit=git_commit(),
        config_hash=config_hash(
            {"run": run_config, "step": loaded.step, "export": dataclasses.asdict(cfg)}
        ),
        entry="step",
        robot=robot_spec(
            tuple(float(x) for x in gains.kp),
            tuple(float(x) for x in gains.kd),
            es.cfg.ctrl_dt,
            action_scale=action_scale(es.cfg),
        ),
        safety=safety_spec(**cfg.safety),
    )
    return write_artifact(
        out_dir,
        exported,
        {"step": params, "init": {}},
        fields,
        {"step": (golden_step.inputs, golden_step.outputs), "init": ({}, init_out)},
    )
