"""WBC evaluation: a fixed command grid rolled out in `whole_body`, `decoupled` and `arm_only` modes.

The env's own command sampling is overridden: every env of the batch gets one grid command (base
twist, EE target in the command frame with its pointing orientation) written into
`WBCInfo.command` and into a degenerate `EETrajectory` (start = goal = target, a hold longer than
any episode), and the twist resample timer is set beyond the episode, so the command stays fixed.
`run_grid` checks that it did, on every step, and fails loudly if the task's command logic changes.

The grid has two sets:

* reach: EE targets at world heights `ee_heights` (0.05 m, the ground, to 1.2 m) x horizontal
  distances ahead of the arm base x yaws around it, with zero base twist. The command frame's
  origin sits `CommandConfig.frame_height` above the ground, so the target's frame z is
  `height - frame_height`. EE errors and the workspace come from this set.
* walk: base twists from `vx x vy x yaw_rate` (without the zero twist), the EE held at
  `walk_ee_pos`. Velocity errors come from this set. `arm_only` cannot walk by construction, so it
  runs the reach set only.

With `pushes=True` the whole grid runs a second time with the task's push (RandomizationConfig
`push_velocity`, every `push_seconds`), the first at `push_at_seconds`; those episodes give the
fall rate under pushes only, so tracking errors are those of unperturbed episodes.

Tracking errors are per-episode means over the last `measure_seconds` (after settling), over the
steps before any termination; the EE's world sway is, per reach episode, the RMS distance of the
world EE position from its mean over that window (the goal's frame moves with the trunk, so a
small frame error can hide a hand that wanders in the world, which is what a grasp feels). The
median / p90 are across episodes. A fallen episode counts in the fall rate, and in the tracking
statistics only with the steps before it fell. Physics is the nominal model (no dynamics
randomisation), observation noise is the task's.

`decoupled` without a trained decoupled policy sends zero leg actions: the legs stand at the
default pose and the arm tracks by DLS IK (it then differs from `arm_only` only by also being
given the walk set, which it cannot follow).

Only `run_grid` is jitted (one compile per mode); the summaries are numpy.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.base import State
from wbc.task import MODES, Mode, TaskConfig, WBCInfo, WholeBodyEnv

Policy = Callable[[jax.Array], jax.Array]
"""Deterministic `obs_actor (B, actor_size) -> action (B, A)`."""

# Envs per jitted call on CPU. jax 0.10.2's CPU runtime (2-core machine) deadlocks -- every thread
# parked on a futex, no CPU used, forever -- executing our MJX env vmapped over >= 128 envs
# (bench_env.py --num-envs 128 hangs after compiling; 64 runs); chunks of 64 avoid it.
CPU_CHUNK = 64

REACH_ORIENTATIONS = ("pointing", "top_down")

# Longer than any episode: a hold or timer that never expires [s].
_NEVER = 1.0e9


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """The fixed evaluation grid and rollout settings. Defaults are the reported evaluation.

    Attributes:
      ee_heights: world heights of the EE targets above the ground [m] (0.05 = at the floor).
      ee_distances: horizontal distances of the targets from the arm base (command frame) [m].
      ee_yaws: target directions around the arm base [rad], 0 = straight ahead.
      vx, vy, yaw_rate: base-twist grid of the walk set [m/s, m/s, rad/s]; the zero twist is
        dropped (it is the reach set). Must lie within the task's `CommandLimits`.
      walk_ee_pos: EE target held while walking, in the command frame [m].
      pushes: also run every grid point with pushes for the fall rate under pushes.
      push_at_seconds: time of the first push in a pushed episode [s].
      episode_seconds: length of every episode [s].
      measure_seconds: tracking errors are averaged over this last part of each episode [s].
      envs_per_point: episodes per grid point (different initial yaw, joint noise, obs noise).
      modes: the modes to evaluate.
      reach_orientation: the reach set's commanded EE orientation. "pointing": outward along the
        target direction, tilted down for low targets (`WholeBodyEnv.pointing_quat`, the pose
        the policies train on most). "top_down": the gripper straight down, jaws across the
        target direction (`WholeBodyEnv.top_down_quat` without a key), as the tabletop grasp
        expert commands. The walk set always points.
      seed: PRNG seed of the resets.
      max_envs_per_call: envs per jitted rollout call (None: all on GPU, `CPU_CHUNK` on CPU).
    """

    ee_heights: tuple[float, ...] = (0.05, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2)
    ee_distances: tuple[float, ...] = (0.45, 0.65)
    ee_yaws: tuple[float, ...] = (-0.6, 0.0, 0.6)
    vx: tuple[float, ...] = (-0.6, -0.3, 0.0, 0.3, 0.6, 0.8)
    vy: tuple[float, ...] = (0.0,)
    yaw_rate: tuple[float, ...] = (-0.8, 0.0, 0.8)
    walk_ee_pos: tuple[float, float, float] = (0.5, 0.0, 0.2)
    pushes: bool = True
    push_at_seconds: float = 2.0
    episode_seconds: float = 6.0
    measure_seconds: float = 2.0
    envs_per_point: int = 4
    modes: tuple[Mode, ...] = MODES
    reach_orientation: str = "pointing"
    seed: int = 0
    max_envs_per_call: int | None = None

    def __post_init__(self):
        for name in ("ee_heights", "ee_distances", "ee_yaws", "vx", "vy", "yaw_rate"):
            if len(getattr(self, name)) == 0:
                raise ValueError(f"EvalConfig.{name} must not be empty")
        if min(self.ee_heights) <= 0.0:
            raise ValueError(f"EvalConfig.ee_heights={self.ee_heights}: heights must be > 0 m")
        if min(self.ee_distances) <= 0.0:
            raise ValueError(f"EvalConfig.ee_distances={self.ee_distances} must be > 0 m")
        if len(self.walk_ee_pos) != 3:
            raise ValueError(f"EvalConfig.walk_ee_pos={self.walk_ee_pos} must be (x, y, z)")
        if self.episode_seconds <= 0 or not 0 < self.measure_seconds <= self.episode_seconds:
            raise ValueError(
                f"EvalConfig: need 0 < measure_seconds ({self.measure_seconds}) <= "
                f"episode_seconds ({self.episode_seconds})"
            )
        if self.pushes and not 0 <= self.push_at_seconds < self.episode_seconds:
            raise ValueError(
                f"EvalConfig.push_at_seconds={self.push_at_seconds} must lie in "
                f"[0, episode_seconds={self.episode_seconds})"
            )
        if self.envs_per_point < 1:
            raise ValueError(f"EvalConfig.envs_per_point={self.envs_per_point} must be >= 1")
        if self.max_envs_per_call is not None and self.max_envs_per_call < 1:
            raise ValueError(f"EvalConfig.max_envs_per_call={self.max_envs_per_call} must be >= 1")
        if self.reach_orientation not in REACH_ORIENTATIONS:
            raise ValueError(
                f"EvalConfig.reach_orientation={self.reach_orientation!r}: one of "
                f"{REACH_ORIENTATIONS}"
            )
        bad = [m for m in self.modes if m not in MODES]
        if bad or not self.modes or len(set(self.modes)) != len(self.modes):
            raise ValueError(f"EvalConfig.modes={self.modes}: distinct modes out of {MODES}")

    @property
    def twists(self) -> tuple[tuple[float, float, float], ...]:
        """Walk-set twists: the product grid without the zero twist."""
        grid = itertools.product(self.vx, self.vy, self.yaw_rate)
        return tuple(t for t in grid if any(abs(v) > 0 for v in t))

    def smoke(self) -> EvalConfig:
        """Tiny grid (ground, mid, top target; one walk twist; 1 s episodes) for tests."""
        return dataclasses.replace(
            self,
            ee_heights=(0.05, 0.6, 1.2),
            ee_distances=(0.55,),
            ee_yaws=(0.0,),
            vx=(0.5,),
            vy=(0.0,),
            yaw_rate=(0.0,),
            push_at_seconds=0.4,
            episode_seconds=1.0,
            measure_seconds=0.5,
            envs_per_point=1,
        )


@dataclasses.dataclass(frozen=True)
class EvalGrid:
    """One row per env of the evaluation batch (N = points x envs_per_point x (1 + pushes)).

    Attributes:
      twist: (N, 3) commanded base twist.
      ee_pos: (N, 3) commanded EE position, command frame [m].
      ee_quat: (N, 4) commanded EE orientation (pointing), command frame.
      push_timer: (N,) initial push timer [s]; never expires in unpushed episodes.
      reach: (N,) True for the reach set, False for the walk set.
      pushed: (N,) True where the episode is pushed.
      commanded_z: (N,) commanded EE world height [m].
    """

    twist: np.ndarray
    ee_pos: np.ndarray
    ee_quat: np.ndarray
    push_timer: np.ndarray
    reach: np.ndarray
    pushed: np.ndarray
    commanded_z: np.ndarray

    @property
    def size(self) -> int:
        return int(self.twist.shape[0])


def reach_targets(cfg: EvalConfig, frame_height: float) -> list[tuple[float, float, float]]:
    """The reach set's EE positions in the command frame: every height x distance x yaw of the
    grid, `frame_height` being the command-frame origin's height above the ground [m]."""
    return [
        (d * math.cos(y), d * math.sin(y), h - frame_height)
        for h in cfg.ee_heights
        for d in cfg.ee_distances
        for y in cfg.ee_yaws
    ]


def make_grid(cfg: EvalConfig, env: WholeBodyEnv, *, walk: bool = True) -> EvalGrid:
    """The evaluation batch for `env` (its command frame height, pointing orientation, limits).

    Args:
      cfg: the grid.
      env: the env the grid will run in.
      walk: include the walk set (False for `arm_only`).

    Raises:
      ValueError: a grid twist lies outside the task's `CommandLimits`.
    """
    c = env.cfg.command
    lim = c.limits
    for t in cfg.twists if walk else ():
        for v, (lo, hi), name in zip(
            t, (lim.vx, lim.vy, lim.yaw_rate), ("vx", "vy", "yaw_rate"), strict=True
        ):
            if not lo <= v <= hi:
                raise ValueError(
                    f"EvalConfig.{name} value {v} is outside the task's CommandLimits {(lo, hi)}"
                )
    reach_pos = reach_targets(cfg, c.frame_height)
    twists = [(0.0, 0.0, 0.0)] * len(reach_pos)
    positions = list(reach_pos)
    if walk:
        twists += list(cfg.twists)
        positions += [tuple(cfg.walk_ee_pos)] * len(cfg.twists)
    is_reach = np.arange(len(positions)) < len(reach_pos)
    pos = np.asarray(positions, np.float32)
    quat = np.array(jax.vmap(env.pointing_quat)(jnp.asarray(pos)), np.float32)  # writable
    if cfg.reach_orientation == "top_down":
        quat[is_reach] = np.asarray(jax.vmap(env.top_down_quat)(jnp.asarray(pos[is_reach])))
    rep = cfg.envs_per_point
    copies = 2 if cfg.pushes else 1

    def tile(x):
        return np.concatenate([np.repeat(x, rep, axis=0)] * copies, axis=0)

    n = len(positions) * rep
    pushed = np.arange(n * copies) >= n
    return EvalGrid(
        twist=tile(np.asarray(twists, np.float32)),
        ee_pos=tile(pos),
        ee_quat=tile(quat),
        push_timer=np.where(pushed, cfg.push_at_seconds, _NEVER).astype(np.float32),
        reach=tile(is_reach),
        pushed=pushed,
        commanded_z=tile(pos[:, 2] + c.frame_height),
    )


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
      push_timer: () seconds until the first push (`_NEVER` for none).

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
        hold=jnp.full_like(info.ee_traj.hold, _NEVER),
        t=jnp.zeros_like(info.ee_traj.t),
        world=jnp.zeros_like(info.ee_traj.world),  # the grid's goals ride with the trunk
    )
    frame = env.actor_frame(state.data, command, info.last_action)
    history = jnp.broadcast_to(frame, info.history.shape)
    info = info.replace(
        command=command,
        ee_traj=traj,
        twist_timer=jnp.full_like(info.twist_timer, _NEVER),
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


@dataclasses.dataclass(frozen=True)
class Stat:
    """Median and 90th percentile across episodes (NaN where no episode contributed)."""

    median: float
    p90: float
    n: int

    @classmethod
    def of(cls, values: np.ndarray, scale: float = 1.0) -> Stat:
        v = np.asarray(values, np.float64)
        v = v[np.isfinite(v)] * scale
        if v.size == 0:
            return cls(median=math.nan, p90=math.nan, n=0)
        return cls(median=float(np.median(v)), p90=float(np.percentile(v, 90)), n=int(v.size))


@dataclasses.dataclass(frozen=True)
class ModeResult:
    """Evaluation of one mode.

    Attributes:
      mode: the task mode.
      controller: what drove it (policy run and iteration, or the IK/standing baseline).
      episodes: episodes run (all sets, pushed included).
      ee_pos_err_cm: reach-set EE position error [cm].
      ee_ori_err_deg: reach-set EE orientation error [deg].
      vx_err: walk-set |vx error| [m/s]; None when the mode ran no walk set.
      yaw_rate_err: walk-set |yaw-rate error| [rad/s]; None likewise.
      fall_rate: fraction of unpushed episodes that fell.
      fall_rate_pushed: fraction of pushed episodes that fell; None without pushes.
      push_velocity: the task's push magnitude per axis [m/s].
      commanded_z: per unpushed reach episode, commanded EE world height [m].
      reached_z: per unpushed reach episode, mean EE world height over the window [m] (NaN if it
        terminated before the window).
      reach_err_cm: per unpushed reach episode, mean EE position error over the window [cm].
      wall_s: seconds to compile and run this mode.
      ee_sway_cm: reach-set RMS distance of the world EE position from its window mean [cm];
        None in results written before it was measured.
    """

    mode: str
    controller: str
    episodes: int
    ee_pos_err_cm: Stat
    ee_ori_err_deg: Stat
    vx_err: Stat | None
    yaw_rate_err: Stat | None
    fall_rate: float
    fall_rate_pushed: float | None
    push_velocity: float
    commanded_z: tuple[float, ...]
    reached_z: tuple[float, ...]
    reach_err_cm: tuple[float, ...]
    wall_s: float = math.nan
    ee_sway_cm: Stat | None = None


def _window_means(x: np.ndarray, alive: np.ndarray, window: int) -> np.ndarray:
    """(T, N) -> (N,) mean over the last `window` steps where alive; NaN where none."""
    x, a = x[-window:], alive[-window:]
    count = a.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, (x * a).sum(axis=0) / np.maximum(count, 1), np.nan)


def window_sway(pos: np.ndarray, alive: np.ndarray, window: int) -> np.ndarray:
    """(T, N, 3) -> (N,) RMS distance from the mean position over the last `window` alive steps."""
    mean = np.stack([_window_means(p, alive, window) for p in np.moveaxis(pos, -1, 0)], axis=-1)
    return np.sqrt(_window_means(np.sum(np.square(pos - mean), axis=-1), alive, window))


def summarize(
    trace: dict[str, np.ndarray],
    grid: EvalGrid,
    cfg: EvalConfig,
    *,
    ctrl_dt: float,
    mode: str,
    controller: str,
    push_velocity: float,
    wall_s: float = math.nan,
) -> ModeResult:
    """Statistics of one mode's trace (numpy, see the module docstring for the definitions)."""
    window = max(1, int(round(cfg.measure_seconds / ctrl_dt)))
    # A step counts while no termination happened at or before it.
    alive = (np.cumsum(trace["terminated"], axis=0) == 0).astype(np.float64)
    fell = trace["fall"].max(axis=0) > 0
    means = {
        k: _window_means(trace[k], alive, window)
        for k in ("ee_pos_err", "ee_ori_err_deg", "vx_err", "yaw_rate_err", "ee_world_z")
    }
    reach = grid.reach & ~grid.pushed
    walk = ~grid.reach & ~grid.pushed
    has_walk = bool(walk.any())
    return ModeResult(
        mode=mode,
        controller=controller,
        episodes=grid.size,
        ee_pos_err_cm=Stat.of(means["ee_pos_err"][reach], 100.0),
        ee_ori_err_deg=Stat.of(means["ee_ori_err_deg"][reach]),
        vx_err=Stat.of(means["vx_err"][walk]) if has_walk else None,
        yaw_rate_err=Stat.of(means["yaw_rate_err"][walk]) if has_walk else None,
        fall_rate=float(fell[~grid.pushed].mean()),
        fall_rate_pushed=float(fell[grid.pushed].mean()) if grid.pushed.any() else None,
        push_velocity=push_velocity,
        commanded_z=tuple(float(z) for z in grid.commanded_z[reach]),
        reached_z=tuple(float(z) for z in means["ee_world_z"][reach]),
        reach_err_cm=tuple(float(e) * 100.0 for e in means["ee_pos_err"][reach]),
        wall_s=wall_s,
        ee_sway_cm=Stat.of(window_sway(trace["ee_world_pos"], alive, window)[reach], 100.0),
    )


def evaluate_mode(
    task: TaskConfig,
    mode: Mode,
    policy: Policy | None,
    cfg: EvalConfig,
    *,
    controller: str,
) -> ModeResult:
    """Build the env for `mode`, roll the grid and summarise.

    Args:
      task: the run's task config (gains, obs history, command frame); its mode is replaced.
      mode: the mode to evaluate.
      policy: the trained policy for whole_body / decoupled; None for arm_only or standing legs.
      cfg: the grid.
      controller: a label for the table.
    """
    t0 = time.time()
    env = WholeBodyEnv(eval_task(task, cfg, mode))
    grid = make_grid(cfg, env, walk=mode != "arm_only")
    trace = run_grid(env, policy, grid, cfg)
    return summarize(
        trace,
        grid,
        cfg,
        ctrl_dt=env.cfg.ctrl_dt,
        mode=mode,
        controller=controller,
        push_velocity=env.cfg.randomization.push_velocity,
        wall_s=time.time() - t0,
    )


@dataclasses.dataclass(frozen=True)
class EvalResult:
    """A whole evaluation: the config, one `ModeResult` per mode, and where it came from."""

    config: EvalConfig
    modes: tuple[ModeResult, ...]
    run_dir: str = ""
    step: int = -1
    meta: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def mode(self, name: str) -> ModeResult:
        for m in self.modes:
            if m.mode == name:
                return m
        raise KeyError(f"mode {name!r} not evaluated; have {[m.mode for m in self.modes]}")


def evaluate_run(
    run_dir: str | Path,
    cfg: EvalConfig = EvalConfig(),
    *,
    decoupled_run: str | Path | None = None,
    arm_residual_gain: float = 1.0,
) -> EvalResult:
    """Evaluate a whole_body train_wbc run (and optionally a decoupled one) in `cfg.modes`.

    `arm_residual_gain` scales the whole_body policy's arm residual on its IK prior, as
    `wbc.controller.WholeBodyPolicyController` does at deploy (1: as trained).

    Raises:
      FileNotFoundError: a run directory or its checkpoint is missing.
      ValueError: a run was trained in the wrong mode or its config is not a WBC task.
    """
    from wbc.policy import load_wbc

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run directory {run_dir} does not exist")
    wb = load_wbc(run_dir)
    if wb.task.mode != "whole_body":
        raise ValueError(
            f"{run_dir} was trained in mode {wb.task.mode!r}; pass a whole_body run as RUN_DIR "
            "(a decoupled run goes to --decoupled-run)"
        )
    try:
        wb_task = wb.task.with_arm_residual_gain(arm_residual_gain)
    except ValueError as e:
        raise ValueError(f"{run_dir}: {e}") from None
    dec = None
    if decoupled_run is not None:
        if not Path(decoupled_run).is_dir():
            raise FileNotFoundError(f"decoupled run directory {decoupled_run} does not exist")
        dec = load_wbc(decoupled_run)
        if dec.task.mode != "decoupled":
            raise ValueError(
                f"{decoupled_run} was trained in mode {dec.task.mode!r}, not decoupled"
            )
    results = []
    for mode in cfg.modes:
        if mode == "whole_body":
            task, policy = wb_task, wb.policy
            label = f"policy {run_dir.name} (iteration {wb.step})"
            if arm_residual_gain != 1.0:
                label += f", arm residual x{arm_residual_gain:g}"
        elif mode == "decoupled" and dec is not None:
            task, policy = dec.task, dec.policy
            label = f"legs: policy {dec.run_dir.name} (iteration {dec.step}); arm: DLS IK"
        elif mode == "decoupled":
            task, policy = wb.task, None
            label = "legs: standing (zero actions); arm: DLS IK"
        else:
            task, policy = wb.task, None
            label = "legs: default stance; arm: DLS IK (no policy)"
        results.append(evaluate_mode(task, mode, policy, cfg, controller=label))
    meta = {
        "jax_backend": jax.default_backend(),
        "device": str(jax.devices()[0].device_kind),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "decoupled_run": str(decoupled_run) if decoupled_run is not None else None,
        "arm_residual_gain": arm_residual_gain,
    }
    return EvalResult(
        config=cfg, modes=tuple(results), run_dir=str(run_dir), step=wb.step, meta=meta
    )


# ----- serialisation -----------------------------------------------------------------------------


def _clean(x: Any) -> Any:
    """JSON-safe: NaN/inf -> None, tuples -> lists."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def _nan(x: Any) -> float:
    return math.nan if x is None else float(x)


def result_to_dict(result: EvalResult) -> dict[str, Any]:
    """A JSON-ready dict (NaN written as null)."""
    return _clean(dataclasses.asdict(result) | {"meta": dict(result.meta)})


def result_from_dict(d: Mapping[str, Any]) -> EvalResult:
    """Inverse of `result_to_dict`."""

    def stat(s):
        return None if s is None else Stat(median=_nan(s["median"]), p90=_nan(s["p90"]), n=s["n"])

    def tuple_fields(cls, raw):
        out = dict(raw)
        for f in dataclasses.fields(cls):
            if f.name in out and isinstance(out[f.name], list):
                out[f.name] = tuple(tuple(v) if isinstance(v, list) else v for v in out[f.name])
        return out

    modes = []
    for m in d["modes"]:
        m = dict(m)
        for k in ("ee_pos_err_cm", "ee_ori_err_deg", "vx_err", "yaw_rate_err"):
            m[k] = stat(m[k])
        m["ee_sway_cm"] = stat(m.get("ee_sway_cm"))  # absent in results written before it
        for k in ("commanded_z", "reached_z", "reach_err_cm"):
            m[k] = tuple(_nan(v) for v in m[k])
        m["wall_s"] = _nan(m.get("wall_s"))
        modes.append(ModeResult(**m))
    return EvalResult(
        config=EvalConfig(**tuple_fields(EvalConfig, d["config"])),
        modes=tuple(modes),
        run_dir=d.get("run_dir", ""),
        step=d.get("step", -1),
        meta=d.get("meta", {}),
    )


def load_result(path: str | Path) -> EvalResult:
    """Read an `eval.json`."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist (run experiments/eval_wbc.py first)")
    return result_from_dict(json.loads(path.read_text()))


# ----- report ------------------------------------------------------------------------------------


def _fmt(x: float | None, digits: int = 1) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x:.{digits}f}"


def _fmt_stat(s: Stat | None, digits: int) -> str:
    if s is None or s.n == 0:
        return "n/a"
    return f"{_fmt(s.median, digits)} / {_fmt(s.p90, digits)}"


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100.0 * x:.1f} %"


def height_table(modes: Sequence[ModeResult]) -> list[tuple[float, dict[str, tuple[float, float]]]]:
    """Per commanded height: `{mode: (median EE error [cm], median reached height [m])}`."""
    heights = sorted({round(z, 4) for m in modes for z in m.commanded_z})
    rows = []
    for h in heights:
        cells = {}
        for m in modes:
            z = np.asarray(m.commanded_z)
            sel = np.isclose(z, h, atol=1e-4)
            err = np.asarray(m.reach_err_cm)[sel]
            reached = np.asarray(m.reached_z)[sel]
            ok = np.isfinite(err)
            cells[m.mode] = (
                float(np.median(err[ok])) if ok.any() else math.nan,
                float(np.median(reached[ok])) if ok.any() else math.nan,
            )
        rows.append((h, cells))
    return rows


def markdown_table(result: EvalResult | Sequence[ModeResult]) -> str:
    """The evaluation as markdown: the summary table per mode, then EE error by target height."""
    modes = result.modes if isinstance(result, EvalResult) else tuple(result)
    lines = []
    if isinstance(result, EvalResult):
        c = result.config
        lines += [
            f"Run `{result.run_dir}` (iteration {result.step}); "
            f"{len(c.ee_heights) * len(c.ee_distances) * len(c.ee_yaws)} EE targets "
            f"(world z {min(c.ee_heights):.2f}-{max(c.ee_heights):.2f} m) and "
            f"{len(c.twists)} base twists, {c.envs_per_point} episode(s) each, "
            f"{c.episode_seconds:g} s episodes, errors over the last {c.measure_seconds:g} s.",
            "",
        ]
    push = next((m.push_velocity for m in modes), math.nan)
    lines += [
        "| mode | controller | EE pos err median / p90 [cm] | EE ori err median / p90 [deg] "
        "| EE world sway median / p90 [cm] "
        "| vx err median / p90 [m/s] | yaw-rate err median / p90 [rad/s] | falls "
        f"| falls, pushes ≤ {_fmt(push, 2)} m/s | episodes |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in modes:
        lines.append(
            f"| {m.mode} | {m.controller} | {_fmt_stat(m.ee_pos_err_cm, 1)} "
            f"| {_fmt_stat(m.ee_ori_err_deg, 1)} | {_fmt_stat(m.ee_sway_cm, 1)} "
            f"| {_fmt_stat(m.vx_err, 3)} "
            f"| {_fmt_stat(m.yaw_rate_err, 3)} | {_pct(m.fall_rate)} "
            f"| {_pct(m.fall_rate_pushed)} | {m.episodes} |"
        )
    rows = height_table(modes)
    if rows:
        lines += [
            "",
            "EE position error [cm] / reached EE height [m] (medians) by commanded height:",
            "",
            "| commanded z [m] | " + " | ".join(m.mode for m in modes) + " |",
            "|---|" + "---|" * len(modes),
        ]
        for h, cells in rows:
            lines.append(
                f"| {h:.2f} | "
                + " | ".join(
                    f"{_fmt(cells[m.mode][0])} / {_fmt(cells[m.mode][1], 2)}" for m in modes
                )
                + " |"
            )
    return "\n".join(lines) + "\n"


_MODE_STYLE = {
    "whole_body": ("tab:blue", "o"),
    "decoupled": ("tab:orange", "s"),
    "arm_only": ("tab:green", "^"),
}


def workspace_plot(result: EvalResult | Sequence[ModeResult], path: str | Path) -> Path:
    """Reached vs commanded EE world height per mode, and EE error vs commanded height (PNG).

    Dots are episodes, lines the per-height medians; the dashed diagonal is perfect reaching.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    modes = result.modes if isinstance(result, EvalResult) else tuple(result)
    rows = height_table(modes)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.5))
    top = max([h for h, _ in rows] + [1.2]) + 0.1
    ax0.plot([0, top], [0, top], "k--", lw=1, label="commanded")
    ax0.axhline(0.0, color="0.5", lw=0.8)
    for i, m in enumerate(modes):
        color, marker = _MODE_STYLE.get(m.mode, (f"C{i}", "o"))
        # Small horizontal offsets per mode so overlapping episodes stay visible.
        dx = 0.012 * (i - (len(modes) - 1) / 2)
        z = np.asarray(m.commanded_z) + dx
        ax0.scatter(z, m.reached_z, s=12, alpha=0.35, color=color, marker=marker)
        ax1.scatter(z, m.reach_err_cm, s=12, alpha=0.35, color=color, marker=marker)
        hs = np.asarray([h for h, _ in rows]) + dx
        ax0.plot(hs, [c[m.mode][1] for _, c in rows], "-", marker=marker, color=color, label=m.mode)
        ax1.plot(hs, [c[m.mode][0] for _, c in rows], "-", marker=marker, color=color, label=m.mode)
    ax0.set_xlabel("commanded EE height above ground [m]")
    ax0.set_ylabel("reached EE height [m]")
    ax0.set_title("workspace: reached vs commanded height")
    ax0.set_xlim(0, top)
    ax0.set_ylim(-0.05, top)
    ax1.set_xlabel("commanded EE height above ground [m]")
    ax1.set_ylabel("EE position error [cm]")
    ax1.set_title("EE position error by target height")
    ax1.set_ylim(bottom=0)
    for a in (ax0, ax1):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_report(result: EvalResult, out_dir: str | Path) -> dict[str, Path]:
    """Write `eval.json`, `eval.md` and `workspace.png` into `out_dir`; return their paths.

    Without matplotlib the plot is skipped with a warning (`workspace_plot` redraws it from the
    JSON: `workspace_plot(load_result(".../eval.json"), path)`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": out / "eval.json",
        "markdown": out / "eval.md",
        "workspace": out / "workspace.png",
    }
    paths["json"].write_text(json.dumps(result_to_dict(result), indent=2) + "\n")
    paths["markdown"].write_text(markdown_table(result))
    try:
        workspace_plot(result, paths["workspace"])
    except ImportError as e:  # a machine without matplotlib still gets the JSON and the table
        warnings.warn(f"workspace.png not written ({e}); replot from eval.json", stacklevel=2)
        del paths["workspace"]
    return paths
