"""Rate consistency: a recorded episode has one action per frame, frame i's action is the
command sent from frame i's control step on, and a policy trained on it acts at the recorded
rate (each action held for control_hz / fps control steps)."""

import numpy as np
import pytest

from envs.scenes import make_scene
from runtime.skill import hold_steps
from skills.data.episodes import EpisodeData, read_episode, write_episode
from wbc.controller import DecoupledController
from wbc.teleop.experts.config import expert_config_for
from wbc.teleop.experts.registry import make_expert
from wbc.teleop.rollout import RolloutConfig, run_episode


class _Spy:
    """The low-level controller, recording the command it is given at every control step."""

    def __init__(self, inner):
        self.inner, self.sent = inner, []

    def reset(self, model, data):
        self.inner.reset(model, data)

    def __call__(self, data, command):
        self.sent.append(np.asarray(command.to_array(), np.float32))
        return self.inner(data, command)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A tiny tabletop demo as collect_demos records it (25 Hz frames, 50 Hz control)."""
    scene = make_scene("tabletop_grasp")
    v = scene.sample(0, "id")
    model, data = scene.build(v)
    spy = _Spy(DecoupledController())
    expert = make_expert(scene, v, expert_config_for(spy.inner), seed=0)
    cfg = RolloutConfig(record_hz=25.0, max_seconds=2.0, settle_seconds=0.1)
    r = run_episode(scene, v, model, data, spy, expert, None, cfg)
    path = tmp_path_factory.mktemp("rate") / "episode_0.hdf5"
    blank = {"head": np.zeros((r.length, 4, 4, 3), np.uint8)}  # no renderer: layout only
    write_episode(path, EpisodeData(qpos=r.qpos, qvel=r.qvel, images=blank, action=r.command,
                                    command=r.command, task=scene.name, fps=cfg.record_hz))  # fmt: skip
    settle = int(round(cfg.settle_seconds * cfg.control_hz))
    return read_episode(path, images=False), np.stack(spy.sent[settle:]), cfg


def test_one_action_per_frame_from_that_frames_control_step(recorded):
    ep, sent, cfg = recorded
    k = cfg.record_every
    assert k == hold_steps(ep.fps, cfg.control_hz) == 2 and ep.fps == 25.0
    assert ep.action.shape == (ep.length, 11) and ep.qpos.shape[0] == ep.length
    assert len(sent) >= (ep.length - 1) * k + 1  # the frames span the control steps sent
    # frame i's action is the command the robot got at frame i's time (control step i * k)
    np.testing.assert_array_equal(sent[::k][: ep.length], ep.action)


def test_the_command_is_held_until_the_next_frame(recorded):
    ep, sent, cfg = recorded
    k = cfg.record_every
    for i in range(ep.length - 1):
        np.testing.assert_array_equal(
            sent[i * k : (i + 1) * k], np.repeat(ep.action[i : i + 1], k, 0)
        )


def test_hold_steps():
    assert hold_steps(25.0, 50.0) == 2 and hold_steps(50.0, 50.0) == 1 and hold_steps(10, 50) == 5
    with pytest.raises(ValueError, match="does not divide"):
        hold_steps(30.0, 50.0)
    with pytest.raises(ValueError, match="does not divide"):
        hold_steps(100.0, 50.0)
    with pytest.raises(ValueError, match="unknown"):
        hold_steps(None, 50.0)
