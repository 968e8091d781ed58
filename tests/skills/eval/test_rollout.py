"""Closed-loop skill rollouts: the loop acts as collection recorded, and reports how it ended."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from envs.render import CameraConfig, CameraRenderer
from envs.scenes import make_scene
from skills.eval.rollout import (
    END_SIGNAL,
    NON_FINITE,
    SOLVED_AT_START,
    TIMEOUT,
    ClosedLoopConfig,
    run_closed_loop,
)
from wbc.controller import DecoupledController
from wbc.teleop.experts.config import expert_config_for
from wbc.teleop.experts.registry import make_expert
from wbc.teleop.rollout import RolloutConfig, run_episode

SIZE, HZ = 24, 25.0


class Replay:
    """Sends recorded actions one per decision, then signals the end (a perfect skill)."""

    def __init__(self, actions, stop_after=None):
        self.actions = np.asarray(actions, np.float32)
        self.stop_after = len(self.actions) if stop_after is None else stop_after
        self.reset()

    def reset(self):
        self.i, self.qpos = 0, []

    def step(self, obs):
        assert set(obs.images) >= {"head", "wrist"}
        self.qpos.append(np.asarray(obs.qpos).copy())
        i = self.i
        self.i += 1
        stop = i >= self.stop_after
        return self.actions[min(i, len(self.actions) - 1)], float(stop), stop


@pytest.fixture(scope="module")
def button_demo():
    """A scripted button press through the decoupled controller, recorded at 25 Hz."""
    scene = make_scene("button_press")
    variant = scene.sample(3, "id")
    model, data = scene.build(variant)
    controller = DecoupledController()
    expert = make_expert(scene, variant, expert_config_for(controller), seed=3)
    cam = CameraConfig(width=SIZE, height=SIZE, rate_hz=HZ)
    with CameraRenderer(model, cam) as renderer:
        demo = run_episode(
            scene, variant, model, data, controller, expert, renderer, RolloutConfig(record_hz=HZ)
        )
    assert demo.success
    return scene, variant, demo


def _closed_loop(scene, variant, policy, **cfg):
    model, data = scene.build(variant)
    cam = CameraConfig(width=SIZE, height=SIZE, rate_hz=HZ)
    with CameraRenderer(model, cam) as renderer:
        return run_closed_loop(
            scene, variant, model, data, DecoupledController(), policy, renderer,
            ClosedLoopConfig(policy_hz=HZ, **cfg),
        )  # fmt: skip


def test_replayed_demo_starts_where_the_demo_started_and_succeeds(button_demo):
    scene, variant, demo = button_demo
    policy = Replay(demo.command)
    ep = _closed_loop(scene, variant, policy)
    # Same settle phase as collection: the policy's first observation is the demo's first frame.
    np.testing.assert_allclose(policy.qpos[0], demo.qpos[0], atol=1e-6)
    # One action per recorded frame, each held until the next frame: the demo's own commands
    # replayed at its frame rate press the button too, and the end signal closes the episode.
    assert ep.success and ep.end_reason == END_SIGNAL and not ep.false_early_stop
    assert ep.decisions == demo.length + 1
    np.testing.assert_array_equal(ep.actions, demo.command)
    assert ep.first_success_s is not None and ep.first_success_s <= ep.seconds
    assert ep.stop_delay_s == pytest.approx(ep.seconds - ep.first_success_s)
    assert ep.seconds == pytest.approx(demo.length / HZ)


def test_early_end_signal_is_a_false_early_stop(button_demo):
    scene, variant, demo = button_demo
    ep = _closed_loop(scene, variant, Replay(demo.command, stop_after=3))
    assert ep.end_reason == END_SIGNAL and not ep.success and ep.false_early_stop
    assert ep.stop_delay_s is None and ep.decisions == 4


def test_standing_still_times_out_and_non_finite_actions_end_the_episode(button_demo):
    scene, variant, demo = button_demo
    still = Replay(demo.command[:1], stop_after=10**6)
    ep = _closed_loop(scene, variant, still, max_seconds=0.4)
    assert ep.end_reason == TIMEOUT and not ep.success and ep.decisions == 10
    assert ep.seconds == pytest.approx(0.4)
    bad = demo.command[:2].copy()
    bad[1, 4] = np.nan
    ep = _closed_loop(scene, variant, Replay(bad, stop_after=10**6), max_seconds=1.0)
    assert ep.end_reason == NON_FINITE and ep.decisions == 2 and len(ep.actions) == 1


def test_policy_rate_must_divide_the_control_rate():
    with pytest.raises(ValueError, match="must divide control_hz"):
        ClosedLoopConfig(policy_hz=30.0)


class _AlreadyDone:
    """The scene with its detector holding from the start (e.g. a plate within resting reach)."""

    def __init__(self, scene):
        self._scene = scene

    def __getattr__(self, name):
        return getattr(self._scene, name)

    def success(self, model, data, variant):
        return True


def test_a_scene_solved_before_the_skill_acts_is_not_a_trial(button_demo):
    scene, variant, demo = button_demo
    policy = Replay(demo.command)
    ep = _closed_loop(_AlreadyDone(scene), variant, policy)
    assert ep.end_reason == SOLVED_AT_START and not ep.success and ep.decisions == 0
    assert policy.qpos == []  # the policy never stepped


def _front_x(model, data, skip_body: str) -> float:
    """World x of the robot's forward-most point: the corners of every robot geom's box."""
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3)
    best = -np.inf
    for g in range(model.ngeom):
        body = model.geom_bodyid[g]
        if model.body_rootid[body] == 0 or model.body(body).name == skip_body:
            continue  # the world's fixtures, and the plate (a child of the world)
        centre, half = model.geom_aabb[g][:3], model.geom_aabb[g][3:]
        points = data.geom_xpos[g] + (centre + corners * half) @ data.geom_xmat[g].reshape(3, 3).T
        best = max(best, float(points[:, 0].max()))
    return best


@pytest.mark.parametrize("controller", ["decoupled", "wbc"])
def test_the_settling_robot_stays_clear_of_the_nearest_button_plate(controller):
    """REST_FRONT_X bounds the finger tips through the settle phase, under both controllers, and
    the nearest plate of 200 seeds per split is not pressed before the skill acts."""
    import mujoco

    from envs.scenes.base import joint_qpos
    from envs.scenes.button_press import REST_FRONT_X
    from skills.eval.rollout import settle_command
    from wbc.controller import DEFAULT_WBC_CHECKPOINT, WholeBodyPolicyController

    scene = make_scene("button_press")
    ctl = DecoupledController() if controller == "decoupled" else WholeBodyPolicyController(
        DEFAULT_WBC_CHECKPOINT, arm_residual_gain=0.0)  # fmt: skip
    cfg = ClosedLoopConfig()
    for split in ("id", "ood"):
        variant = min(
            (scene.sample(s, split) for s in range(100000, 100200)), key=lambda v: v.post_x
        )
        model, data = scene.build(variant)
        scene.reset(model, data, variant)
        ctl.reset(model, data)
        hold = settle_command(scene, variant, model, data, ctl)
        substeps = int(round(1.0 / (cfg.control_hz * model.opt.timestep)))
        front, pressed = -np.inf, 0.0
        for _ in range(int(round(cfg.settle_seconds * cfg.control_hz))):
            data.ctrl[:] = ctl(data, hold)
            mujoco.mj_step(model, data, nstep=substeps)
            front = max(front, _front_x(model, data, "button"))
            pressed = max(pressed, joint_qpos(model, data, "button_press"))
        assert front <= REST_FRONT_X + 0.003, (controller, split, front)
        assert front < variant.face_x and pressed < 1e-3, (controller, split, front, pressed)
        assert not scene.success(model, data, variant)


def test_the_settling_robot_leaves_the_nearest_door_closed():
    """The door's sampler keeps the panel REST_CLEARANCE beyond the settling tips: the nearest
    door of 200 seeds per split stays shut through the WBC's settle phase."""
    import mujoco

    from envs.scenes.base import joint_qpos
    from envs.scenes.button_press import REST_FRONT_X
    from skills.eval.rollout import settle_command
    from wbc.controller import DEFAULT_WBC_CHECKPOINT, WholeBodyPolicyController

    scene = make_scene("door_open")
    ctl = WholeBodyPolicyController(DEFAULT_WBC_CHECKPOINT, arm_residual_gain=0.0)
    cfg = ClosedLoopConfig()
    for split in ("id", "ood"):
        variant = min(
            (scene.sample(s, split) for s in range(100000, 100200)), key=lambda v: v.door_x
        )
        model, data = scene.build(variant)
        scene.reset(model, data, variant)
        ctl.reset(model, data)
        hold = settle_command(scene, variant, model, data, ctl)
        substeps = int(round(1.0 / (cfg.control_hz * model.opt.timestep)))
        front, opened = -np.inf, 0.0
        for _ in range(int(round(cfg.settle_seconds * cfg.control_hz))):
            data.ctrl[:] = ctl(data, hold)
            mujoco.mj_step(model, data, nstep=substeps)
            front = max(front, _front_x(model, data, "door"))
            opened = max(opened, abs(joint_qpos(model, data, "door_hinge")))
        assert front <= REST_FRONT_X + 0.003 < variant.handle_face_x, (
            split,
            front,
            variant.handle_face_x,
        )
        assert opened < 1e-3, (split, opened)
