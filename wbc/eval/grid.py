"""The WBC evaluation grid: a fixed set of commands, one per env of the evaluation batch.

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
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np

from wbc.task.config import MODES, Mode
from wbc.task.env import WholeBodyEnv

REACH_ORIENTATIONS = ("pointing", "top_down")

# Longer than any episode: a hold or timer that never expires [s].
NEVER = 1.0e9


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
        push_timer=np.where(pushed, cfg.push_at_seconds, NEVER).astype(np.float32),
        reach=tile(is_reach),
        pushed=pushed,
        commanded_z=tile(pos[:, 2] + c.frame_height),
    )
