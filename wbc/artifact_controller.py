"""The exported WBC artifact as a low-level controller for C MuJoCo scenes.

Collection, closed-loop skill evaluation and the expert-success tool drive their scenes through a
`wbc.controller.LowLevelController`. With `--controller artifact --checkpoint DIR` they run the
deploy-time path instead of the in-process one: the `jax.export` step that `experiments/deploy.py`
runs (`runtime.load`, `runtime.policy.ArtifactPolicy`), fed the same `RobotState` the runtime's
sim driver reads (`runtime.drivers.sim.read_state`). So a skill is evaluated (and demonstrations
are collected) through the artifact it will be deployed with.

The artifact's arm residual gain is baked in at export: export at the demonstrations' gain
(`python experiments/export.py wbc checkpoints/wbc --out DIR`, whose default is
`DEMO_ARM_RESIDUAL_GAIN`); `checkpoints/wbc/artifact` is the policy as trained (gain 1).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from wbc.command import Command, command_inputs

# The artifact's targets assume the PD gains it was exported with; a scene whose actuators
# differ by more than this (relative) would turn the same targets into other torques.
GAIN_RTOL = 1e-4


def artifact_dir(path: str | Path) -> Path:
    """`path` if it holds a manifest.json, else `path/artifact` (a WBC checkpoint folder)."""
    path = Path(path)
    for candidate in (path, path / "artifact"):
        if (candidate / "manifest.json").is_file():
            return candidate
    raise FileNotFoundError(
        f"no WBC artifact at {path}: neither {path / 'manifest.json'} nor "
        f"{path / 'artifact' / 'manifest.json'} exists (export one with experiments/export.py wbc)"
    )


class ArtifactController:
    """`LowLevelController` over an exported WBC step (module docstring).

    Attributes:
      moves_base: True (a whole-body policy: the experts walk it on twist commands).
      command_cfg: the command frame, the default `CommandConfig` (as `experiments/deploy.py`
        drives the artifact).
    """

    moves_base = True

    def __init__(self, path: str | Path):
        import runtime
        from runtime.policy import ArtifactPolicy
        from wbc.task.config import CommandConfig

        self.directory = artifact_dir(path)
        art = runtime.load(self.directory)
        where = self.directory / "manifest.json"
        if art.manifest.kind != "wbc" or art.manifest.robot is None:
            raise ValueError(f"{where}: kind {art.manifest.kind!r}, not a WBC deploy-step artifact")
        self.manifest = art.manifest
        self.policy = ArtifactPolicy(art)
        self.command_cfg = CommandConfig()
        robot_spec = art.manifest.robot
        self.kp = np.asarray(robot_spec.kp, float)
        self.kd = np.asarray(robot_spec.kd, float)
        self._ids = None
        self._model: mujoco.MjModel | None = None
        self._tick = 0

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        from runtime.drivers.sim import SimIds, actuator_gains

        ids = SimIds.from_model(model)
        kp, kd = actuator_gains(model)
        for name, have, want in (("kp", kp, self.kp), ("kd", kd, self.kd)):
            if not np.allclose(have, want, rtol=GAIN_RTOL, atol=1e-9):
                worst = int(np.argmax(np.abs(have - want)))
                raise ValueError(
                    f"{self.directory / 'manifest.json'}: robot.{name}[{worst}] is {want[worst]:g} "
                    f"but the scene's actuator has {have[worst]:g}; the artifact's targets need "
                    "the gains it was exported with"
                )
        self._ids, self._model = ids, model
        self._tick = 0
        self.policy.reset()  # the carry restarts; its first step seeds the arm IK from the state

    def __call__(self, mj_data: mujoco.MjData, command: Command) -> np.ndarray:
        from runtime.drivers.sim import read_state

        if self._ids is None:
            raise RuntimeError("ArtifactController.reset(model, data) must be called first")
        # The IMU and contacts of `sensordata` describe the state before the last mj_step's
        # integration; the runtime's sim driver runs one forward pass after stepping so every
        # RobotState field is of the same instant, and this does the same on the caller's data
        # (derived quantities only; the state is unchanged).
        mujoco.mj_forward(self._model, mj_data)
        state = read_state(mj_data, self._ids, stamp=0.0, tick=self._tick)
        out = self.policy(state, command_inputs(command))
        self._tick += 1
        ctrl = mj_data.ctrl.copy()
        ctrl[self._ids.ctrl] = out.q
        ctrl[self._ids.gripper_ctrl] = out.gripper
        return ctrl
