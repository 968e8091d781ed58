"""wbc.task.deploy: the training env and the deploy-time controller see the same observation and
apply the same joint targets for the same robot state and command (the shipped policy)."""

import dataclasses
import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from envs import robot
from wbc.controller import WholeBodyPolicyController
from wbc.policy import load_wbc
from wbc.task.config import RandomizationConfig
from wbc.task.deploy import (
    ControllerState,
    RobotState,
    deploy_step,
    deploy_step_from_data,
    initial_controller_state,
)
from wbc.task.env import WholeBodyEnv

SHIPPED_WBC = Path(__file__).resolve().parents[3] / "checkpoints" / "wbc"
TOL = 1e-5


@pytest.fixture(scope="module")
def loaded():
    return load_wbc(SHIPPED_WBC)


@pytest.fixture(scope="module")
def env(loaded):
    """The checkpoint's task, noise-free and unrandomised: what the controller assumes."""
    cfg = dataclasses.replace(
        loaded.task, obs_noise=0.0, randomization=RandomizationConfig(enabled=False)
    )
    return WholeBodyEnv(cfg)


def _env_ctrl(env, state) -> np.ndarray:
    """(19,) leg, arm and gripper targets the env set in its last step."""
    idx = env.idx
    ctrl = np.asarray(state.data.ctrl)
    return np.concatenate([ctrl[idx.leg_ctrl], ctrl[idx.arm_ctrl], [ctrl[idx.gripper_ctrl]]])


def test_controller_sees_the_env_observation_and_applies_its_targets_at_reset(env, loaded):
    """From the env's reset states (random heading, joints and command), the controller class on
    a C MuJoCo scene builds the env's actor observation and sets the targets the env's step sets
    for the same action."""
    ctl = WholeBodyPolicyController(SHIPPED_WBC)
    scene = robot.load_model("full")
    data = mujoco.MjData(scene)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    for seed in range(3):
        state = reset(jax.random.PRNGKey(seed))
        data.qpos[:] = np.asarray(state.data.qpos)
        data.qvel[:] = np.asarray(state.data.qvel)
        mujoco.mj_forward(scene, data)
        ctl.reset(scene, data)
        ctrl = ctl(data, jax.device_get(state.info.command))
        np.testing.assert_allclose(
            np.asarray(ctl.state.history).reshape(-1), np.asarray(state.obs.actor), atol=TOL
        )
        nxt = step(state, jnp.asarray(ctl.last_action))
        idx = ctl._r.idx
        got = np.concatenate([ctrl[idx.leg_ctrl], ctrl[idx.arm_ctrl], [ctrl[idx.gripper_ctrl]]])
        np.testing.assert_allclose(got, _env_ctrl(env, nxt), atol=TOL)
        np.testing.assert_allclose(ctl.arm_ik, np.asarray(nxt.info.arm_ik), atol=TOL)
        np.testing.assert_array_equal(np.asarray(nxt.info.last_action), ctl.last_action)


def test_deploy_step_tracks_the_env_through_a_rollout(env, loaded):
    """The env driven by the deploy step's actions, the deploy step carrying only its own state:
    at every step it builds the env's observation (history, last action, command) and the env's
    targets and IK state. The deploy step reads the env's physics data here, whose positions MJX
    computed at the start of the last substep (`deploy_step` computes them from qpos)."""
    steps = 25
    act = functools.partial(deploy_step_from_data, loaded.policy, env.spec, env.cfg)

    @jax.jit
    def rollout(key):
        state = env.reset(key)
        ctrl = initial_controller_state(env.cfg, state.info.arm_ik)

        def body(carry, _):
            state, ctrl = carry
            targets, ctrl = act(env.mjx_model, state.data, state.info.command, ctrl)
            obs = state.obs.actor
            state = env.step(state, ctrl.last_action)
            out = (obs, ctrl.history.reshape(-1), targets, ctrl.arm_ik, state.info.arm_ik)
            return (state, ctrl), (*out, state.data.ctrl, state.done)

        return jax.lax.scan(body, (state, ctrl), None, length=steps)[1]

    obs, history, targets, arm_ik, env_arm_ik, ctrl, done = (
        np.asarray(x) for x in rollout(jax.random.PRNGKey(4))
    )
    assert not done.any()
    np.testing.assert_allclose(history, obs, atol=TOL)
    idx = env.idx
    env_targets = np.concatenate(
        [ctrl[:, idx.leg_ctrl], ctrl[:, idx.arm_ctrl], ctrl[:, [idx.gripper_ctrl]]], axis=1
    )
    np.testing.assert_allclose(targets, env_targets, atol=TOL)
    np.testing.assert_allclose(arm_ik, env_arm_ik, atol=TOL)
    assert np.abs(np.diff(obs, axis=0)).max() > 1e-2  # the robot moved: not a trivial match


def test_deploy_step_jits_vmaps_and_exports(env, loaded):
    """One pure function of arrays: a batch of robots steps under vmap, and `jax.export` traces
    it (no host callbacks, no Python state)."""
    n = 2
    qpos0 = jnp.asarray(robot.default_qpos(env.mj_model), jnp.float32)
    robots = RobotState(
        qpos=jnp.broadcast_to(qpos0, (n, qpos0.shape[0])), qvel=jnp.zeros((n, env.mj_model.nv))
    )
    # Jitted: op-by-op MJX reset takes minutes on a CPU; the module's other tests compiled the
    # same program, which the session's compilation cache then serves.
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    command = jax.tree.map(lambda x: jnp.broadcast_to(x, (n, *x.shape)), state.info.command)
    ctrl = jax.vmap(lambda q: initial_controller_state(env.cfg, q))(
        robots.qpos[:, env.idx.arm_qpos]
    )
    step = jax.jit(
        jax.vmap(functools.partial(deploy_step, loaded.policy, env.spec, env.cfg, env.mjx_model))
    )
    exported = jax.export.export(step)(robots, command, ctrl)
    assert [a.shape for a in exported.out_avals][0] == (n, 19)
    targets, new = step(robots, command, ctrl)
    assert isinstance(new, ControllerState) and bool(new.started.all())
    np.testing.assert_allclose(targets[0], targets[1])
    assert np.all(np.isfinite(np.asarray(targets)))
