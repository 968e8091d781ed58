"""Closed-loop transfer: a trained WBC on the evaluation grid in C MuJoCo, against its MJX eval.

The fidelity rule for cheap MJX physics: a policy trained under them must keep its behaviour in
an accurate simulator. The reference (`ReferencePhysics`) is C MuJoCo with MuJoCo's default
solver settings, a 2 ms step and the full collision model (self-contacts, every body against
the floor); the robot's integrator (`implicitfast`, which the stiff position servos need) and
cone stay the model's. The policy acts through the deploy step (`wbc.task.deploy`, e.g. by
`wbc.controller.WholeBodyPolicyController`), on the robot's qpos and qvel alone.

Each C MuJoCo episode is paired with one MJX grid episode (`wbc.eval.rollout.run_grid`): the
same reset draw (initial yaw, joint noise), the same fixed command (gripper included) and the
same push velocities, reproduced from the PRNG keys `run_grid` uses. What differs besides the
physics: the MJX policy sees the task's observation noise, the deployed one none, and the MJX
env reads positions from the start of its last substep. Every step is scored by the MJX env's
own maps (`kinematics`, `tracking_metrics`, the fall and self-collision tests) on the robot's
state, and summarised by `wbc.eval.stats.summarize`, so both sides use one definition.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from typing import Literal

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from envs import robot
from wbc.command import Command
from wbc.eval.grid import EvalConfig, EvalGrid, make_grid
from wbc.eval.rollout import CPU_CHUNK, eval_task, fix_command
from wbc.eval.stats import ModeResult, summarize
from wbc.task import rewards
from wbc.task.config import FALL_HEIGHT, FALL_UPRIGHT, CommandConfig, TaskConfig
from wbc.task.env import WholeBodyEnv
from wbc.task.kinematics import RobotSpec, kinematics, robot_data

Controller = Callable[[mujoco.MjData, Command], np.ndarray]
"""A reset controller: `(data, command) -> ctrl (nu,)` once per control step (it has `reset`)."""

# Solver fields of `mujoco.MjSpec().option` that make up "MuJoCo's default solver settings".
SOLVER_FIELDS = ("solver", "iterations", "ls_iterations", "tolerance", "ls_tolerance")


@dataclasses.dataclass(frozen=True)
class ReferencePhysics:
    """The C MuJoCo model a transfer check runs in.

    Attributes:
      timestep: physics step [s]; the control step must be a whole number of them.
      collisions: "full": every collision geom (self-contacts, trunk/arm/knees on the floor);
        "feet": the training env's feet-only contacts.
      solver: "mujoco": MuJoCo's defaults (`SOLVER_FIELDS` of `mujoco.MjSpec().option`: Newton,
        100 iterations, 50 line-search, tolerance 1e-8); "training": the task's
        (`TaskConfig.solver`); "scenes": the scenes' (`envs.robot.SolverSettings()`).
    """

    timestep: float = 0.002
    collisions: Literal["full", "feet"] = "full"
    solver: Literal["mujoco", "training", "scenes"] = "mujoco"

    def __post_init__(self):
        if not self.timestep > 0:
            raise ValueError(f"ReferencePhysics.timestep={self.timestep} must be > 0 s")
        if self.collisions not in ("full", "feet"):
            raise ValueError(f"ReferencePhysics.collisions={self.collisions!r}: 'full' or 'feet'")
        if self.solver not in ("mujoco", "training", "scenes"):
            raise ValueError(
                f"ReferencePhysics.solver={self.solver!r}: 'mujoco', 'training' or 'scenes'"
            )

    @classmethod
    def training(cls, task: TaskConfig) -> ReferencePhysics:
        """C MuJoCo at the training env's settings (its step, contacts and solver)."""
        return cls(timestep=task.sim_dt, collisions="feet", solver="training")

    @classmethod
    def scenes(cls) -> ReferencePhysics:
        """The scenes' C MuJoCo (`envs.robot.load_model("full")`: its XML step, full
        collisions, `SolverSettings()`): what `experiments/hold_targets.py` holds in by default."""
        return cls(
            timestep=robot.load_model("full").opt.timestep, collisions="full", solver="scenes"
        )

    def build(self, task: TaskConfig) -> mujoco.MjModel:
        """The robot on a floor under these settings, with the task's leg gains.

        Raises:
          ValueError: the task's control step is not a whole number of `timestep`s.
        """
        ratio = task.ctrl_dt / self.timestep
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"ReferencePhysics.timestep={self.timestep}: the control step {task.ctrl_dt} s "
                "must be a whole number of physics steps"
            )
        solver = {"training": task.solver, "scenes": robot.SolverSettings()}.get(self.solver)
        spec = robot.robot_spec(self.collisions, solver=solver)
        if self.solver == "mujoco":
            default = mujoco.MjSpec().option
            for name in SOLVER_FIELDS:
                setattr(spec.option, name, getattr(default, name))
        spec.option.timestep = self.timestep
        model = spec.compile()
        robot.set_leg_gains(model, task.leg_kp, task.leg_kd)
        return model


class StateMeter:
    """The MJX env's per-step scores of robot states (qpos, qvel) under a command, jitted.

    Scores a (T, ...) sequence in one call: the `wbc.task.rewards.tracking_metrics`, the fall
    test of `WholeBodyEnv.step`, its self-collision test (arm probes in the trunk box) and the
    EE's world position, from the positions `robot_data` computes on the robot-alone model.
    """

    def __init__(self, command_cfg: CommandConfig):
        mj_model = robot.load_model("feet")
        self.spec = RobotSpec.from_model(mj_model)
        self._model = mjx.put_model(mj_model)
        self._score = jax.jit(functools.partial(_score_states, self.spec, command_cfg))

    def __call__(
        self, qpos: np.ndarray, qvel: np.ndarray, command: Command
    ) -> dict[str, np.ndarray]:
        """Args: qpos (T, nq), qvel (T, nv) of the robot alone; command: one unbatched `Command`.

        Returns: `track/*` (T,), "fall" (T,), "self_collision" (T,), "ee_world_pos" (T, 3).
        """
        cmd = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), command)
        out = self._score(
            self._model, jnp.asarray(qpos, jnp.float32), jnp.asarray(qvel, jnp.float32), cmd
        )
        return {k: np.asarray(v) for k, v in out.items()}


@functools.lru_cache(maxsize=4)
def state_meter(command_cfg: CommandConfig) -> StateMeter:
    """One `StateMeter` (one compile) per command frame."""
    return StateMeter(command_cfg)


def _score_states(spec: RobotSpec, cfg: CommandConfig, model, qpos, qvel, command):
    def one(q, v):
        kin = kinematics(spec, cfg, robot_data(model, q, v))
        out = rewards.tracking_metrics(kin, command)
        out["fall"] = (kin.gravity_body[2] > -FALL_UPRIGHT) | (kin.base_pos[2] < FALL_HEIGHT)
        out["self_collision"] = jnp.any(kin.penetration[: len(robot.ARM_PROBES)] > 0)
        out["ee_world_pos"] = kin.ee_pos_world
        return out

    return jax.vmap(one)(qpos, qvel)


@struct.dataclass
class EpisodeStarts:
    """What each grid episode starts from, as the MJX grid rollout draws it (numpy, N rows).

    Attributes:
      qpos: (N, nq) the reset pose (initial yaw, joint noise) of the robot alone.
      command: `Command` with (N, ...) leaves: the fixed command, gripper included.
      key: (N, 2) the env's PRNG key after reset (its push draws come from it).
      push_timer: (N,) seconds to the first push (`NEVER` when unpushed).
    """

    qpos: np.ndarray
    command: Command
    key: np.ndarray
    push_timer: np.ndarray


def grid_chunk(n: int, cfg: EvalConfig, backend: str) -> int:
    """Envs per jitted call of `run_grid` on `backend` (its chunking decides its reset keys)."""
    return min(n, cfg.max_envs_per_call or (n if backend == "gpu" else CPU_CHUNK))


def episode_starts(
    env: WholeBodyEnv, grid: EvalGrid, cfg: EvalConfig, backend: str
) -> EpisodeStarts:
    """The reset states and fixed commands `wbc.eval.rollout.run_grid` rolls on `backend` (its
    chunks and keys: chunk i resets with `split(fold_in(PRNGKey(seed), i), chunk)`)."""
    n = grid.size
    chunk = grid_chunk(n, cfg, backend)

    @jax.jit
    def starts(keys, twist, pos, quat, timer):
        state = jax.vmap(env.reset)(keys)
        state = jax.vmap(lambda s, t, p, q, pt: fix_command(env, s, t, p, q, pt))(
            state, twist, pos, quat, timer
        )
        return state.data.qpos, state.info.command, state.info.key, state.info.push_timer

    parts = []
    for i, start in enumerate(range(0, n, chunk)):
        idx = np.minimum(np.arange(start, start + chunk), n - 1)
        keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(cfg.seed), i), chunk)
        out = starts(
            keys, grid.twist[idx], grid.ee_pos[idx], grid.ee_quat[idx], grid.push_timer[idx]
        )
        keep = min(chunk, n - start)
        parts.append(jax.tree_util.tree_map(lambda x, k=keep: np.asarray(x)[:k], out))
    qpos, command, key, timer = jax.tree_util.tree_map(lambda *x: np.concatenate(x), *parts)
    return EpisodeStarts(qpos=qpos, command=command, key=key, push_timer=timer)


def push_velocities(env: WholeBodyEnv, starts: EpisodeStarts, num_steps: int) -> np.ndarray:
    """(N, T, 2) the world xy velocity kick each grid episode gets before each control step.

    The draws and the timer of `WholeBodyEnv.step_with_model` / `_maybe_push`: each step splits
    the env key five ways (the second for the push), draws uniform(+-push_velocity) per axis,
    applies it when the timer is <= 0, then resets the timer to `push_seconds` or counts down.
    """
    rand = env.cfg.randomization
    if not rand.enabled or rand.push_velocity <= 0:
        return np.zeros((starts.push_timer.shape[0], num_steps, 2), np.float32)

    def episode(key, timer):
        def step(carry, _):
            key, timer = carry
            key, k_push, *_ = jax.random.split(key, 5)
            v = jax.random.uniform(
                k_push, (2,), minval=-rand.push_velocity, maxval=rand.push_velocity
            )
            push = jnp.where(timer <= 0, v, 0.0)
            timer = jnp.where(timer <= 0, rand.push_seconds, timer - env.cfg.ctrl_dt)
            return (key, timer), push

        return jax.lax.scan(step, (key, timer), None, length=num_steps)[1]

    keys, timers = jnp.asarray(starts.key), jnp.asarray(starts.push_timer)
    return np.asarray(jax.jit(jax.vmap(episode))(keys, timers))


def run_episode(
    model: mujoco.MjModel,
    controller,
    qpos0: np.ndarray,
    command: Command,
    pushes: np.ndarray,
    ctrl_dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One C MuJoCo episode from `qpos0` at rest under a fixed command.

    Per control step: the controller's targets from the state, the push (`pushes[k]`, world xy
    velocity) added to the base, then `ctrl_dt` of physics. The robot-alone model's qpos/qvel
    layout is required (the robot on a floor, no other bodies).

    Returns:
      (qpos (T, nq), qvel (T, nv)) after each control step; NaN from a diverged step on.
    """
    data = mujoco.MjData(model)
    data.qpos[:] = qpos0
    data.ctrl[:] = robot.default_ctrl(model)
    mujoco.mj_forward(model, data)
    controller.reset(model, data)
    root = model.jnt_dofadr[model.joint(robot.ROOT_JOINT).id]
    substeps = int(round(ctrl_dt / model.opt.timestep))
    steps = pushes.shape[0]
    qpos, qvel = np.full((steps, model.nq), np.nan), np.full((steps, model.nv), np.nan)
    for k in range(steps):
        data.ctrl[:] = controller(data, command)
        data.qvel[root : root + 2] += pushes[k]
        mujoco.mj_step(model, data, nstep=substeps)
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            break
        qpos[k], qvel[k] = data.qpos, data.qvel
    return qpos, qvel


def episode_trace(meter: StateMeter, qpos: np.ndarray, qvel: np.ndarray, command: Command) -> dict:
    """One episode's per-step record, as a `wbc.eval.rollout.Trace` row (T,) / (T, 3).

    A diverged step (NaN state) counts as fallen and terminated, as the MJX env's sanitised
    zero state would."""
    bad = ~np.all(np.isfinite(qpos), axis=1) | ~np.all(np.isfinite(qvel), axis=1)
    m = meter(np.nan_to_num(qpos), np.nan_to_num(qvel), command)
    fall = m["fall"] | bad
    steps = qpos.shape[0]
    return {
        "ee_pos_err": m["track/ee_pos_err"],
        "ee_ori_err_deg": m["track/ee_ori_err_deg"],
        "vx_err": m["track/vx_err"],
        "yaw_rate_err": m["track/yaw_rate_err"],
        "ee_world_z": m["track/ee_world_z"],
        "fall": fall.astype(np.float32),
        "terminated": (fall | m["self_collision"]).astype(np.float32),
        "cmd_ee_pos": np.broadcast_to(np.asarray(command.ee_pos), (steps, 3)),
        "cmd_twist": np.broadcast_to(np.asarray(command.base_twist), (steps, 3)),
        "ee_world_pos": m["ee_world_pos"],
    }


def reference_eval(
    task: TaskConfig,
    controller,
    cfg: EvalConfig,
    physics: ReferencePhysics,
    *,
    backend: str,
    label: str,
) -> ModeResult:
    """The whole_body grid (`cfg`, pushes included) in C MuJoCo under `physics`, summarised as
    the MJX evaluation summarises its own (`wbc.eval.stats.summarize`).

    Args:
      task: the policy's task config (command frame, gains, timing, push settings).
      controller: the deployed policy (`reset(model, data)`, `(data, command) -> ctrl`).
      cfg: the grid.
      physics: the C MuJoCo settings.
      backend: the backend of the MJX evaluation paired with this one ("cpu" or "gpu"): its
        chunking decides the reset draws to reproduce.
      label: the result's controller label.
    """
    t0 = time.time()
    env = WholeBodyEnv(eval_task(task, cfg, "whole_body"))
    grid = make_grid(cfg, env)
    starts = episode_starts(env, grid, cfg, backend)
    num_steps = int(round(cfg.episode_seconds / env.cfg.ctrl_dt))
    pushes = push_velocities(env, starts, num_steps)
    model = physics.build(env.cfg)
    if (model.nq, model.nv) != (env.mj_model.nq, env.mj_model.nv):
        raise ValueError(
            f"the reference model's (nq, nv) = {(model.nq, model.nv)} differ from the robot "
            f"alone's {(env.mj_model.nq, env.mj_model.nv)}"
        )
    meter = state_meter(env.cfg.command)
    rows = []
    for i in range(grid.size):
        command = jax.tree_util.tree_map(lambda x, i=i: x[i], starts.command)
        qpos, qvel = run_episode(
            model, controller, starts.qpos[i], command, pushes[i], env.cfg.ctrl_dt
        )
        rows.append(episode_trace(meter, qpos, qvel, command))
    trace = {k: np.stack([r[k] for r in rows], axis=1) for k in rows[0]}  # (T, N, ...)
    return summarize(
        trace,
        grid,
        cfg,
        ctrl_dt=env.cfg.ctrl_dt,
        mode="whole_body",
        controller=label,
        push_velocity=env.cfg.randomization.push_velocity,
        wall_s=time.time() - t0,
    )


def ratio(value: float, base: float) -> float:
    """value / base; 1 where both are 0, inf where only the base is (NaN stays NaN: a failing
    comparison)."""
    if base > 0:
        return float(value / base)
    return 1.0 if value == 0 else float("inf")


def compare(mjx_result: ModeResult, ref: ModeResult, tolerance: float) -> dict:
    """The grid half of the verdict: C MuJoCo's median EE position, vx and yaw-rate errors within
    `tolerance` x MJX's, and no fall, pushed or not. p90 ratios are reported, not gated."""
    checks = {}
    for name in ("ee_pos_err_cm", "vx_err", "yaw_rate_err"):
        a, b = getattr(ref, name), getattr(mjx_result, name)
        if a is None or b is None:
            raise ValueError(f"compare: {name} missing (the grid needs reach and walk sets)")
        r = ratio(a.median, b.median)
        checks[name] = {
            "mjx": b.median,
            "mujoco": a.median,
            "ratio": r,
            "ratio_p90": ratio(a.p90, b.p90),
            "pass": r <= tolerance,
        }
    falls = {"mjx": mjx_result.fall_rate, "mujoco": ref.fall_rate}
    falls["pass"] = ref.fall_rate == 0.0
    pushed = {"mjx": mjx_result.fall_rate_pushed, "mujoco": ref.fall_rate_pushed}
    pushed["pass"] = ref.fall_rate_pushed in (None, 0.0)
    checks["fall_rate"], checks["fall_rate_pushed"] = falls, pushed
    return {"checks": checks, "pass": all(c["pass"] for c in checks.values())}


def compare_holds(base: dict, ref: dict, tolerance: float) -> dict:
    """A hold set's verdict: its median world EE error under the reference physics within
    `tolerance` x the baseline's, and no fall. Both are `experiments/hold_targets.py` summaries
    (`ee_err_cm`, `sway_cm`, `base_drift_cm` medians / p90 [cm], `falls`); sway and drift ratios
    are reported, not gated."""

    keys = ("ee_err_cm", "sway_cm", "base_drift_cm")
    ratios = {k: ratio(ref[k]["median"], base[k]["median"]) for k in keys}
    ee_ok, falls_ok = ratios["ee_err_cm"] <= tolerance, ref["falls"] == 0
    return {
        "ratios": ratios,
        "falls": {"base": base["falls"], "mujoco": ref["falls"]},
        "ee_pass": ee_ok,
        "falls_pass": falls_ok,
        "pass": ee_ok and falls_ok,
    }
