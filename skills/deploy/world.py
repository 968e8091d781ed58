"""The deployed house: scene variant, scene graph, C MuJoCo model, driver, WBC and recorder.

`build_world` assembles what `experiments/deploy.py` runs: the house variant (its graph exported
with `skills.planner.builder.export_scenes`, so the planner sees exactly the built objects), its
model with full collisions plus a camera that follows the trunk, a runtime driver (the sim
driver, or the Unitree stub whose fake robot integrates the same model), the WBC as the runtime
loop's policy, and a `RuntimeRobot` whose observers record the task's per-step detectors and a
video. The WBC is the exported artifact when the artifact folder has one (`runtime.load` +
`ArtifactPolicy`); otherwise, if allowed, the training checkpoint in-process (`ControllerPolicy`).
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from envs import robot
from envs.scenes import make_scene
from envs.scenes.house import STAGES, TASKS, base_pose, latch
from runtime.clock import FakeClock
from runtime.drivers.sim import MujocoDriver, SimConfig
from runtime.robot_io import robot_spec
from runtime.safety import SafetyConfig
from skills.deploy.robot import (
    HOLD,
    TWIST_KEY,
    ControllerPolicy,
    RuntimeRobot,
    actuator_gains,
)
from wbc.command import Command
from wbc.controller import DEFAULT_WBC_CHECKPOINT, DEMO_ARM_RESIDUAL_GAIN
from wbc.export.sim2sim import DEPLOY_SAFETY

log = logging.getLogger("deploy")
TRACK_CAMERA = "deploy_track"
ARTIFACT_DIRS = ("wbc/artifact", "wbc")  # under the artifact folder, first match wins
DRIVERS = ("sim", "stub")
# The safety overrides the shipped WBC deploys with (`wbc.export.sim2sim.DEPLOY_SAFETY`: the
# target step that keeps its arm under the Z1's rated speed), and the stale-command gate on the
# twist entry this robot sends.
SAFETY = {**DEPLOY_SAFETY, "zero_on_stale": (TWIST_KEY,)}
STUB_REPLY_TIMEOUT = 0.5  # s of wall time per UDP answer (see `_stub_driver`)
WBC_PATHS = ("auto", "artifact", "in-process")


@dataclasses.dataclass(frozen=True)
class WorldConfig:
    """The deployed house and how its robot is driven.

    Attributes:
      task: the house task whose detectors are recorded, trash|shelf ("" = the caller decides,
        e.g. from the instruction; `build_world` needs one).
      seed: the house variant's seed (its scene graph is exported for the planner).
      split: the variant's split.
      driver: sim (C MuJoCo in-process) or stub (Unitree B1/Z1 over loopback UDP to a fake robot
        that integrates the same model).
      wbc: auto (the artifact if present, else in-process), artifact (required) or in-process.
      artifacts: folder with `wbc/artifact/` (or `wbc/`) and `skills/<skill>/` artifacts.
      wbc_checkpoint: the training checkpoint of the in-process WBC.
      arm_residual_gain: the in-process WBC's arm residual scale (1: as trained); default the
        demonstrations' (`wbc.controller.DEMO_ARM_RESIDUAL_GAIN`), the arm the learned skills were
        trained through (an artifact carries its own: `experiments/export.py shipped`).
      start: the waypoint the robot starts at ("" = the house's spawn pose, hallway/start).
      camera: the video's camera (deploy_track follows the trunk from above; head_cam, wrist_cam).
      video_fps: frames per second of the video (0 = no video).
      detector_hz: rate of the detector log.
      skill_image_size: side of the learned skills' camera images (their demonstrations').
    """

    task: str = ""
    seed: int = 0
    split: str = "id"
    driver: str = "sim"
    wbc: str = "auto"
    artifacts: Path = DEFAULT_WBC_CHECKPOINT.parent
    wbc_checkpoint: Path = DEFAULT_WBC_CHECKPOINT
    arm_residual_gain: float = DEMO_ARM_RESIDUAL_GAIN
    start: str = ""
    camera: str = TRACK_CAMERA
    video_fps: float = 5.0
    detector_hz: float = 10.0
    skill_image_size: int = 128

    def __post_init__(self):
        if self.task not in ("", *TASKS):
            raise ValueError(f"--task must be one of {TASKS}, got {self.task!r}")
        if self.driver not in DRIVERS:
            raise ValueError(f"--driver must be one of {DRIVERS}, got {self.driver!r}")
        if self.wbc not in WBC_PATHS:
            raise ValueError(f"--wbc must be one of {WBC_PATHS}, got {self.wbc!r}")
        if not self.detector_hz > 0 or self.video_fps < 0:
            raise ValueError("--detector-hz must be > 0 and --video-fps >= 0")


def house_model(scene, variant) -> mujoco.MjModel:
    """The house with its HOME key and a camera that follows the trunk's position.

    The camera looks down at the trunk from above the walls (the house has no ceiling), so no
    wall hides the robot in any room; its orientation stays fixed in the world.
    """
    spec = scene.keyed_spec(variant)
    offset = np.array([-1.2, -1.2, 3.2])
    look = -offset / np.linalg.norm(offset)
    right = np.cross(look, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    spec.body(robot.TRUNK_BODY).add_camera(
        name=TRACK_CAMERA, pos=offset, mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACK,
        xyaxes=[*right, *np.cross(-look, right)],
    )  # fmt: skip
    return spec.compile()


def wbc_artifact_dir(artifacts: Path) -> Path | None:
    for rel in ARTIFACT_DIRS:
        if (Path(artifacts) / rel / "manifest.json").is_file():
            return Path(artifacts) / rel
    return None


def wbc_policy(cfg: WorldConfig, model, data) -> tuple[Any, SafetyConfig, Any, str, str]:
    """(policy, safety config, its command frame config, "artifact" | "in-process", source)."""
    found = wbc_artifact_dir(cfg.artifacts)
    if found is None and cfg.wbc == "artifact":
        looked = [str(Path(cfg.artifacts) / r / "manifest.json") for r in ARTIFACT_DIRS]
        raise FileNotFoundError(f"--wbc artifact: no WBC artifact, looked for {looked}")
    if found is not None and cfg.wbc != "in-process":
        import runtime
        from runtime.policy import ArtifactPolicy
        from wbc.task.config import CommandConfig

        art = runtime.load(found)
        # The artifact's own limits (its manifest's safety section), with the stale-command gate
        # on the twist entry this robot sends.
        safety = SafetyConfig.from_manifest(
            art.manifest, str(found / "manifest.json"), zero_on_stale=(TWIST_KEY,)
        )
        return ArtifactPolicy(art), safety, CommandConfig(), "artifact", str(found)
    from wbc.controller import WholeBodyPolicyController
    from wbc.task.kinematics import training_model

    controller = WholeBodyPolicyController(cfg.wbc_checkpoint, cfg.arm_residual_gain)
    kp, kd = actuator_gains(training_model(controller.cfg))
    spec = robot_spec(tuple(kp), tuple(kd), controller.cfg.ctrl_dt)
    safety = SafetyConfig.for_robot(spec, **SAFETY)
    policy = ControllerPolicy(controller, model, data, kp, kd)
    return policy, safety, controller.command_cfg, "in-process", str(cfg.wbc_checkpoint)


def hand_hold(model: mujoco.MjModel, data: mujoco.MjData, command_cfg) -> Command:
    """Stand still with the hand where it is now, in the WBC's command frame."""
    from wbc.controller import command_frame

    idx = robot.RobotIndex.from_model(model)
    origin, frame_rot = command_frame(data, idx.trunk_body, command_cfg)
    ee_pos = frame_rot.T @ (data.site_xpos[idx.ee_site] - origin)
    ee_rot = frame_rot.T @ data.site_xmat[idx.ee_site].reshape(3, 3)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, ee_rot.reshape(-1))
    return dataclasses.replace(
        HOLD, ee_pos=ee_pos.astype(np.float32), ee_quat=quat.astype(np.float32)
    )


def place_robot(model: mujoco.MjModel, data: mujoco.MjData, x: float, y: float, yaw: float):
    """Stand the robot (as reset) at (x, y) facing `yaw`, at rest."""
    a = model.jnt_qposadr[model.joint(robot.ROOT_JOINT).id]
    v = model.jnt_dofadr[model.joint(robot.ROOT_JOINT).id]
    data.qpos[a : a + 2] = (x, y)
    data.qpos[a + 3 : a + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    data.qvel[v : v + 6] = 0.0
    mujoco.mj_forward(model, data)


class Recorder:
    """Robot observer: the task's detector states at `detector_hz` and video frames at `fps`."""

    def __init__(self, scene, variant, model, data, render, out: Path, cfg: WorldConfig, dt):
        self.scene, self.variant, self.model, self.data, self.render = (
            scene, variant, model, data, render,
        )  # fmt: skip
        self.stages = STAGES[variant.task]
        self.latched = (False,) * len(self.stages)
        self.first: dict[str, float] = {}
        self._det_every = max(1, round(1.0 / (cfg.detector_hz * dt)))
        self._vid_every = max(1, round(1.0 / (cfg.video_fps * dt))) if cfg.video_fps else 0
        self._camera, self._fps = cfg.camera, cfg.video_fps
        self._log = open(out / "detectors.jsonl", "w")  # noqa: SIM115 - closed by close()
        self._video_path, self._writer, self._ticks, self.frames = out / "video.mp4", None, 0, 0

    @property
    def video_name(self) -> str | None:
        return self._video_path.name if self.frames else None

    def __call__(self, rob: RuntimeRobot) -> None:
        if self._ticks % self._det_every == 0:
            now = self.scene.stage_states(self.model, self.data, self.variant)
            self.latched = latch(self.latched, now)
            for s, done in zip(self.stages, self.latched, strict=True):
                if done and s not in self.first:
                    self.first[s] = round(rob.time(), 3)
            x, y, yaw = base_pose(self.model, self.data)
            line = {"t": round(rob.time(), 3), "now": now,
                    "latched": dict(zip(self.stages, self.latched, strict=True)),
                    "base": [round(x, 3), round(y, 3), round(yaw, 3)], "mode": rob.mode.name}  # fmt: skip
            self._log.write(json.dumps(line) + "\n")
        if self._vid_every and self._ticks % self._vid_every == 0:
            self._frame()
        self._ticks += 1

    def _frame(self) -> None:
        try:
            rgb = self.render(self._camera)
        except Exception as e:  # noqa: BLE001 - no GL: the run goes on without a video
            log.warning("no video: rendering %s failed (%s)", self._camera, e)
            self._vid_every = 0
            return
        if self._writer is None:
            import imageio_ffmpeg

            h, w = rgb.shape[:2]
            self._writer = imageio_ffmpeg.write_frames(
                str(self._video_path), (w, h), fps=self._fps, macro_block_size=1
            )
            self._writer.send(None)
        self._writer.send(np.ascontiguousarray(rgb))
        self.frames += 1

    def summary(self) -> dict[str, Any]:
        return {
            "stages": list(self.stages),
            "latched": dict(zip(self.stages, self.latched, strict=True)),
            "first_s": self.first,
        }

    def close(self) -> None:
        self._log.close()
        if self._writer is not None:
            self._writer.close()
            self._writer = None


@dataclasses.dataclass
class World:
    task: str
    variant: Any
    graph: Any
    robot: RuntimeRobot
    recorder: Recorder
    wbc_path: str
    wbc_source: str
    hold: Any  # () -> Command: stand still, the hand where it is
    _close: list

    def close(self) -> None:
        self.recorder.close()
        for c in self._close:
            c()


def build_world(cfg: WorldConfig, out: Path) -> World:
    """The house of `cfg` with its robot (see the module docstring); artifacts go to `out`."""
    from envs.render import CameraConfig, CameraRenderer, ensure_headless_gl
    from skills.planner.builder import export_scenes, from_layout
    from skills.planner.scene_graph import SceneGraph

    if not cfg.task:
        raise ValueError(f"WorldConfig.task must be one of {TASKS} to build the house")
    ensure_headless_gl()
    scene = make_scene("house", task=cfg.task)
    variant = scene.sample(cfg.seed, cfg.split)
    export_scenes([from_layout(scene.scene_graph(variant))], out / "graph.json")
    graph = SceneGraph.load(out / "graph.json")
    model = house_model(scene, variant)
    clock = FakeClock()
    closers: list = []
    if cfg.driver == "sim":
        sim = MujocoDriver(model, SimConfig(), clock=clock)
    else:
        from runtime.drivers.stub import FakeRobot

        fake = FakeRobot(model)  # integrates the model at the SDK's rate (its own timestep)
        sim = fake.sim
        closers.append(fake.close)
    scene.reset(sim.model, sim.data, variant)
    if cfg.start:
        if not graph.is_waypoint(cfg.start):
            raise ValueError(f"--start {cfg.start!r} is not a waypoint of the house graph")
        place_robot(sim.model, sim.data, *graph.waypoint(cfg.start).pose.as_tuple())
    driver = sim if cfg.driver == "sim" else _stub_driver(fake, clock)
    if driver is not sim:
        closers.insert(0, driver.close)
    policy, safety, command_cfg, path, source = wbc_policy(cfg, sim.model, sim.data)
    if abs(safety.control_dt - driver_dt(cfg)) > 1e-9:
        raise ValueError(f"the WBC runs at {safety.control_dt} s, the driver at {driver_dt(cfg)} s")
    closers.append(sim.close)
    recorder = Recorder(scene, variant, sim.model, sim.data, sim.render, out, cfg,
                        safety.control_dt)  # fmt: skip

    # The learned skills' cameras, rendered as the demonstrations were (`envs.render`: the same
    # cameras, debug sites hidden) at the demonstrations' size; keys are the skills' camera names.
    cameras = CameraRenderer(
        sim.model,
        CameraConfig(width=cfg.skill_image_size, height=cfg.skill_image_size, rate_hz=25.0),
    )
    closers.append(cameras.close)

    def images() -> dict[str, np.ndarray]:
        return cameras.render(sim.data)[0]

    rob = RuntimeRobot(
        driver, policy, safety, clock, lambda: base_pose(sim.model, sim.data),
        observers=[recorder], images=images,
    )  # fmt: skip

    def hold() -> Command:
        return hand_hold(sim.model, sim.data, command_cfg)

    return World(cfg.task, variant, graph, rob, recorder, path, source, hold, closers)


def _stub_driver(fake, clock):
    """The Unitree stub talking to `fake` (after its state is set: the handshake reads it); the
    fake robot's simulator stands in for the state estimator (base position and velocity)."""
    from runtime.drivers.stub import StubConfig, UnitreeStubDriver

    # The house runs on a FakeClock: a reply that is late in wall time (a busy CPU, the fake
    # robot's thread waiting for the GIL) is not late in robot time, so the driver waits for it
    # instead of reporting a stale state; a dead link still ends in damping.
    cfg = StubConfig(reply_timeout=STUB_REPLY_TIMEOUT)
    return UnitreeStubDriver(fake.b1_addr, fake.z1_addr, cfg, clock=clock, estimator=fake.estimate)


def driver_dt(cfg: WorldConfig) -> float:
    from runtime.drivers.stub import StubConfig

    return SimConfig().control_dt if cfg.driver == "sim" else StubConfig().control_dt
