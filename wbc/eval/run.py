"""Evaluating a trained run: one env per mode, the grid rolled and summarised (`EvalResult`)."""

from __future__ import annotations

import time
from pathlib import Path

import jax

from wbc.eval.grid import EvalConfig, make_grid
from wbc.eval.rollout import Policy, eval_task, run_grid
from wbc.eval.stats import EvalResult, ModeResult, summarize
from wbc.task.config import Mode, TaskConfig
from wbc.task.env import WholeBodyEnv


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


def evaluate_run(
    run_dir: str | Path,
    cfg: EvalConfig | None = None,
    *,
    decoupled_run: str | Path | None = None,
    arm_residual_gain: float = 1.0,
) -> EvalResult:
    """Evaluate a whole_body train_wbc run (and optionally a decoupled one) in `cfg.modes`
    (`cfg` None: the default `EvalConfig`).

    `arm_residual_gain` scales the whole_body policy's arm residual on its IK prior, as
    `wbc.controller.WholeBodyPolicyController` does at deploy (1: as trained).

    Raises:
      FileNotFoundError: a run directory or its checkpoint is missing.
      ValueError: a run was trained in the wrong mode or its config is not a WBC task.
    """
    from wbc.policy import load_wbc

    cfg = EvalConfig() if cfg is None else cfg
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
