"""Solver-settings fidelity: fast training settings vs MuJoCo's defaults on the same motions.

    python experiments/solver_fidelity.py                    # prints a markdown table and JSON lines
    python experiments/solver_fidelity.py --motions trot     # one motion

Motions (open loop, 50 Hz targets, 4 substeps of 5 ms unless a row names another timestep,
feet-only contacts as in training):
  stand      default targets for 5 s
  trot       diagonal-pair sinusoidal thigh/calf targets at 2 Hz for 5 s
  arm_swing  shoulder/elbow/waist sinusoids while standing, 5 s
Error = max over time of |base position - reference| and |EE position - reference|, where the
reference runs MuJoCo's default solver (100 iterations, 50 line-search iterations).
C MuJoCo is used for the sweep (same constraint solver as MJX's jax implementation); the last
column checks MJX itself at the training settings against C MuJoCo at the same settings.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Literal

if not __package__:  # `python experiments/solver_fidelity.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax
import mujoco
import numpy as np
from mujoco import mjx

from envs import robot
from experiments.cli import parse

MOTION_SECONDS = 5.0
CONTROL_DT = 0.02
TIMESTEP = 0.005  # the training env's (4 substeps per control step)
# (iterations, line-search iterations, timestep [s]) of the trajectories every row is compared to.
REFERENCE = (100, 50, TIMESTEP)
# name -> settings as REFERENCE. The 2.5 ms row shows how far the reference itself is from a
# finer step (the trot is contact-rich chaos); the 10 ms row is the 2-substep option
# bench_env.py times.
SETTINGS = {
    "default (100/50)": REFERENCE,
    "train (4/8)": (4, 8, TIMESTEP),
    "playground (1/5)": (1, 5, TIMESTEP),
    "default 2.5 ms (100/50)": (100, 50, 0.0025),
    "train 10 ms (4/8)": (4, 8, 0.01),
}


Motion = Literal["stand", "trot", "arm_swing"]


@dataclasses.dataclass(frozen=True)
class FidelityConfig:
    """Which motions the sweep runs.

    Attributes:
      motions: the open-loop motions to compare (every row of `SETTINGS` runs each).
    """

    motions: tuple[Motion, ...] = ("stand", "trot", "arm_swing")


def targets(motion: str, t: float, ctrl0: np.ndarray) -> np.ndarray:
    ctrl = ctrl0.copy()
    if motion == "trot":
        phase = 2 * np.pi * 2.0 * t
        for leg, sign in zip(range(4), (1, -1, -1, 1), strict=True):  # FR+RL vs FL+RR
            s = np.sin(phase) * sign
            ctrl[3 * leg + 1] += 0.25 * max(s, 0)
            ctrl[3 * leg + 2] -= 0.5 * max(s, 0)
    elif motion == "arm_swing":
        ctrl[12] += 0.8 * np.sin(2 * np.pi * 0.5 * t)
        ctrl[13] += 0.4 * np.sin(2 * np.pi * 0.7 * t)
        ctrl[14] += 0.5 * np.sin(2 * np.pi * 0.6 * t)
    return ctrl


def _model(iterations: int, ls: int, timestep: float) -> tuple[mujoco.MjModel, int]:
    """Feet-only model at these solver settings, and its substeps per control step."""
    m = robot.load_model("feet", solver=robot.SolverSettings(iterations, ls))
    m.opt.timestep = timestep
    substeps = int(round(CONTROL_DT / timestep))
    if abs(substeps * timestep - CONTROL_DT) > 1e-9:
        raise ValueError(f"timestep {timestep} does not divide the control step {CONTROL_DT}")
    return m, substeps


def run_c(
    iterations: int, ls: int, motion: str, timestep: float = TIMESTEP
) -> tuple[np.ndarray, np.ndarray]:
    m, substeps = _model(iterations, ls, timestep)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    ctrl0 = d.ctrl.copy()
    ee = m.site(robot.EE_SITE).id
    base, ees = [], []
    for k in range(int(MOTION_SECONDS / CONTROL_DT)):
        d.ctrl[:] = targets(motion, k * CONTROL_DT, ctrl0)
        mujoco.mj_step(m, d, nstep=substeps)
        base.append(d.qpos[:3].copy())
        ees.append(d.site_xpos[ee].copy())
    return np.array(base), np.array(ees)


def run_mjx(
    iterations: int, ls: int, motion: str, timestep: float = TIMESTEP
) -> tuple[np.ndarray, np.ndarray]:
    m, substeps = _model(iterations, ls, timestep)
    mx = mjx.put_model(m)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    ctrl0 = d.ctrl.copy()
    n = int(MOTION_SECONDS / CONTROL_DT)
    ctrls = np.stack([targets(motion, k * CONTROL_DT, ctrl0) for k in range(n)])
    ee = m.site(robot.EE_SITE).id

    @jax.jit
    def roll(dx, ctrls):
        def body(x, c):
            x = x.replace(ctrl=c)
            x = jax.lax.fori_loop(0, substeps, lambda _, y: mjx.step(mx, y), x)
            return x, (x.qpos[:3], x.site_xpos[ee])

        return jax.lax.scan(body, dx, ctrls)[1]

    base, ees = roll(mjx.put_data(m, d), ctrls)
    return np.asarray(base), np.asarray(ees)


def main(cfg: FidelityConfig | None = None) -> list[dict]:
    cfg = cfg or FidelityConfig()
    rows = []
    for motion in cfg.motions:
        ref_it, ref_ls, ref_dt = REFERENCE
        ref_base, ref_ee = run_c(ref_it, ref_ls, motion, ref_dt)
        for name, (it, ls, dt) in SETTINGS.items():
            same = (it, ls, dt) == REFERENCE  # C MuJoCo is deterministic: no second run
            base, ee = (ref_base, ref_ee) if same else run_c(it, ls, motion, dt)
            row = {
                "motion": motion,
                "settings": name,
                "timestep": dt,
                "max_base_err_cm": float(np.abs(base - ref_base).max() * 100),
                "max_ee_err_cm": float(np.linalg.norm(ee - ref_ee, axis=-1).max() * 100),
                "final_height": float(base[-1, 2]),
                "finite": bool(np.isfinite(base).all()),
            }
            if name.startswith("train"):
                mbase, mee = run_mjx(it, ls, motion, dt)
                row["mjx_vs_c_same_settings_cm"] = float(
                    max(np.abs(mbase - base).max(), np.linalg.norm(mee - ee, axis=-1).max()) * 100
                )
            rows.append(row)
            print(json.dumps(row), flush=True)
    print(
        "\n| motion | settings | max base err (cm) | max EE err (cm) | final height (m) | MJX vs C (cm) |"
    )
    print("|---|---|---|---|---|---|")
    for r in rows:
        mj = r.get("mjx_vs_c_same_settings_cm")
        print(
            f"| {r['motion']} | {r['settings']} | {r['max_base_err_cm']:.2f} | {r['max_ee_err_cm']:.2f} "
            f"| {r['final_height']:.3f} | {'' if mj is None else f'{mj:.2f}'} |"
        )
    return rows


if __name__ == "__main__":
    main(parse(FidelityConfig, description=__doc__))
