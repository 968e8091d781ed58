"""Command sampling of the WBC training task: the command frame, EE trajectories, and the twist,
EE-goal, gripper and hand-force draws, as pure functions of (config, key, ...).

The EE target is expressed in the *command frame*: origin at the nominal arm-base position (trunk
xy + the arm mount offset rotated by the trunk yaw, at a fixed height above the ground), axes
gravity-aligned and following the trunk yaw. The frame does not pitch or sink with the trunk, so a
target near the ground can only be reached by pitching/lowering the body -- the whole-body
behaviour (as VBC defines its goal around a point 0.3 m ahead at a fixed height above the terrain).

Every draw that an option added later takes its key by `fold_in` on the key it shares, so with the
option off the other draws are exactly those of the runs before it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from envs import math as rot
from wbc.command import Command
from wbc.task.config import CommandConfig, RandomizationConfig


def command_frame(
    base_pos: jax.Array, yaw: jax.Array, cfg: CommandConfig
) -> tuple[jax.Array, jax.Array]:
    """The command frame for a trunk at `base_pos` (3,) with heading `yaw` ().

    Returns:
      (origin (3,), rotation (3, 3) frame -> world): the nominal arm base, `cfg.frame_forward`
      ahead of the trunk along its heading, `cfg.frame_height` above the floor; yaw-only axes.
    """
    frame_rot = rot.yaw_mat(yaw)
    origin = jnp.concatenate(
        [base_pos[:2] + frame_rot[:2, 0] * cfg.frame_forward, jnp.array([cfg.frame_height])]
    )
    return origin, frame_rot


@struct.dataclass
class EETrajectory:
    """A smooth EE goal: interpolate from start to goal over `duration`, then hold.

    Start and goal are in the command frame the trajectory was drawn in (`anchor_origin`,
    `anchor_yaw`). A frame-fixed trajectory (`world` false) is commanded in whatever frame the
    trunk is in now, so it moves with the base; a world-fixed one (`CommandConfig.world_goal_prob`)
    stays where it was drawn in the world and is re-expressed in the current frame each step, as a
    teleoperator holds a hand on an object while the robot under it sways."""

    start_pos: jax.Array  # (3,) command frame
    start_quat: jax.Array  # (4,)
    goal_pos: jax.Array
    goal_quat: jax.Array
    duration: jax.Array  # () [s]
    hold: jax.Array  # () [s]
    t: jax.Array  # () time since start [s]
    anchor_origin: jax.Array  # (3,) world origin of the frame it was drawn in
    anchor_yaw: jax.Array  # () heading of that frame [rad]
    world: jax.Array  # () bool: fixed in the world

    def current(self) -> tuple[jax.Array, jax.Array]:
        """(pos, quat) along the path, in the frame it was drawn in."""
        a = jnp.clip(self.t / self.duration, 0.0, 1.0)
        a = a * a * (3 - 2 * a)  # smoothstep: zero velocity at both ends
        pos = self.start_pos + a * (self.goal_pos - self.start_pos)
        return pos, rot.slerp(self.start_quat, self.goal_quat, a)

    def in_frame(self, origin: jax.Array, yaw: jax.Array) -> tuple[jax.Array, jax.Array]:
        """The command now, in the current command frame (`origin` (3,), heading `yaw`)."""
        pos, quat = self.current()
        wpos, wquat = _reframe(pos, quat, self.anchor_origin, self.anchor_yaw, origin, yaw)
        return jnp.where(self.world, wpos, pos), jnp.where(self.world, wquat, quat)

    def rebased(self, origin: jax.Array, yaw: jax.Array) -> EETrajectory:
        """The same path re-expressed in the frame (`origin`, `yaw`), frame-fixed from now on.
        Rigid maps commute with lerp and slerp, so the command does not jump."""

        def move(pos, quat):
            return _reframe(pos, quat, self.anchor_origin, self.anchor_yaw, origin, yaw)

        start_pos, start_quat = move(self.start_pos, self.start_quat)
        goal_pos, goal_quat = move(self.goal_pos, self.goal_quat)
        return self.replace(
            start_pos=start_pos,
            start_quat=start_quat,
            goal_pos=goal_pos,
            goal_quat=goal_quat,
            anchor_origin=origin,
            anchor_yaw=yaw,
            world=jnp.zeros_like(self.world),
        )


def _reframe(pos, quat, from_origin, from_yaw, to_origin, to_yaw) -> tuple[jax.Array, jax.Array]:
    """A pose in the yaw-only frame (from_origin, from_yaw) -> the same world pose in (to_*)."""
    to_rot = rot.yaw_mat(to_yaw)
    world = from_origin + rot.yaw_mat(from_yaw) @ pos
    turn = rot.rpy_to_quat(jnp.stack([jnp.zeros(()), jnp.zeros(()), from_yaw - to_yaw]))
    return to_rot.T @ (world - to_origin), rot.quat_mul(turn, quat)


def sample_twist(cfg: CommandConfig, key: jax.Array, *, standing: bool = False) -> jax.Array:
    """A (3,) base twist (vx, vy, yaw rate): uniform within the limits, a creep with
    `creep_twist_prob`, zero with `zero_twist_prob` (always zero when `standing`, arm_only mode)."""
    lim = cfg.limits
    k1, k2 = jax.random.split(key)
    lo = jnp.array([lim.vx[0], lim.vy[0], lim.yaw_rate[0]])
    hi = jnp.array([lim.vx[1], lim.vy[1], lim.yaw_rate[1]])
    twist = jax.random.uniform(k1, (3,), minval=lo, maxval=hi)
    if cfg.creep_twist_prob > 0:  # static: off, the env step compiles as before the option
        k_creep, k_speed = jax.random.split(jax.random.fold_in(key, 1))
        creep = jax.random.uniform(k_creep) < cfg.creep_twist_prob
        lo_s, hi_s = cfg.creep_speed
        speed = jax.random.uniform(k_speed, (), minval=lo_s, maxval=hi_s)
        slow = twist * speed / jnp.maximum(jnp.linalg.norm(twist), 1e-6)
        twist = jnp.where(creep, jnp.clip(slow, lo, hi), twist)
    zero = jax.random.uniform(k2) < cfg.zero_twist_prob
    if standing:
        zero = jnp.array(True)
    return jnp.where(zero, jnp.zeros(3), twist)


def sample_ee_goal(cfg: CommandConfig, key: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A random EE goal (pos (3,), quat (4,)) in the command frame, VBC's spherical sampling."""
    k_l, k_p, k_y, k_o = jax.random.split(key, 4)
    radius = jax.random.uniform(k_l, (), minval=cfg.ee_radius[0], maxval=cfg.ee_radius[1])
    pitch = jax.random.uniform(k_p, (), minval=cfg.ee_pitch[0], maxval=cfg.ee_pitch[1])
    yaw = jax.random.uniform(k_y, (), minval=cfg.ee_yaw[0], maxval=cfg.ee_yaw[1])
    pos = radius * jnp.array(
        [jnp.cos(pitch) * jnp.cos(yaw), jnp.cos(pitch) * jnp.sin(yaw), jnp.sin(pitch)]
    )
    z_lo, z_hi = cfg.ee_world_z[0] - cfg.frame_height, cfg.ee_world_z[1] - cfg.frame_height
    pos = pos.at[2].set(jnp.clip(pos[2], z_lo, z_hi))
    k_td, k_choose = jax.random.split(jax.random.fold_in(key, 1))
    top_down = (jax.random.uniform(k_choose) < cfg.top_down_prob) & (pos[2] < cfg.top_down_max_z)
    quat = jnp.where(top_down, top_down_quat(cfg, pos, k_td), pointing_quat(cfg, pos, k_o))
    return pos, quat


def pointing_quat(cfg: CommandConfig, pos: jax.Array, key: jax.Array | None = None) -> jax.Array:
    """Gripper pointing outward along the goal direction (downward for low goals) + deltas."""
    yaw = jnp.arctan2(pos[1], pos[0])
    pitch = -jnp.arctan2(pos[2], jnp.linalg.norm(pos[:2]) + 1e-6)  # + pitch = nose down
    rpy = jnp.array([0.0, jnp.clip(pitch, -1.4, 1.0), yaw])
    if key is not None:
        d = cfg.ee_ori_delta
        rpy = rpy + jax.random.uniform(key, (3,), minval=-d, maxval=d)
    return rot.rpy_to_quat(rpy)


def top_down_quat(cfg: CommandConfig, pos: jax.Array, key: jax.Array | None = None) -> jax.Array:
    """Gripper pointing (nearly) straight down over `pos`, jaws at a random yaw; without a
    key, straight down (pitch pi/2) with the jaws across the goal direction (the grid eval)."""
    if key is None:
        yaw = jnp.arctan2(pos[1], pos[0])
        return rot.rpy_to_quat(jnp.stack([jnp.zeros(()), jnp.asarray(jnp.pi / 2), yaw]))
    k_p, k_y, k_r = jax.random.split(key, 3)
    pitch = jax.random.uniform(k_p, (), minval=cfg.top_down_pitch[0], maxval=cfg.top_down_pitch[1])
    yaw = jnp.arctan2(pos[1], pos[0]) + jax.random.uniform(
        k_y, (), minval=-jnp.pi / 2, maxval=jnp.pi / 2
    )
    roll = jax.random.uniform(k_r, (), minval=-0.2, maxval=0.2)
    return rot.rpy_to_quat(jnp.array([roll, pitch, yaw]))


def sample_ee_traj(
    cfg: CommandConfig,
    key: jax.Array,
    start_pos: jax.Array,
    start_quat: jax.Array,
    frame_origin: jax.Array,
    yaw: jax.Array,
    twist: jax.Array,
) -> EETrajectory:
    """A new trajectory from (start_pos, start_quat) in the command frame at (`frame_origin` (3,),
    heading `yaw`), world-fixed with `world_goal_prob` if `twist` (3,) is zero."""
    k_goal, k_d, k_h = jax.random.split(key, 3)
    goal_pos, goal_quat = sample_ee_goal(cfg, k_goal)
    world = jnp.zeros((), bool)
    if cfg.world_goal_prob > 0:  # static: off, no draw and no release step are traced
        u = jax.random.uniform(jax.random.fold_in(key, 4))
        world = (u < cfg.world_goal_prob) & jnp.all(twist == 0)
    return EETrajectory(
        anchor_origin=frame_origin,
        anchor_yaw=yaw,
        world=world,
        start_pos=start_pos,
        start_quat=start_quat,
        goal_pos=goal_pos,
        goal_quat=goal_quat,
        duration=jax.random.uniform(
            k_d, (), minval=cfg.ee_traj_seconds[0], maxval=cfg.ee_traj_seconds[1]
        ),
        hold=jax.random.uniform(
            k_h, (), minval=cfg.ee_hold_seconds[0], maxval=cfg.ee_hold_seconds[1]
        ),
        t=jnp.zeros(()),
    )


def sample_gripper(cfg: CommandConfig, key: jax.Array) -> jax.Array:
    """() 1 (closed) with `gripper_close_prob`, else 0. `key` is the EE trajectory's."""
    u = jax.random.uniform(jax.random.fold_in(key, 2))
    return (u < cfg.gripper_close_prob).astype(jnp.float32)


def ee_force_on(cfg: RandomizationConfig) -> bool:
    """Whether the hand force is ever non-zero (static: off, the env leaves xfrc_applied alone)."""
    return cfg.enabled and cfg.ee_force_max > 0


def sample_ee_force(cfg: RandomizationConfig, key: jax.Array) -> jax.Array:
    """(3,) hand force [N]: with `ee_force_prob`, a uniform direction and a magnitude uniform
    in [0, `ee_force_max`]; else zero (always zero without randomisation). `key` is the EE
    trajectory's."""
    if not ee_force_on(cfg):
        return jnp.zeros(3)
    k_dir, k_mag, k_on = jax.random.split(jax.random.fold_in(key, 3), 3)
    direction = jax.random.normal(k_dir, (3,))
    direction = direction / jnp.maximum(jnp.linalg.norm(direction), 1e-6)
    magnitude = jax.random.uniform(k_mag, (), maxval=cfg.ee_force_max)
    on = jax.random.uniform(k_on) < cfg.ee_force_prob
    return jnp.where(on, magnitude, 0.0) * direction


def advance_commands(
    cfg: CommandConfig,
    randomization: RandomizationConfig,
    command: Command,
    traj: EETrajectory,
    twist_timer: jax.Array,
    ee_force: jax.Array,
    frame_origin: jax.Array,
    yaw: jax.Array,
    key_twist: jax.Array,
    key_ee: jax.Array,
    *,
    ctrl_dt: float,
    standing: bool,
) -> tuple[Command, EETrajectory, jax.Array, jax.Array]:
    """The commands one control step later, for a trunk whose command frame is now at
    (`frame_origin` (3,), heading `yaw`): the twist resampled when `twist_timer` [s] runs out, the
    EE trajectory advanced (and redrawn, with its gripper and the (3,) hand force `ee_force` [N],
    when it has run its course).

    Returns:
      (command, EE trajectory, twist timer, hand force), as the task carry holds them.
    """
    twist_timer = twist_timer - ctrl_dt
    resample = twist_timer <= 0
    twist = jnp.where(resample, sample_twist(cfg, key_twist, standing=standing), command.base_twist)
    twist_timer = jnp.where(resample, cfg.twist_resample_seconds, twist_timer)
    traj = traj.replace(t=traj.t + ctrl_dt)
    if cfg.world_goal_prob > 0:  # static, as in `sample_ee_traj`
        # The base is told to walk: the world-fixed path rides with the trunk from here on.
        release = traj.world & jnp.any(twist != 0)
        traj = jax.tree_util.tree_map(
            lambda a, b: jnp.where(release, a, b), traj.rebased(frame_origin, yaw), traj
        )
    cur_pos, cur_quat = traj.in_frame(frame_origin, yaw)
    new_traj = sample_ee_traj(cfg, key_ee, cur_pos, cur_quat, frame_origin, yaw, twist)
    expired = traj.t >= traj.duration + traj.hold
    traj = jax.tree_util.tree_map(lambda a, b: jnp.where(expired, a, b), new_traj, traj)
    ee_pos, ee_quat = traj.in_frame(frame_origin, yaw)
    gripper = jnp.where(expired, sample_gripper(cfg, key_ee), command.gripper)
    command = command.replace(base_twist=twist, ee_pos=ee_pos, ee_quat=ee_quat, gripper=gripper)
    ee_force = jnp.where(expired, sample_ee_force(randomization, key_ee), ee_force)
    return command, traj, twist_timer, ee_force
