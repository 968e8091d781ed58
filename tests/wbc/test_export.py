"""The exported WBC: export -> load -> call parity with the in-process policy path, the shipped
artifact, and the artifact standing the robot through the runtime's loop and safety."""

import json
from pathlib import Path

import numpy as np
import pytest

import runtime
from runtime.clock import FakeClock
from runtime.drivers.sim import MujocoDriver, SimConfig
from runtime.drivers.stub import FakeRobot, StubConfig, UnitreeStubDriver
from runtime.loop import ControlLoop
from runtime.policy import ArtifactPolicy
from runtime.robot_io import POLICY_JOINTS, JointCommand
from runtime.safety import Mode, Operator, SafetyConfig
from wbc.controller import DEFAULT_WBC_CHECKPOINT, WholeBodyPolicyController
from wbc.export import ExportConfig, export_wbc, max_errors, mismatches, record
from wbc.export.recording import command_schedule
from wbc.export.sim2sim import DEPLOY_SAFETY, FALL_HEIGHT, hold_target
from wbc.export.step import Gains
from wbc.task import commands
from wbc.task.kinematics import training_model

SHIPPED = DEFAULT_WBC_CHECKPOINT / "artifact"
TOL = 1e-5


@pytest.fixture(scope="module")
def controller():
    return WholeBodyPolicyController(DEFAULT_WBC_CHECKPOINT)


@pytest.fixture(scope="module")
def exported(tmp_path_factory, controller):
    out = tmp_path_factory.mktemp("wbc") / "artifact"
    export_wbc(DEFAULT_WBC_CHECKPOINT, out, ExportConfig(platforms=("cpu",), golden_steps=4))
    return runtime.load(out, platform="cpu")


@pytest.fixture(scope="module")
def recording(controller):
    return record(controller, 300, seed=1)


def test_batched_parity_on_recorded_sim_steps(exported, recording):
    """One batched call over 300 recorded steps: every output within 1e-5, absolute, and by the
    loader's golden rule (abs + rel)."""
    bad = mismatches(exported, recording, atol=TOL, rtol=TOL)
    assert set(bad) >= {"joint_target", "kp", "kd", "gripper_target", "carry/history"}
    assert sum(bad.values()) == 0, bad
    errs = max_errors(exported, recording)
    assert max(errs.values()) <= TOL, errs


def test_recording_covers_more_than_standing(recording):
    """The parity inputs must exercise the policy, not one repeated state."""
    q = recording.inputs["state/joint_pos"]
    assert np.ptp(q, axis=0).max() > 0.2
    assert np.ptp(recording.inputs["state/base_lin_vel"][:, 0]) > 0.1
    assert len({tuple(p) for p in recording.inputs["command/ee_pos"]}) >= 3


def test_artifact_policy_closed_loop_matches_controller(exported, controller):
    """B = 1 through `ArtifactPolicy` (init, carry fed back, joints by name) in the same loop
    as the controller: the same targets each tick, so the same trajectory."""
    driver = MujocoDriver(cfg=SimConfig(control_dt=controller.cfg.ctrl_dt))
    controller.reset(driver.model, driver.data)
    policy = ArtifactPolicy(exported)
    gains = Gains.from_model(training_model(controller.cfg))
    zeros = np.zeros(len(POLICY_JOINTS))
    worst = 0.0
    for cmd in command_schedule(controller, 120, seed=2, hold=40):
        rs = driver.observe()
        out = policy(rs, {"twist": cmd.base_twist, "ee_pos": cmd.ee_pos,
                          "ee_quat": cmd.ee_quat, "gripper": np.reshape(cmd.gripper, 1)})  # fmt: skip
        ctrl = controller(driver.data, cmd)
        idx = controller._r.idx  # noqa: SLF001 - the scene's actuator ids
        want = np.concatenate([ctrl[idx.leg_ctrl], ctrl[idx.arm_ctrl]])
        worst = max(worst, float(np.max(np.abs(out.q - want))))
        np.testing.assert_allclose(out.kp, gains.kp)
        np.testing.assert_allclose(out.kd, gains.kd)
        driver.send(JointCommand(want, zeros, gains.kp, gains.kd, zeros, out.gripper))
        driver.step()
    assert worst <= TOL


def test_shipped_artifact_loads_and_rechecks_golden(controller):
    art = runtime.load(SHIPPED, platform="cpu")  # re-hashes files, re-runs the golden pairs
    m = art.manifest
    assert m.kind == "wbc" and m.entry == "step" and set(m.functions) == {"step", "init"}
    assert {"cpu", "cuda"} <= set(m.build.platforms)
    batch = {t.shape[0] for t in m.functions["step"].inputs}
    assert batch == {"B"}
    gains = Gains.from_model(training_model(controller.cfg))
    np.testing.assert_allclose(m.robot.kp, gains.kp)
    np.testing.assert_allclose(m.robot.kd, gains.kd)
    assert m.robot.control_dt == controller.cfg.ctrl_dt
    golden = np.load(SHIPPED / m.functions["step"].golden)
    assert golden["in/state/joint_pos"].shape[0] >= 8
    size = sum(p.stat().st_size for p in Path(SHIPPED).iterdir())
    assert size < 4 * 2**20  # small enough to ship in the repo
    assert json.loads((SHIPPED / "manifest.json").read_text())["build"]["git_commit"]


def default_precision_ops(exp) -> list[str]:
    """The matmuls / convolutions of a blob not pinned to HIGHEST (TF32 on an NVIDIA GPU)."""
    ops = [ln.strip() for ln in exp.mlir_module().splitlines()
           if "stablehlo.dot_general" in ln or "stablehlo.convolution" in ln]  # fmt: skip
    assert ops, "no matmul found: the check would pass vacuously"
    return [op[:160] for op in ops if "HIGHEST" not in op]


def test_shipped_artifact_pins_matmuls_to_full_precision():
    # A GPU at default precision computes float32 dots in TF32 and misses the CPU-recorded golden
    # pairs (3e-4 on an H100), so the loader refuses the artifact there.
    art = runtime.load(SHIPPED, platform="cpu")
    assert default_precision_ops(art.functions["step"].exported) == []


def test_shipped_artifact_stands_the_robot_through_the_runtime(controller):
    """ControlLoop + safety + sim driver (full collisions): stand up, then hold an EE target
    for a few seconds without falling, within a few cm."""
    art = runtime.load(SHIPPED, platform="cpu")
    pos = np.array([0.5, 0.0, 0.2])
    quat = np.asarray(commands.pointing_quat(controller.command_cfg, pos))
    ep = hold_target(art, controller.command_cfg, pos, quat, seconds=3.0, measure_seconds=1.0)
    assert not ep.fell, ep.reasons
    assert ep.ee_err < 0.05, ep


def test_shipped_artifact_on_the_hardware_stub(controller):
    """The same loop on the Unitree UDP stubs: the fake robot's estimator fills base_pos and
    base_lin_vel, the artifact stands the robot (no damping) for a second of policy."""
    art = runtime.load(SHIPPED, platform="cpu")
    fake = FakeRobot()
    clock = FakeClock()
    cfg = StubConfig(control_dt=art.manifest.robot.control_dt, reply_timeout=1.0)
    driver = UnitreeStubDriver(fake.b1_addr, fake.z1_addr, cfg, clock, estimator=fake.estimate)
    try:
        s = driver.observe()
        np.testing.assert_allclose(s.base_pos, fake.sim.observe().base_pos, atol=1e-9)
        safety = SafetyConfig.for_robot(art.manifest.robot, stand_up_seconds=0.2, **DEPLOY_SAFETY)
        pos = np.array([0.5, 0.0, 0.2])
        cmd = {"twist": np.zeros(3), "ee_pos": pos, "gripper": np.zeros(1),
               "ee_quat": np.asarray(commands.pointing_quat(controller.command_cfg, pos))}  # fmt: skip
        loop = ControlLoop(
            driver, ArtifactPolicy(art), safety, clock,
            lambda k, now: Operator(stand_up=k == 0, start_policy=k >= 12),
            lambda: (cmd, clock.now()),
        )  # fmt: skip
        log = loop.run(60)
    finally:
        driver.close()
        fake.close()
    assert not log.reasons and log.modes[-1] == Mode.POLICY
    # The policy lowers its trunk for this target (to ~0.31 m, as on the sim driver): standing.
    assert fake.sim.observe().base_pos[2] > FALL_HEIGHT
