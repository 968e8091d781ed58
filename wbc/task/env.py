"""The whole-body command-tracking env: the MJX environment the WBC is trained in.

The policy receives a base twist and an EE pose target in the command frame (`wbc.task.commands`)
and outputs joint position targets (`wbc.task.actions`). The env is the physics, the episode
bookkeeping and the reward around the pure observation and action maps, which the deploy-time
step (`wbc.task.deploy`) shares.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from envs import math as rot
from envs import robot
from envs.base import Observation, ObservationSpec, State
from wbc.command import Command
from wbc.task import actions, commands, observation, rewards
from wbc.task.commands import EETrajectory
from wbc.task.config import (
    FALL_HEIGHT,
    FALL_UPRIGHT,
    TaskConfig,
    action_size,
    reward_term_names,
)
from wbc.task.kinematics import Kinematics, RobotSpec, kinematics, training_model


@struct.dataclass
class WBCInfo:
    """Typed task carry."""

    command: Command
    ee_traj: EETrajectory
    twist_timer: jax.Array  # () [s] until the next twist resample
    last_action: jax.Array  # (action_size,)
    arm_ik: jax.Array  # (6,) integral state of the arm IK (targets before any policy residual)
    feet_air_time: jax.Array  # (4,)
    last_contact: jax.Array  # (4,)
    history: jax.Array  # (obs_history, frame_size)
    step: jax.Array  # () int
    push_timer: jax.Array  # () [s]
    ee_force: jax.Array  # (3,) [N] world-frame force on the hand (RandomizationConfig)
    key: jax.Array


class WholeBodyEnv:
    """MJX whole-body env. Pure: `reset(key)`, `step(state, action)`; vmapped by envs.wrappers."""

    def __init__(self, cfg: TaskConfig | None = None):
        cfg = TaskConfig() if cfg is None else cfg
        self.cfg = cfg
        mj_model = training_model(cfg)
        self.mj_model = mj_model
        self._mjx_model = mjx.put_model(mj_model)
        self.spec = RobotSpec.from_model(mj_model)
        self.idx = self.spec.idx
        self._qpos0 = jnp.asarray(robot.default_qpos(mj_model))
        self._ctrl0 = jnp.asarray(robot.default_ctrl(mj_model))
        self._joint_ctrl = jnp.asarray(np.concatenate([self.idx.leg_ctrl, self.idx.arm_ctrl]))
        self._nominal = observation.nominal_parameters(mj_model, self.idx)
        self._data0 = mjx.make_data(mj_model)
        # One jitted forward (eager MJX dispatches op by op: minutes on a small CPU).
        data_fwd = jax.jit(mjx.forward)(self._mjx_model, self._data0)
        self._contact_rows = observation.foot_contact_rows(mj_model, data_fwd, self.idx)
        self._check_sizes(data_fwd)

    def _check_sizes(self, data: mjx.Data) -> None:
        """The declared observation layout is the one the maps build (abstract evaluation only)."""
        kin = jax.eval_shape(self._kinematics, self._mjx_model, data)
        cmd = Command(
            base_twist=jnp.zeros(3),
            ee_pos=jnp.zeros(3),
            ee_quat=jnp.array([1.0, 0, 0, 0]),
            gripper=jnp.zeros(()),
        )
        frame = jax.eval_shape(observation.actor_frame, kin, cmd, jnp.zeros(self.action_size))
        critic = jax.eval_shape(self._privileged, self._mjx_model, data, kin, cmd)
        got = (frame.shape[0], critic.shape[0])
        want = (observation.frame_size(self.action_size), observation.privileged_size())
        if got != want:
            raise ValueError(f"observation blocks {got} differ from the declared layout {want}")

    # ----- protocol -------------------------------------------------------------------------
    @property
    def mjx_model(self) -> mjx.Model:
        return self._mjx_model

    @property
    def action_size(self) -> int:
        return action_size(self.cfg.mode)

    @property
    def observation_spec(self) -> ObservationSpec:
        return observation.observation_spec(self.cfg)

    @property
    def episode_length(self) -> int:
        return self.cfg.episode_length

    def reset(self, key: jax.Array) -> State:
        return self.reset_with_model(self._mjx_model, key)

    def step(self, state: State, action: jax.Array) -> State:
        return self.step_with_model(self._mjx_model, state, action)

    # ----- reset ----------------------------------------------------------------------------
    def reset_with_model(self, model: mjx.Model, key: jax.Array) -> State:
        cfg, c = self.cfg, self.cfg.command
        key, k_yaw, k_q, k_cmd, k_ee, k_push = jax.random.split(key, 6)
        yaw = jax.random.uniform(k_yaw, (), minval=-jnp.pi, maxval=jnp.pi)
        qpos = self._qpos0
        qpos = qpos.at[2].set(cfg.init_height)
        qpos = qpos.at[3:7].set(rot.rpy_to_quat(jnp.array([0.0, 0.0, 1.0]) * yaw))
        joint_noise = jax.random.uniform(k_q, (18,), minval=-0.1, maxval=0.1)
        qpos = qpos.at[self.idx.leg_qpos].add(joint_noise[:12])
        qpos = qpos.at[self.idx.arm_qpos].add(joint_noise[12:] * 0.5)
        data = self._data0.replace(
            qpos=qpos, qvel=jnp.zeros_like(self._data0.qvel), ctrl=self._ctrl0
        )
        data = mjx.forward(model, data)
        kin = self._kinematics(model, data)
        twist = commands.sample_twist(c, k_cmd, standing=cfg.mode == "arm_only")
        ee_traj = commands.sample_ee_traj(
            c,
            k_ee,
            kin.ee_pos_frame,
            rot.mat_to_quat(kin.ee_rot_frame),
            kin.frame_origin,
            kin.yaw,
            twist,
        )
        ee_pos, ee_quat = ee_traj.in_frame(kin.frame_origin, kin.yaw)
        gripper = commands.sample_gripper(c, k_ee)
        command = Command(base_twist=twist, ee_pos=ee_pos, ee_quat=ee_quat, gripper=gripper)
        last_action = jnp.zeros(self.action_size)
        frame = observation.actor_frame(kin, command, last_action)
        info = WBCInfo(
            command=command,
            ee_traj=ee_traj,
            twist_timer=jnp.asarray(c.twist_resample_seconds),
            last_action=last_action,
            arm_ik=qpos[self.idx.arm_qpos],
            feet_air_time=jnp.zeros(4),
            last_contact=jnp.ones(4),
            history=observation.start_history(frame, cfg.obs_history),
            step=jnp.zeros((), jnp.int32),
            push_timer=jax.random.uniform(k_push, (), maxval=cfg.randomization.push_seconds),
            ee_force=commands.sample_ee_force(cfg.randomization, k_ee),
            key=key,
        )
        obs = self._observation(model, data, kin, info, frame, noise_key=None)
        zero = jnp.zeros(())
        metrics = rewards.zero_metrics()
        return State(
            data=data, obs=obs, reward=zero, done=zero, truncated=zero, info=info, metrics=metrics
        )

    # ----- step -----------------------------------------------------------------------------
    def step_with_model(self, model: mjx.Model, state: State, action: jax.Array) -> State:
        cfg = self.cfg
        info: WBCInfo = state.info
        key, k_push, k_twist, k_ee, k_noise = jax.random.split(info.key, 5)
        action = actions.clip_action(action)
        data = state.data
        kin0 = self._kinematics(model, data)
        targets, arm_ik = self.joint_targets(model, data, kin0, info.command, info.arm_ik, action)
        ctrl = (
            data.ctrl.at[self._joint_ctrl]
            .set(targets)
            .at[self.idx.gripper_ctrl]
            .set(actions.gripper_target(info.command))
        )
        data = self._maybe_push(data, info, k_push)
        data = self._apply_ee_force(data, info)
        data = data.replace(ctrl=ctrl)
        data = self.physics(model, data)
        kin = self._kinematics(model, data)

        # Feet air time (legged_gym): contact filtered over two steps against flicker.
        contact = kin.foot_contact
        contact_filt = jnp.maximum(contact, info.last_contact)
        first_contact = (info.feet_air_time > 0) * contact_filt
        air_time = info.feet_air_time + cfg.ctrl_dt

        moving = (jnp.linalg.norm(info.command.base_twist) > 0.1).astype(jnp.float32)
        fell = (kin.gravity_body[2] > -FALL_UPRIGHT) | (kin.base_pos[2] < FALL_HEIGHT)
        self_collision = jnp.any(kin.penetration[: len(robot.ARM_PROBES)] > 0)
        bad = ~jnp.all(jnp.isfinite(data.qpos)) | ~jnp.all(jnp.isfinite(data.qvel))
        terminated = fell | self_collision | bad
        step = info.step + 1
        truncated = (step >= cfg.episode_length) & ~terminated
        done = (terminated | truncated).astype(jnp.float32)

        terms = rewards.reward_terms(
            self.spec,
            cfg.shape,
            kin=kin,
            kin0=kin0,
            command=info.command,
            ee_traj=info.ee_traj,
            last_action=info.last_action,
            action=action,
            torque=data.actuator_force[self._joint_ctrl],
            air_time=air_time,
            first_contact=first_contact,
            moving=moving,
            terminated=terminated.astype(jnp.float32),
            ctrl_dt=cfg.ctrl_dt,
        )
        reward = (
            sum(getattr(cfg.reward, name) * terms[name] for name in reward_term_names())
            * cfg.ctrl_dt
        )
        reward = jnp.where(bad, 0.0, reward)

        # Commands advance after the transition that was scored against them.
        command, ee_traj, twist_timer, ee_force = commands.advance_commands(
            cfg.command,
            cfg.randomization,
            info.command,
            info.ee_traj,
            info.twist_timer,
            info.ee_force,
            kin.frame_origin,
            kin.yaw,
            k_twist,
            k_ee,
            ctrl_dt=cfg.ctrl_dt,
            standing=cfg.mode == "arm_only",
        )
        frame = observation.actor_frame(kin, command, action)
        new_info = info.replace(
            command=command,
            ee_traj=ee_traj,
            twist_timer=twist_timer,
            last_action=action,
            arm_ik=arm_ik,
            feet_air_time=air_time * (1 - contact_filt),
            last_contact=contact,
            history=observation.push_history(info.history, frame),
            step=step,
            push_timer=jnp.where(
                info.push_timer <= 0, cfg.randomization.push_seconds, info.push_timer - cfg.ctrl_dt
            ),
            ee_force=ee_force,
            key=key,
        )
        obs = self._observation(model, data, kin, new_info, frame, noise_key=k_noise)
        metrics = {f"reward/{k}": v for k, v in terms.items()}
        metrics.update(rewards.tracking_metrics(kin, info.command))
        metrics["term/fall"] = fell.astype(jnp.float32)
        metrics["term/self_collision"] = self_collision.astype(jnp.float32)
        # Sanitise so a diverged env resets cleanly instead of poisoning the batch.
        data = jax.tree_util.tree_map(
            lambda x: (
                jnp.where(bad, jnp.zeros_like(x), x) if jnp.issubdtype(x.dtype, jnp.floating) else x
            ),
            data,
        )
        return State(
            data=data,
            obs=obs,
            reward=reward,
            done=done,
            truncated=truncated.astype(jnp.float32),
            info=new_info,
            metrics=metrics,
        )

    # ----- pieces ---------------------------------------------------------------------------
    def physics(self, model: mjx.Model, data: mjx.Data) -> mjx.Data:
        """One control step of physics: `n_substeps` MJX steps at the targets already in ctrl."""
        return jax.lax.fori_loop(0, self.cfg.n_substeps, lambda _, d: mjx.step(model, d), data)

    def joint_targets(
        self, model, data, kin: Kinematics, command: Command, arm_ik: jax.Array, action
    ) -> tuple[jax.Array, jax.Array]:
        """`wbc.task.actions.joint_targets` for this env's robot and task."""
        return actions.joint_targets(self.spec, self.cfg, model, data, kin, command, arm_ik, action)

    def _maybe_push(self, data, info: WBCInfo, key) -> mjx.Data:
        cfg = self.cfg.randomization
        if not cfg.enabled or cfg.push_velocity <= 0:
            return data
        push = jax.random.uniform(key, (2,), minval=-cfg.push_velocity, maxval=cfg.push_velocity)
        push = jnp.where(info.push_timer <= 0, push, 0.0)
        i = self.idx.root_qvel
        return data.replace(qvel=data.qvel.at[i : i + 2].add(push))

    def _apply_ee_force(self, data, info: WBCInfo) -> mjx.Data:
        if not commands.ee_force_on(self.cfg.randomization):  # always zero: leave it alone
            return data
        return data.replace(
            xfrc_applied=data.xfrc_applied.at[self.idx.link06_body, :3].set(info.ee_force)
        )

    def _kinematics(self, model, data) -> Kinematics:
        del model  # positions are read from `data`
        return kinematics(self.spec, self.cfg.command, data)

    def _privileged(self, model, data, kin: Kinematics, command: Command) -> jax.Array:
        return observation.privileged(
            model,
            data,
            kin,
            command,
            spec=self.spec,
            nominal=self._nominal,
            contact_rows=self._contact_rows,
        )

    def _observation(self, model, data, kin, info: WBCInfo, frame, noise_key) -> Observation:
        actor = info.history.reshape(-1)
        if noise_key is not None and self.cfg.obs_noise > 0:
            noise = observation.frame_noise(self.cfg, noise_key, info.history.shape)
            actor = actor + noise.reshape(-1)
        critic = jnp.concatenate([frame, self._privileged(model, data, kin, info.command)])
        return Observation(actor=actor, critic=critic)

    # ----- views for evaluation tools ---------------------------------------------------------
    def sample_ee_goal(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """`wbc.task.commands.sample_ee_goal` of this task's command sampling."""
        return commands.sample_ee_goal(self.cfg.command, key)

    def pointing_quat(self, pos: jax.Array, key: jax.Array | None = None) -> jax.Array:
        """`wbc.task.commands.pointing_quat` of this task's command sampling."""
        return commands.pointing_quat(self.cfg.command, pos, key)

    def top_down_quat(self, pos: jax.Array, key: jax.Array | None = None) -> jax.Array:
        """`wbc.task.commands.top_down_quat` of this task's command sampling."""
        return commands.top_down_quat(self.cfg.command, pos, key)

    def actor_frame(self, data: mjx.Data, command: Command, last_action: jax.Array) -> jax.Array:
        """One unnoised actor frame from physics state, for tools that keep their own history."""
        return observation.actor_frame(
            self._kinematics(self._mjx_model, data), command, last_action
        )


def make_env(cfg: TaskConfig | None = None) -> WholeBodyEnv:
    """Factory used by experiments and benchmarks (the default task when `cfg` is None)."""
    return WholeBodyEnv(cfg)


def make_randomization_fn(env: WholeBodyEnv):
    """DR for `envs.wrappers.wrap_for_training`, or None when the task disables it."""
    from envs import randomize

    if not env.cfg.randomization.enabled:
        return None
    return randomize.make_randomization_fn(
        env.mjx_model, env.cfg.randomization, randomize.targets_from_index(env.idx)
    )
