"""The loop's policy over an exported artifact: robot state and command in, PD targets out.

The deploy-step ABI, by input/output name (batch dim first, batch 1 here):

- inputs `state/<field>`: a `RobotState` field (`joint_pos`, `joint_vel`, `joint_tau`,
  `base_quat`, `base_gyro`, `base_acc`, `gripper_pos`, `foot_contact`, and the estimator's
  `base_pos` and `base_lin_vel`, which a driver may lack), float32, joints in the
  artifact's `robot.policy_joints` order (reordered here by name);
- inputs `command/<key>`: the high-level command's entry `key` (after `gate_command`);
- inputs `carry/<key>`: recurrent state, fed back from the output of the same name; it starts
  from the artifact's `init` function (`init(params, {}) -> {carry/...}`) when there is one,
  else zeros, and restarts on every entry into POLICY mode;
- outputs `joint_target`, `kp`, `kd` (B, n_joints), `gripper_target` (B, 1), optional
  `joint_vel_target` and `tau` (B, n_joints), and every `carry/<key>`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from runtime.artifact import Artifact
from runtime.manifest import CARRY_PREFIX, ArtifactError, CameraSpec
from runtime.robot_io import POLICY_JOINTS, RobotState, index_map
from runtime.safety import PolicyOutput

STATE_PREFIX, COMMAND_PREFIX = "state/", "command/"


def camera_input(rgb: np.ndarray, cam: CameraSpec) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> the (1, H, W, 3) float32 image a skill artifact was trained on.

    Raises:
      ValueError: on a resolution other than the manifest's (resizing at deploy would feed the
        policy images it never saw; render or crop at the declared size instead).
    """
    if rgb.shape != (cam.height, cam.width, 3) or rgb.dtype != np.uint8:
        raise ValueError(
            f"camera {cam.name}: expected uint8 ({cam.height}, {cam.width}, 3), got {rgb.dtype} {rgb.shape}"
        )
    mean, std = np.asarray(cam.mean, np.float32), np.asarray(cam.std, np.float32)
    return ((rgb.astype(np.float32) / 255.0 - mean) / std)[None]


REQUIRED_OUTPUTS = ("joint_target", "kp", "kd", "gripper_target")


class ArtifactPolicy:
    """`Policy` for `ControlLoop`, calling one function of a loaded artifact per tick."""

    def __init__(self, artifact: Artifact, function: str | None = None):
        m = artifact.manifest
        self.fn = artifact.functions[function or m.entry]
        self._init = artifact.functions.get("init")
        where = str(artifact.directory / "manifest.json")
        if m.robot is None:
            raise ArtifactError(where, "robot", "a deploy-step artifact needs a robot section")
        outputs = {t.name for t in self.fn.spec.outputs}
        for name in REQUIRED_OUTPUTS:
            if name not in outputs:
                raise ArtifactError(where, f"functions.{self.fn.name}.outputs", f"no {name!r}")
        # runtime order -> artifact order, and back.
        self._to_art = index_map(POLICY_JOINTS, m.robot.policy_joints)
        self._to_rt = index_map(m.robot.policy_joints, POLICY_JOINTS)
        self._specs = {t.name: t for t in self.fn.spec.inputs}
        self._carry: dict[str, np.ndarray] = {}
        self.reset()

    def reset(self) -> None:
        carry_specs = {k: t for k, t in self._specs.items() if k.startswith(CARRY_PREFIX)}
        if self._init is not None:
            out = self._init({})
            self._carry = {k: out[k] for k in carry_specs}
        else:
            self._carry = {
                k: np.zeros([1 if isinstance(d, str) else d for d in t.shape], t.dtype)
                for k, t in carry_specs.items()
            }

    def _state_input(self, rs: RobotState, field: str) -> np.ndarray:
        raw = getattr(rs, field)
        if raw is None:  # an estimator output this driver does not have
            raise KeyError(f"the artifact needs state {field!r}, which this driver does not give")
        value = np.asarray(raw, dtype=np.float32)
        if value.ndim == 1 and value.shape[0] == len(POLICY_JOINTS):
            value = value[self._to_art]
        return np.atleast_1d(value)[None]

    def __call__(self, rs: RobotState, cmd: Mapping[str, np.ndarray]) -> PolicyOutput:
        inputs = {}
        for name, spec in self._specs.items():
            if name.startswith(STATE_PREFIX):
                inputs[name] = self._state_input(rs, name[len(STATE_PREFIX) :])
            elif name.startswith(COMMAND_PREFIX):
                key = name[len(COMMAND_PREFIX) :]
                if key not in cmd:
                    raise KeyError(f"the artifact needs command {key!r}; got {sorted(cmd)}")
                inputs[name] = np.asarray(cmd[key], dtype=spec.dtype).reshape(1, -1)
            elif name.startswith(CARRY_PREFIX):
                inputs[name] = self._carry[name]
            else:
                raise ArtifactError(
                    self.fn.name, f"inputs.{name}", "not a state/, command/ or carry/ input"
                )
        out = self.fn(inputs)
        self._carry = {k: out[k] for k in self._carry}
        joints = lambda k: np.asarray(out[k][0], dtype=float)[self._to_rt]  # noqa: E731
        return PolicyOutput(
            q=joints("joint_target"), kp=joints("kp"), kd=joints("kd"),
            gripper=float(np.asarray(out["gripper_target"]).reshape(-1)[0]),
            dq=joints("joint_vel_target") if "joint_vel_target" in out else None,
            tau=joints("tau") if "tau" in out else None,
        )  # fmt: skip
