"""Deployed policy: one compiled call, no retrace across steps / texts, parity with training."""

from __future__ import annotations

import dataclasses

import jax
import mujoco
import numpy as np
import pytest

from envs import robot
from runtime.skill import ChunkExecutor
from skills.act.checkpoint import CheckpointError, load_checkpoint
from skills.act.config import ACTConfig
from skills.act.model import PolicyInputs
from skills.act.policy import SkillObservation, SkillRunner, load_policy
from skills.data.dataset import load_dataset
from skills.data.episodes import read_episode


@pytest.fixture(scope="module")
def policy_and_run(smoke_run):
    cfg, summary = smoke_run
    run = cfg.runs_dir / summary["run_dir"].split("/")[-1]
    return load_policy(run, max_traces=1), run, cfg


def _obs(ep, t):
    return SkillObservation(images={c: ep.images[c][t] for c in ep.cameras}, qpos=ep.qpos[t])


def test_inference_traces_once(policy_and_run):
    policy, run, cfg = policy_and_run
    ep = read_episode(sorted(cfg.data.glob("episode_*.hdf5"))[0])
    outs = []
    texts = ["red ball", "blue box", "red ball", "a door", "x"]
    for t, text in zip(range(0, 30, 6), texts, strict=True):
        actions, end = policy(_obs(ep, t), [text])
        outs.append(actions)
        assert actions.shape == (policy.chunk_size, 11) and end.shape == (policy.chunk_size,)
        assert np.all((end >= 0) & (end <= 1)) and np.all(np.isfinite(actions))
    assert not np.allclose(outs[0], outs[1])
    # A different image size is a new trace: the guard is live and raises.
    small = SkillObservation(
        images={c: ep.images[c][0, :16, :16] for c in ep.cameras}, qpos=ep.qpos[0]
    )
    with pytest.raises(AssertionError, match="trace"):
        policy(small, ["red ball"])


def test_inference_matches_training_path(policy_and_run):
    """The policy on raw images equals the model on the cached features the trainer used."""
    policy, run, cfg = policy_and_run
    ds = load_dataset(cfg.data, images=False)
    b = policy.backbone
    cache, built = b.feature_cache(ds.paths, cameras=policy.cfg.cameras, cache_root=cfg.cache_dir)
    assert not built
    ep = read_episode(ds.paths[2])
    t = 11
    row = sum(e.length for e in ds.episodes[:2]) + t
    text = ep.task_texts[0]
    actions, end = policy(_obs(ep, t), [text])
    stats = policy.norm_stats
    assert policy.spec.proprio == "robot" and policy.fps == 25.0
    state = robot.proprio_from_qpos(ep.qpos[t])  # the training arrays' state of this frame
    inputs = PolicyInputs(
        state=stats["state"].normalize(state)[None].astype(np.float32),
        features=np.asarray(cache.features[row])[None],
        text_emb=b.text_embeddings([text])[None],
    )
    out, _ = policy.model.apply({"params": policy.params}, inputs, train=False)
    np.testing.assert_allclose(
        actions, stats["action"].denormalize(np.asarray(out.actions[0])), rtol=1e-3, atol=1e-3
    )
    np.testing.assert_allclose(end, jax.nn.sigmoid(out.end_logits[0]), atol=1e-3)


def test_root_world_position_and_yaw_do_not_change_the_policy(policy_and_run):
    """The policy reads proprioception, not the free joint's world pose."""
    policy, run, cfg = policy_and_run
    ep = read_episode(sorted(cfg.data.glob("episode_*.hdf5"))[0])
    obs = _obs(ep, 5)
    moved = obs.qpos.copy()
    moved[:3] += (3.0, -7.0, 0.0)
    yaw = np.array([np.cos(0.9), 0.0, 0.0, np.sin(0.9)])  # a 1.8 rad turn about world z
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, yaw, moved[3:7])
    moved[3:7] = out
    a, e = policy(obs, ["red ball"])
    a2, e2 = policy(dataclasses.replace(obs, qpos=moved), ["red ball"])
    np.testing.assert_allclose(a2, a, atol=1e-5)
    np.testing.assert_allclose(e2, e, atol=1e-6)
    tilted = obs.qpos.copy()
    tilted[3:7] = (np.cos(0.15), np.sin(0.15), 0.0, 0.0)  # a roll: the IMU sees it
    assert not np.allclose(policy(dataclasses.replace(obs, qpos=tilted), ["red ball"])[0], a)


def test_end_rule_per_prediction_under_the_default_chunk_spec():
    """Deploy default: queried every step, ensembled, the end rule fed once per prediction:
    9 predictions above tau = 0.8 go on, the 10th stops; one at or below tau resets."""
    cfg = ACTConfig()
    spec = cfg.chunk_spec()
    assert (spec.action_steps, spec.ensemble_coeff) == (1, 0.01)
    assert (spec.end_threshold, spec.end_consecutive) == (0.8, 10)
    k = cfg.chunk_size
    calls = []

    def predict(p):
        return lambda: calls.append(p) or (np.zeros((k, 11)), np.full(k, p))

    ex = ChunkExecutor(spec)
    script = [0.9] * 9 + [0.8] + [0.9] * 9 + [0.81]
    got = [ex.step(predict(p)) for p in script]
    assert len(calls) == len(script)  # one prediction per step
    assert [e for _, e, _ in got] == pytest.approx(script)  # each prediction's own end prob
    assert [s for _, _, s in got] == [False] * 19 + [True]  # 9 highs go on, the 10th stops
    ex.reset()
    stops = [ex.step(predict(0.8))[2] for _ in range(30)]
    assert not any(stops)  # at tau never stops


def test_load_policy_errors(policy_and_run, tmp_path):
    policy, run, cfg = policy_and_run
    wrong = jax.tree.map(lambda x: x + 1.0, policy.backbone.params)
    with pytest.raises(CheckpointError, match="fingerprint"):
        load_policy(run, enc_params=wrong)
    with pytest.raises(CheckpointError, match="no checkpoint folder"):
        load_policy(tmp_path / "missing")
    ep = read_episode(sorted(cfg.data.glob("episode_*.hdf5"))[0])
    with pytest.raises(ValueError, match="lacks camera"):
        policy(SkillObservation(images={"head": ep.images["head"][0]}, qpos=ep.qpos[0]), ["x"])
    with pytest.raises(ValueError, match="qpos has shape"):
        policy(dataclasses.replace(_obs(ep, 0), qpos=ep.qpos[0, :3]), ["x"])
    assert load_checkpoint(run).step == cfg.train.steps


class _ScriptedPolicy:
    """Returns chunks whose end probabilities follow a script (one chunk per call)."""

    def __init__(self, cfg: ACTConfig, ends):
        self.cfg, self.ends, self.calls = cfg, list(ends), 0

    def __call__(self, obs, texts):
        end = np.asarray(self.ends[self.calls], np.float32)
        steps = np.arange(self.cfg.chunk_size, dtype=np.float32)[:, None]
        actions = np.repeat(10.0 * self.calls + steps, 2, axis=1)  # (k, 2)
        self.calls += 1
        return actions, end


def test_runner_chunks_and_stops():
    cfg = ACTConfig.smoke(chunk_size=4, n_action_steps=3, end_window=4)
    # chunk 0 executes steps 0-2, chunk 1 steps 3-5, ...; end probs per executed step:
    ends = [[0.1, 0.9, 0.9, 0.0], [0.9, 0.2, 0.9, 0.9], [0.9, 0.9, 0.9, 0.9], [0.9] * 4]
    runner = SkillRunner(_ScriptedPolicy(cfg, ends), ["x"])
    got = [runner.step(None) for _ in range(9)]
    actions = np.stack([a for a, _, _ in got])
    np.testing.assert_array_equal(actions[:, 0], [0, 1, 2, 10, 11, 12, 20, 21, 22])
    stops = [s for _, _, s in got]
    # executed end probs: .1 .9 .9 | .9 .2 .9 | .9 .9 .9 -> 4 consecutive highs at step 8
    assert stops == [False] * 8 + [True]
    assert runner.policy.calls == 3

    ens_cfg = ACTConfig.smoke(
        chunk_size=2, n_action_steps=1, temporal_ensemble_coeff=0.0, end_window=2
    )
    runner = SkillRunner(_ScriptedPolicy(ens_cfg, [[0.9, 0.9], [0.9, 0.9], [0.1, 0.1]]), "x")
    a0, e0, s0 = runner.step(None)
    a1, e1, s1 = runner.step(None)
    np.testing.assert_allclose(
        a1, [5.5, 5.5]
    )  # mean of chunk 0's step 1 (1) and chunk 1's step 0 (10)
    assert (s0, s1) == (False, True) and e1 == pytest.approx(0.9)


def test_observation_from_a_deployed_robot():
    """`RuntimeRobot.observe()` ({"state": RobotState, "base_pose", cameras...}) gives the full
    recorded qpos layout the policy takes."""
    from runtime.robot_io import RobotState

    joints = np.arange(18, dtype=np.float64) * 0.1
    state = RobotState(
        joint_pos=joints, joint_vel=np.zeros(18), joint_tau=np.zeros(18), gripper_pos=0.02,
        base_quat=np.array([1.0, 0, 0, 0]), base_gyro=np.zeros(3), base_acc=np.zeros(3),
        foot_contact=np.ones(4, bool), stamp=0.0, tick=0, base_pos=np.array([4.0, 5.0, 0.5]),
    )  # fmt: skip
    img = np.zeros((8, 8, 3), np.uint8)
    obs = SkillObservation.coerce({"state": state, "base_pose": (4.0, 5.0, 0.0), "head": img,
                                   "wrist": img + 1})  # fmt: skip
    assert set(obs.images) == {"head", "wrist"} and obs.images["wrist"][0, 0, 0] == 1
    assert obs.qpos.shape == (robot.RECORDED_QPOS,)
    np.testing.assert_array_equal(obs.qpos[:7], [4.0, 5.0, 0.5, 1.0, 0, 0, 0])
    np.testing.assert_array_equal(obs.qpos[7:25], joints)
    np.testing.assert_array_equal(obs.qpos[25:], [0.02, 0.02])
