"""Grid rollouts: every env of the batch reset, its command fixed, the policy rolled (jitted).

The env's own command sampling is overridden: every env of the batch gets one grid command (base
twist, EE target in the command frame with its pointing orientation) written into
`WBCInfo.command` and into a degenerate `EETrajectory` (start = goal = target, a hold longer than
any episode), and the twist resample timer is set beyond the episode, so the command stays fixed.
`run_grid` checks that it did, on every step, and fails loudly if the task's command logic changes.
Physics is the nominal model (no dynamics randomisation), observation noise is the task's.

`decoupled` without a trained decoupled policy sends zero leg actions: the legs stand at the
default pose and the arm tracks by DLS IK (it then differs from `arm_only` only by also being
given the walk set, which it cannot follow).

Only `run_grid` is jitted (one compile per mode); the summaries (`wbc.eval.stats`) are numpy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.base import State
from wbc.eval.grid import NEVER, EvalConfig, EvalGrid
from wbc.task.config import Mode, TaskConfig
from wbc.task.env import WBCInfo, WholeBodyEnv

Policy = Callable[[jax.Array], jax.Array]
"""Deterministic `obs_actor (B, actor_size) -> action (B, A)`."""

# Envs per jitted call on CPU: jax 0.10.2's CPU runtime deadlocks (every thread parked on a futex,
# no CPU used) executing our MJX env vmapped over >= 128 envs; chunks of 64 avoid it.
CPU_CHUNK = 64


def fix_command(
    env: WholeBodyEnv,
    state: State,
    twist: jax.Array,
    ee_pos: jax.Array,
    ee_quat: jax.Array,
    push_timer: jax.Array,
) -> State:
    """Overwrite one (unbatched) fresh env state's command so that it never changes.

    The actor observation history is rebuilt from the new command (as `reset` builds it, without
    noise). The critic observation keeps the sampled command: a deterministic policy never reads it.

    Args:
      env: the env.
      state: a state from `env.reset`.
      twist: (3,) base twist.
      ee_pos: (3,) EE target, command frame.
      ee_quat: (4,) EE orientation, command frame.
      push_timer: () seconds until the first push (`NEVER` for none).

    Returns:
      The state with the fixed command.
    """
    info: WBCInfo = state.info
    command = info.command.replace(base_twist=twist, ee_pos=ee_pos, ee_quat=ee_quat)
    traj = info.ee_traj.replace(
        start_pos=ee_pos,
        start_quat=ee_quat,
        goal_pos=ee_pos,
        goal_quat=ee_quat,
        duration=jnp.ones_like(info.ee_traj.duration),
        hold=jnp.full_like(info.ee_traj.hold, NEVER),
        t=jnp.zeros_like(info.ee_traj.t),
        world=jnp.zeros_like(info.ee_traj.world),  # the grid's goals ride with the trunk
    )
    frame = env.actor_frame(state.data, command, info.last_action)
    history = jnp.broadcast_to(frame, info.history.shape)
    info = info.replace(
        command=command,
        ee_traj=traj,
        twist_timer=jnp.full_like(info.twist_timer, NEVER),
        history=history,
        push_timer=push_timer.astype(info.push_timer.dtype),
        ee_force=jnp.zeros_like(info.ee_force),  # the grid measures tracking without hand loads
    )
    return state.replace(info=info, obs=state.obs.replace(actor=history.reshape(-1)))


@struct.dataclass
class Trace:
    """Per-step rollout record, each (T, N) unless noted.

    Attributes:
      ee_pos_err: EE position error [m].
      ee_ori_err_deg: EE orientation error [deg].
      vx_err: |vx - commanded| [m/s].
      yaw_rate_err: |yaw rate - commanded| [rad/s].
      ee_world_z: EE height above the ground [m].
      fall: 1 where the fall condition holds.
      terminated: 1 where the env terminated (fall, self-collision, non-finite physics).
      cmd_ee_pos: (T, N, 3) the command the step was scored against.
      cmd_twist: (T, N, 3).
      ee_world_pos: (T, N, 3) EE site position in the world [m].
    """

    ee_pos_err: jax.Array
    ee_ori_err_deg: jax.Array
    vx_err: jax.Array
    yaw_rate_err: jax.Array
    ee_world_z: jax.Array
    fall: jax.Array
    terminated: jax.Array
    cmd_ee_pos: jax.Array
    cmd_twist: jax.Array
    ee_world_pos: jax.Array


def rollout_grid(
    env: WholeBodyEnv, policy: Policy | None, grid: dict[str, jax.Array], num_steps: int, key
) -> Trace:
    """Reset one env per grid row, fix its command and roll the deterministic policy (pure).

    Args:
      env: the (unbatched) env; vmapped here over the N rows.
      policy: the policy, or None for zero actions (standing legs / arm_only).
      grid: `{"twist" (N, 3), "ee_pos" (N, 3), "ee_quat" (N, 4), "push_timer" (N,)}`.
      num_steps: control steps T.
      key: PRNG key of the resets.

    Returns:
      The `Trace`.
    """
    n = grid["twist"].shape[0]
    state = jax.vmap(env.reset)(jax.random.split(key, n))
    state = jax.vmap(lambda s, t, p, q, pt: fix_command(env, s, t, p, q, pt))(
        state, grid["twist"], grid["ee_pos"], grid["ee_quat"], grid["push_timer"]
    )

    def step(s: State, _):
        if policy is None:
            action = jnp.zeros((n, env.action_size))
        else:
            action = policy(s.obs.actor)
        cmd = s.info.command
        nxt = jax.vmap(env.step)(s, action)
        m = nxt.metrics
        rec = Trace(
            ee_pos_err=m["track/ee_pos_err"],
            ee_ori_err_deg=m["track/ee_ori_err_deg"],
            vx_err=m["track/vx_err"],
            yaw_rate_err=m["track/yaw_rate_err"],
            ee_world_z=m["track/ee_world_z"],
            fall=m["term/fall"],
            terminated=nxt.done * (1.0 - nxt.truncated),
            cmd_ee_pos=cmd.ee_pos,
            cmd_twist=cmd.base_twist,
            ee_world_pos=nxt.data.site_xpos[:, env.idx.ee_site],
        )
        return nxt, rec

    return jax.lax.scan(step, state, None, length=num_steps)[1]


def eval_task(task: TaskConfig, cfg: EvalConfig, mode: Mode) -> TaskConfig:
    """The task config a mode is evaluated in: the run's, with the episode longer than the eval
    episode (no truncation inside it) and pushes switched on in the env (their timing is the grid's).
    """
    return dataclasses.replace(
        task,
        mode=mode,
        episode_seconds=cfg.episode_seconds + 1.0,
        randomization=dataclasses.replace(task.randomization, enabled=True),
    )


def run_grid(
    env: WholeBodyEnv, policy: Policy | None, grid: EvalGrid, cfg: EvalConfig
) -> dict[str, np.ndarray]:
    """Jit and run `rollout_grid`; check the command stayed fixed. Returns the trace as numpy."""
    if policy is None and env.action_size not in (0, 12):
        raise ValueError(f"mode {env.cfg.mode!r} needs a policy (zero actions only stand the legs)")
    num_steps = int(round(cfg.episode_seconds / env.cfg.ctrl_dt))
    arrays = {
        "twist": jnp.asarray(grid.twist),
        "ee_pos": jnp.asarray(grid.ee_pos),
        "ee_quat": jnp.asarray(grid.ee_quat),
        "push_timer": jnp.asarray(grid.push_timer),
    }
    run = jax.jit(lambda a, k: rollout_grid(env, policy, a, num_steps, k))
    n = int(arrays["twist"].shape[0])
    chunk = min(n, cfg.max_envs_per_call or (n if jax.default_backend() == "gpu" else CPU_CHUNK))
    pieces = []
    for i, start in enumerate(range(0, n, chunk)):
        # Pad the last chunk to the same size (repeating its last row): one compile for all.
        idx = np.minimum(np.arange(start, start + chunk), n - 1)
        part = {k: v[idx] for k, v in arrays.items()}
        key = jax.random.fold_in(jax.random.PRNGKey(cfg.seed), i)
        trace = jax.device_get(run(part, key))
        keep = min(chunk, n - start)
        pieces.append(
            {
                f.name: np.asarray(getattr(trace, f.name))[:, :keep]
                for f in dataclasses.fields(Trace)
            }
        )
    out = {k: np.concatenate([p[k] for p in pieces], axis=1) for k in pieces[0]}
    drift = max(
        float(np.max(np.abs(out["cmd_ee_pos"] - grid.ee_pos[None]))),
        float(np.max(np.abs(out["cmd_twist"] - grid.twist[None]))),
    )
    if drift > 1e-5:
        raise RuntimeError(
            f"the env changed the fixed evaluation command (max drift {drift:.3g}); the command "
            "logic of wbc/task.py no longer honours EETrajectory hold / twist_timer"
        )
    return out
