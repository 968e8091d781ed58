"""Recorded WBC steps: inputs in the artifact's ABI and the in-process outputs, for parity.

`record` drives the C MuJoCo sim driver (full collisions) with the in-process
`WholeBodyPolicyController`, the training-time policy path, and stores for every control step
what the runtime would feed an exported step (`state/...` from the driver's `RobotState`,
`command/...`, and the controller's state before the step as `carry/...`) and what the
controller computed (targets, gains, its next state). Replaying those inputs through an
exported step, in one batched call, and comparing (`max_errors`) is the parity check of the
exporter, of its golden pairs and of the benchmark.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import numpy as np

from envs import robot
from runtime.drivers.sim import MujocoDriver, SimConfig
from runtime.robot_io import JointCommand, RobotState
from wbc.command import Command
from wbc.controller import WholeBodyPolicyController
from wbc.eval.grid import EvalConfig, reach_targets
from wbc.export.step import N_JOINTS, STATE_INPUTS, Gains, carry_of
from wbc.task import commands
from wbc.task.kinematics import training_model

Arrays = dict[str, np.ndarray]


@dataclasses.dataclass(frozen=True)
class Recording:
    """N recorded control steps; every array has the step axis first.

    Attributes:
      inputs: the exported step's inputs (`state/`, `command/`, `carry/` before the step).
      outputs: the in-process step's outputs under the exported step's names.
    """

    inputs: Arrays
    outputs: Arrays

    def __len__(self) -> int:
        return int(next(iter(self.inputs.values())).shape[0])

    def take(self, idx: np.ndarray | slice) -> Recording:
        return Recording(
            {k: v[idx] for k, v in self.inputs.items()},
            {k: v[idx] for k, v in self.outputs.items()},
        )


def state_inputs(rs: RobotState) -> Arrays:
    """One sample's `state/...` inputs from a runtime `RobotState` (as `runtime.policy` does)."""
    return {
        f"state/{k}": np.atleast_1d(np.asarray(getattr(rs, k), np.float32)) for k in STATE_INPUTS
    }


def command_inputs(cmd: Command) -> Arrays:
    return {
        "command/twist": np.asarray(cmd.base_twist, np.float32),
        "command/ee_pos": np.asarray(cmd.ee_pos, np.float32),
        "command/ee_quat": np.asarray(cmd.ee_quat, np.float32),
        "command/gripper": np.asarray(cmd.gripper, np.float32).reshape(1),
    }


def command_schedule(controller: WholeBodyPolicyController, steps: int, seed: int, hold: int = 50):
    """Commands for `steps` ticks: a new reach-grid EE target (pointing, as the grid commands)
    every `hold` ticks, a gripper flip each time, and a slow walk on every third segment, so the
    recorded states cover standing, reaching low and high, and stepping."""
    rng = np.random.default_rng(seed)
    cfg = controller.command_cfg
    targets = reach_targets(EvalConfig(), cfg.frame_height)
    out = []
    for seg in range(-(-steps // hold)):
        pos = np.asarray(targets[rng.integers(len(targets))], np.float32)
        quat = np.asarray(commands.pointing_quat(cfg, pos), np.float32)
        twist = np.array([0.3, 0.0, 0.0] if seg % 3 == 2 else [0.0, 0.0, 0.0], np.float32)
        cmd = Command(base_twist=twist, ee_pos=pos, ee_quat=quat, gripper=np.float32(seg % 2))
        out += [cmd] * hold
    return out[:steps]


def record(
    controller: WholeBodyPolicyController,
    steps: int,
    seed: int = 0,
    driver: MujocoDriver | None = None,
) -> Recording:
    """`steps` control steps of `controller` driving the C MuJoCo sim (default: the robot alone
    on a floor, full collisions, standing at the home keyframe), PD at the training gains."""
    driver = driver or MujocoDriver(cfg=SimConfig(control_dt=controller.cfg.ctrl_dt))
    gains = Gains.from_model(training_model(controller.cfg))
    controller.reset(driver.model, driver.data)
    idx = robot.RobotIndex.from_model(driver.model)
    ins: list[Arrays] = []
    outs: list[Arrays] = []
    zeros = np.zeros(N_JOINTS)
    for cmd in command_schedule(controller, steps, seed):
        carry = {k: np.asarray(v) for k, v in carry_of(controller.state).items()}
        ins.append({**state_inputs(driver.observe()), **command_inputs(cmd), **carry})
        ctrl = controller(driver.data, cmd)
        q = np.concatenate([ctrl[idx.leg_ctrl], ctrl[idx.arm_ctrl]])
        grip = float(ctrl[idx.gripper_ctrl])
        outs.append({
            "joint_target": q.astype(np.float32),
            "gripper_target": np.array([grip], np.float32),
            "kp": gains.kp.astype(np.float32),
            "kd": gains.kd.astype(np.float32),
            "gripper_kp": np.array([gains.gripper_kp], np.float32),
            "gripper_kd": np.array([gains.gripper_kd], np.float32),
            **{k: np.asarray(v) for k, v in carry_of(controller.state).items()},
        })  # fmt: skip
        driver.send(JointCommand(q, zeros, gains.kp, gains.kd, zeros, grip))
        driver.step()
    stack = lambda rows: {k: np.stack([r[k] for r in rows]) for k in rows[0]}  # noqa: E731
    return Recording(stack(ins), stack(outs))


def max_errors(
    call: Callable[[Mapping[str, np.ndarray]], Mapping[str, np.ndarray]], rec: Recording
) -> dict[str, float]:
    """Max |call(rec.inputs)[k] - rec.outputs[k]| per output, in one batched call."""
    got = call(rec.inputs)
    return {k: float(np.max(np.abs(np.asarray(got[k]) - v))) for k, v in rec.outputs.items()}


def mismatches(
    call: Callable[[Mapping[str, np.ndarray]], Mapping[str, np.ndarray]],
    rec: Recording,
    atol: float = 1e-5,
    rtol: float = 1e-5,
) -> dict[str, int]:
    """Per output, the number of elements outside |got - want| <= atol + rtol |want|, the rule
    of the loader's golden check."""
    got = call(rec.inputs)
    return {
        k: int(np.sum(~np.isclose(np.asarray(got[k]), v, atol=atol, rtol=rtol)))
        for k, v in rec.outputs.items()
    }
