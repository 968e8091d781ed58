"""The privileged target input: the same position at training and in the closed-loop eval."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from envs import robot
from envs.render import CameraConfig, CameraRenderer
from envs.scenes import make_scene
from skills.act.config import ACTSpec
from skills.data.episodes import EpisodeData
from skills.data.privileged import spawn_position, with_target
from skills.data.proprio import PRIVILEGED_QPOS, privileged_state, state_from_qpos
from skills.eval.rollout import ClosedLoopConfig, run_closed_loop
from wbc.controller import DecoupledController


def _qpos(yaw: float, root, target) -> np.ndarray:
    q = np.zeros(PRIVILEGED_QPOS)
    q[0:3] = root
    q[3], q[6] = np.cos(yaw / 2), np.sin(yaw / 2)
    q[7 : robot.RECORDED_QPOS] = np.linspace(-0.5, 0.5, robot.RECORDED_QPOS - 7)
    q[robot.RECORDED_QPOS :] = target
    return q


def test_the_target_is_seen_from_the_trunk_in_its_yaw_frame():
    # Facing world +y, a target 1 m along +y and 0.3 m below is 1 m ahead, 0.3 m down.
    q = _qpos(np.pi / 2, [1.0, 2.0, 0.5], [1.0, 3.0, 0.2])
    for xp in (np, jnp):
        s = np.asarray(privileged_state(xp.asarray(q)))
        np.testing.assert_allclose(s[-3:], [1.0, 0.0, -0.3], atol=1e-6)
        np.testing.assert_allclose(
            s[:-3], robot.proprio_from_qpos(q[: robot.RECORDED_QPOS]), atol=1e-6
        )
    # The world position and yaw of the root still never reach the policy: moving and turning
    # robot and target together leaves the state unchanged.
    moved = _qpos(np.pi / 2 + 1.0, [4.0, -2.0, 0.5], [0, 0, 0.2])
    c, s_ = np.cos(np.pi / 2 + 1.0), np.sin(np.pi / 2 + 1.0)
    moved[robot.RECORDED_QPOS :] = [4.0 + c * 1.0, -2.0 + s_ * 1.0, 0.2]
    np.testing.assert_allclose(
        state_from_qpos(moved, "privileged")[-3:], [1.0, 0.0, -0.3], atol=1e-6
    )
    with pytest.raises(ValueError, match="privileged proprio needs"):
        privileged_state(q[: robot.RECORDED_QPOS])


def test_the_spec_takes_the_widened_qpos():
    spec = ACTSpec(state_dim=robot.PROPRIO_SIZE + 3, action_dim=11, feature_dim=8, grid=(2, 2),
                   proprio="privileged")  # fmt: skip
    assert spec.qpos_dim == PRIVILEGED_QPOS
    with pytest.raises(ValueError, match="state_dim must be"):
        ACTSpec(state_dim=robot.PROPRIO_SIZE, action_dim=11, feature_dim=8, grid=(2, 2),
                proprio="privileged")  # fmt: skip


def _episode(task: str, seed: int, t: int = 3) -> EpisodeData:
    return EpisodeData(
        qpos=np.zeros((t, robot.RECORDED_QPOS), np.float32), qvel=np.zeros((t, 0), np.float32),
        images={}, action=np.zeros((t, 11), np.float32), task=task, split="id", seed=seed,
    )  # fmt: skip


class _Still:
    """Holds the first command and records what it was given."""

    def __init__(self, action):
        self.action, self.qpos = np.asarray(action, np.float32), []

    def reset(self):
        self.qpos = []

    def step(self, obs):
        self.qpos.append(np.asarray(obs.qpos).copy())
        return self.action, 0.0, False


def test_training_and_evaluation_give_the_same_target_position():
    (ep,) = with_target([_episode("ground_grasp", 7)])
    assert ep.qpos.shape == (3, PRIVILEGED_QPOS)
    pos = spawn_position(make_scene("ground_grasp"), 7, "id")
    np.testing.assert_array_equal(ep.qpos[:, robot.RECORDED_QPOS :], np.tile(pos, (3, 1)))

    scene = make_scene("ground_grasp")
    variant = scene.sample(7, "id")
    model, data = scene.build(variant)
    hold = np.zeros(11, np.float32)
    hold[3:6], hold[6] = (0.4, 0.0, 0.3), 1.0
    policy = _Still(hold)
    with CameraRenderer(model, CameraConfig(width=16, height=16, rate_hz=25.0)) as renderer:
        run_closed_loop(
            scene, variant, model, data, DecoupledController(), policy, renderer,
            ClosedLoopConfig(max_seconds=0.08, privileged_target=True),
        )  # fmt: skip
    assert len(policy.qpos) == 2
    for q in policy.qpos:
        assert q.shape == (PRIVILEGED_QPOS,)
        np.testing.assert_allclose(q[robot.RECORDED_QPOS :], pos, atol=1e-6)


def test_episodes_that_cannot_rebuild_their_target_are_named():
    with pytest.raises(ValueError, match="episode 0 has no task/seed"):
        with_target([_episode("ground_grasp", -1)])
    with pytest.raises(ValueError, match="no movable target"):
        with_target([_episode("door_open", 3)])
    wide = dataclasses.replace(_episode("ground_grasp", 3), qpos=np.zeros((3, 30), np.float32))
    with pytest.raises(ValueError, match="qpos width 30"):
        with_target([wide])


def test_hand_kinds_append_the_forward_kinematics():
    from skills.data.proprio import qpos_dim, state_dim, with_hand

    q = _qpos(0.3, [1.0, 2.0, 0.5], [2.0, 2.5, 0.1])
    hand = robot.hand_position(q[: robot.RECORDED_QPOS])
    s = state_from_qpos(q, "privileged_hand")
    np.testing.assert_allclose(s[:-3], privileged_state(q), atol=1e-6)
    np.testing.assert_allclose(s[-3:], hand, atol=1e-6)
    r = state_from_qpos(q[: robot.RECORDED_QPOS], "robot_hand")
    np.testing.assert_allclose(r[-3:], hand, atol=1e-6)
    assert len(s) == state_dim("privileged_hand", 0) == robot.PROPRIO_SIZE + 6
    assert len(r) == state_dim("robot_hand", 0) == robot.PROPRIO_SIZE + 3
    assert qpos_dim("robot_hand", 25) == robot.RECORDED_QPOS
    assert qpos_dim("privileged_hand", 28) == PRIVILEGED_QPOS
    assert with_hand("robot") == with_hand("robot_hand") == "robot_hand"
    assert with_hand("privileged") == "privileged_hand"
    with pytest.raises(ValueError, match="needs our robot's qpos"):
        with_hand("qpos")


def test_target_offsets_read_widened_episodes_as_they_are():
    from skills.data.privileged import target_offsets

    eps = [_episode("ground_grasp", 7), _episode("ground_grasp", 8, t=2)]
    offsets = target_offsets(eps)
    assert offsets.shape == (5, 3)
    np.testing.assert_array_equal(target_offsets(with_target(eps)), offsets)
