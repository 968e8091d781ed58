"""Replaying a recorded VR stream drives the sim through the low-level controller; the scripted
expert completes a tabletop grasp."""

import numpy as np
import pytest

from envs import robot
from envs.scenes import make_scene
from wbc.teleop import TeleopConfig, VRStreamSource
from wbc.teleop.experts.registry import make_expert
from wbc.teleop.rollout import RolloutConfig, run_episode

ctl = pytest.importorskip("wbc.controller", reason="needs the lead's wbc/controller.py")
FIXTURE = "tests/wbc/teleop/data/vuer_stream_small.jsonl"


class StreamOperator:
    """A VR stream replay in the rollout's operator seat (it ignores sim state)."""

    def __init__(self, path):
        self.src = VRStreamSource(path, TeleopConfig(heading_frame=True))

    def reset(self, model, data):
        return self.src.reset()

    def command(self, t, model, data):
        return self.src.command(t)

    @property
    def finished(self):
        return self.src.finished


def test_stream_replay_drives_the_sim():
    scene = make_scene("tabletop_grasp")
    v = scene.sample(0, "id")
    model, data = scene.build(v)
    ee = model.site(robot.EE_SITE).id
    r = run_episode(scene, v, model, data, ctl.DecoupledController(), StreamOperator(FIXTURE), None,
                    RolloutConfig(record_hz=25.0, max_seconds=3.0))  # fmt: skip
    # The stream moves the right wrist 10 cm forward (x 1.5 -> 15 cm EE) and closes the gripper.
    assert r.command[-1, 3] - r.command[0, 3] == pytest.approx(0.15, abs=0.01)
    assert r.command[-1, -1] == 1.0
    idx = robot.RobotIndex.from_model(model)
    fingers = data.qpos[idx.finger_qpos]
    assert np.all(fingers < 0.5 * robot.GRIPPER_OPEN)  # jaws closed in the sim
    assert data.site_xpos[ee][0] > 0.6  # the arm reached forward


def test_scripted_expert_grasps():
    scene = make_scene("tabletop_grasp")
    v = scene.sample(0, "id")
    model, data = scene.build(v)
    expert = make_expert(scene, v, seed=0)
    cfg = RolloutConfig(stop_after_success=False)  # the whole script, withdrawal included
    r = run_episode(scene, v, model, data, ctl.DecoupledController(), expert, None, cfg)
    assert r.success and expert.finished


def test_a_grasp_demo_ends_once_the_object_has_been_held():
    """Non-latching scenes: the demo ends `tail_seconds` after the detector has held for
    `success_hold_seconds`, with the object still lifted (the end label marks the grasp)."""
    base = make_scene("tabletop_grasp")
    v = base.sample(0, "id")
    runs = {}
    for stop in (True, False):
        model, data = base.build(v)
        expert = make_expert(base, v, seed=0)
        cfg = RolloutConfig(stop_after_success=stop)
        r = run_episode(base, v, model, data, ctl.DecoupledController(), expert, None, cfg)
        runs[stop] = (r, base.success(model, data, v))
    (short, held_at_end), (full, _) = runs[True], runs[False]
    assert short.success and held_at_end and full.success
    n = short.length
    assert n < full.length
    np.testing.assert_array_equal(short.qpos, full.qpos[:n])
    window = cfg.success_hold_seconds + cfg.tail_seconds + 2 / cfg.record_hz
    assert short.seconds - short.first_success_s <= window
    with pytest.raises(ValueError, match="success_hold_seconds"):
        RolloutConfig(success_hold_seconds=-1.0)


class _Watched:
    """The scene, counting detector calls until it first fires (one per recorded frame)."""

    def __init__(self, scene):
        self._scene, self.calls, self.fired_at = scene, 0, None

    def __getattr__(self, name):
        return getattr(self._scene, name)

    def success(self, model, data, variant):
        ok = self._scene.success(model, data, variant)
        self.calls += 1
        if ok and self.fired_at is None:
            self.fired_at = self.calls - 1  # the recorded frame it fired on
        return ok


def test_a_latching_demo_ends_at_the_press():
    base = make_scene("button_press")
    v = base.sample(5, "id")
    runs = {}
    for stop in (True, False):
        scene = _Watched(base)
        model, data = base.build(v)
        expert = make_expert(base, v, seed=5)
        cfg = RolloutConfig(stop_after_success=stop)
        r = run_episode(scene, v, model, data, ctl.DecoupledController(), expert, None, cfg)
        runs[stop] = (r, expert.finished, scene.fired_at)
    (short, short_done, fired), (full, full_done, _) = runs[True], runs[False]
    assert short.success and full.success and full_done and not short_done
    # the same episode up to the cut (deterministic physics), cut before the expert withdrew
    n = short.length
    assert n < full.length
    np.testing.assert_array_equal(short.qpos, full.qpos[:n])
    # it ends tail_seconds after the press (the last frames, the end label, hold the event)
    assert fired is not None and n - 1 - fired <= cfg.tail_seconds * cfg.record_hz + 1


def test_record_rate_must_divide_the_control_rate():
    assert RolloutConfig(record_hz=25.0).record_every == 2
    for hz in (30.0, 100.0, 0.0):
        with pytest.raises(ValueError, match="RolloutConfig record_hz / control_hz"):
            RolloutConfig(record_hz=hz)


class _AlreadyDone(_Watched):
    def success(self, model, data, variant):
        return True


def test_a_scene_solved_before_the_operator_acts_is_no_demonstration():
    base = make_scene("button_press")
    v = base.sample(5, "id")
    model, data = base.build(v)
    expert = make_expert(base, v, seed=5)
    cfg = RolloutConfig(max_seconds=0.5)
    r = run_episode(
        _AlreadyDone(base), v, model, data, ctl.DecoupledController(), expert, None, cfg
    )
    assert not r.success
