"""An exported deploy step driven by the loop: by-name joint reordering, carry, commands, sim."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax import export

from runtime import robot_io
from runtime.artifact import ArtifactFields, load, write_artifact
from runtime.clock import FakeClock
from runtime.drivers.sim import MujocoDriver
from runtime.loop import ControlLoop
from runtime.manifest import ArtifactError, CameraSpec
from runtime.policy import ArtifactPolicy, camera_input
from runtime.safety import Mode, Operator, SafetyConfig

N = len(robot_io.POLICY_JOINTS)
# The artifact's policy order: arm first, then legs (a reordering the runtime must undo by name).
ORDER = np.r_[12:18, 0:12]
LIMITS = ("q_min", "q_max", "dq_max", "tau_max")


def _permuted(spec, safety):
    """The robot and safety sections in ORDER (the arm's joint limits tightened a little, so a
    limit read in the wrong order shows)."""
    joints = tuple(np.array(spec.policy_joints)[ORDER])
    per = {f: tuple(np.array(getattr(spec, f))[ORDER].tolist()) for f in
           ("default_pose", "action_scale", *LIMITS, "kp", "kd")}  # fmt: skip
    sdk = tuple(int(i) for i in robot_io.index_map(joints, spec.sdk_joints))
    tight = np.where(np.arange(N) < 6, 0.9, 1.0)  # the arm: first in ORDER
    lim = {f: tuple((np.array(getattr(safety, f))[ORDER] * tight).tolist()) for f in LIMITS}
    return (
        dataclasses.replace(spec, policy_joints=joints, policy_to_sdk=sdk, **per),
        dataclasses.replace(safety, **lim),
    )


def step(params, inputs):
    """Hold the default pose, nudged by the twist command; count calls in a carry."""
    b = inputs["state/joint_pos"].shape[0]
    offset = 0.1 * inputs["command/twist"][:, :1]  # (B, 1)
    target = params["default"][None] + offset + 0.0 * inputs["state/joint_pos"]
    gains = lambda g: jnp.broadcast_to(g[None], (b, g.shape[0]))  # noqa: E731
    return {
        "joint_target": target, "kp": gains(params["kp"]), "kd": gains(params["kd"]),
        "gripper_target": jnp.full((b, 1), 0.03), "carry/count": inputs["carry/count"] + 1.0,
    }  # fmt: skip


def init(params, inputs):
    return {"carry/count": jnp.full((1, 1), 100.0)}


def _write(directory, robot_spec, omit=()):
    """Export `step` (minus the outputs in `omit`) and `init`, write and load the artifact."""
    spec, safety = _permuted(robot_spec, robot_io.safety_spec(0.05, 0.8, 0.3))
    w = {"default": np.array(spec.default_pose, np.float32), "kp": np.array(spec.kp, np.float32),
         "kd": np.array(spec.kd, np.float32)}  # fmt: skip

    def step_fn(params, inputs):
        return {k: v for k, v in step(params, inputs).items() if k not in omit}

    (b,) = export.symbolic_shape("B")
    f32 = lambda *s: jax.ShapeDtypeStruct(s, jnp.float32)  # noqa: E731
    p_specs = {k: f32(*v.shape) for k, v in w.items()}
    ins = {"state/joint_pos": f32(b, N), "command/twist": f32(b, 3), "carry/count": f32(b, 1)}
    exp = {"step": export.export(jax.jit(step_fn))(p_specs, ins),
           "init": export.export(jax.jit(init))(p_specs, {})}  # fmt: skip
    g_in = {"state/joint_pos": np.zeros((2, N), np.float32), "command/twist": np.ones((2, 3), np.float32),
            "carry/count": np.zeros((2, 1), np.float32)}  # fmt: skip
    golden = {"step": (g_in, {k: np.asarray(v) for k, v in step_fn(w, g_in).items()}),
              "init": ({}, {k: np.asarray(v) for k, v in init(w, {}).items()})}  # fmt: skip
    fields = ArtifactFields(kind="wbc", name="hold", git_commit="0" * 40, config_hash="0" * 64,
                            entry="step", robot=spec, safety=safety)  # fmt: skip
    write_artifact(directory, exp, {"step": w, "init": w}, fields, golden)
    return load(directory)


@pytest.fixture(scope="module")
def art(tmp_path_factory, robot_spec):
    return _write(tmp_path_factory.mktemp("policy") / "hold", robot_spec)


def _state():
    return robot_io.RobotState(
        joint_pos=robot_io.default_pose(), joint_vel=np.zeros(N), joint_tau=np.zeros(N),
        gripper_pos=0.04, base_quat=np.array([1.0, 0, 0, 0]), base_gyro=np.zeros(3),
        base_acc=np.zeros(3), foot_contact=np.ones(4, bool), stamp=0.0, tick=0,
    )  # fmt: skip


def test_outputs_in_runtime_order_with_commands_and_carry(art, gains):
    policy = ArtifactPolicy(art)
    out = policy(_state(), {"twist": np.array([0.5, 0.0, 0.0])})
    np.testing.assert_allclose(out.q, robot_io.default_pose() + 0.05, atol=1e-6)
    np.testing.assert_allclose(out.kp, gains.kp)
    assert out.gripper == pytest.approx(0.03)
    policy(_state(), {"twist": np.zeros(3)})
    assert policy._carry["carry/count"][0, 0] == 102.0  # from init's 100, one per call
    policy.reset()
    assert policy._carry["carry/count"][0, 0] == 100.0
    with pytest.raises(KeyError, match="twist"):
        policy(_state(), {})


def test_missing_required_output_is_named(tmp_path, robot_spec):
    broken = _write(tmp_path / "no_gripper", robot_spec, omit=("gripper_target",))
    with pytest.raises(ArtifactError, match="gripper_target"):
        ArtifactPolicy(broken)


def test_safety_limits_read_from_the_manifest_in_runtime_order(art, robot_spec):
    """The artifact lists its arm first with tighter arm limits: the safety layer gets them by
    joint name, with the manifest's thresholds."""
    cfg = SafetyConfig.from_manifest(art.manifest)
    own = SafetyConfig.for_robot(robot_spec)
    for f in LIMITS:
        np.testing.assert_allclose(getattr(cfg, f)[:12], getattr(own, f)[:12])
        np.testing.assert_allclose(getattr(cfg, f)[12:], 0.9 * np.asarray(getattr(own, f)[12:]))
    np.testing.assert_allclose(cfg.default_pose, robot_io.default_pose())
    np.testing.assert_allclose(cfg.stand_kp, robot_spec.kp)
    assert (cfg.max_target_step, cfg.max_tilt, cfg.min_base_height) == (0.05, 0.8, 0.3)


def test_artifact_policy_stands_the_sim_robot(art):
    clock = FakeClock()
    cfg = SafetyConfig.from_manifest(art.manifest, stand_up_seconds=0.5)
    ready = int(np.ceil(cfg.stand_up_seconds / cfg.control_dt)) + 1
    op = lambda k, now: Operator(stand_up=k == 0, start_policy=k >= ready)  # noqa: E731
    driver = MujocoDriver(clock=clock)
    loop = ControlLoop(driver, ArtifactPolicy(art), cfg, clock, op,
                       lambda: ({"twist": np.zeros(3)}, clock.now()))  # fmt: skip
    log = loop.run(100)
    assert not log.reasons and log.modes[-1] == Mode.POLICY
    assert driver.data.qpos[2] == pytest.approx(0.46, abs=0.03)


def test_camera_input_normalises_at_the_declared_resolution():
    cam = CameraSpec("head_cam", height=4, width=6, mean=(0.5, 0.5, 0.5), std=(0.25, 0.25, 0.5))
    rgb = np.full((4, 6, 3), 255, np.uint8)
    x = camera_input(rgb, cam)
    assert x.shape == (1, 4, 6, 3) and x.dtype == np.float32
    np.testing.assert_allclose(x[0, 0, 0], [2.0, 2.0, 1.0])
    with pytest.raises(ValueError, match="head_cam"):
        camera_input(np.zeros((6, 4, 3), np.uint8), cam)
