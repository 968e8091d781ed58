"""The measurements of docs/notes/deploy.md, "WBC export parity and the arm IK's numerics".

    PYTHONPATH=$PWD nice -n 10 python docs/notes/deploy_ik_parity.py [--steps 1000]

Records `--steps` C MuJoCo steps of the shipped WBC (`wbc.export.record`, seed 0), then prints:
1. the orientation error of the IK (`envs.math.rotation_error`, and `wbc.ik.rotation_error`)
   on every recorded EE rotation pair, against float64 (scipy);
2. the IK's error vector as the two compiled full steps compute it on the same inputs: the
   controller's jit (params closed over, model an argument) against the exported step's
   (params arguments, model closed over); `dls_step` is swapped for the identity on the error
   there, so arm_ik_new - arm_ik = ik_gain * error;
3. with `wbc.ik.rotation_error` in the IK (patched in, as `wbc/task/actions.py` would call it):
   the exported step's targets on the recorded inputs against the controller's as recorded
   (the behaviour change), then parity on a new recording made with the patched controller;
4. the unpatched exported step's arm IK state under 1-ulp noise on the state inputs (base
   quaternion, gyro, joint positions; 4 draws): how far the trained IK itself is defined.
Parts 2 to 4 run in subprocesses: the patches must be in place before anything is traced.
"""

from __future__ import annotations

import argparse
import functools
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

OUTPUTS = ("joint_target", "carry/arm_ik", "carry/last_action")


def _recorded(steps: int, path: Path):
    from wbc.controller import DEFAULT_WBC_CHECKPOINT, WholeBodyPolicyController
    from wbc.export import record

    rec = record(WholeBodyPolicyController(DEFAULT_WBC_CHECKPOINT), steps, seed=0)
    path.write_bytes(pickle.dumps((rec.inputs, rec.outputs)))
    return rec


def _exported_step():
    """(jitted exported-style step(params, inputs), params, controller) of the shipped WBC."""
    import jax

    from wbc.controller import DEFAULT_WBC_CHECKPOINT, WholeBodyPolicyController
    from wbc.export.step import ExportedStep, Gains, flat_params
    from wbc.policy import load_wbc

    ctrl = WholeBodyPolicyController(DEFAULT_WBC_CHECKPOINT)
    loaded = load_wbc(DEFAULT_WBC_CHECKPOINT)
    es = ExportedStep(ctrl.cfg, loaded.nets, loaded.normalizer)
    params = flat_params(loaded.params, loaded.normalizer, Gains.from_model(es.mj_model))
    return jax.jit(es.step_fn()), params, ctrl, loaded


def part1(rec_path: Path) -> None:
    import jax
    import jax.numpy as jnp
    from mujoco import mjx
    from scipy.spatial.transform import Rotation

    import wbc.ik
    from envs import math as rot
    from wbc.export.step import robot_qpos_qvel
    from wbc.task.kinematics import RobotSpec, kinematics, robot_data, training_model

    ins, _ = pickle.loads(rec_path.read_bytes())
    _, _, ctrl, _ = _exported_step()
    mjm = training_model(ctrl.cfg)
    spec, model = RobotSpec.from_model(mjm), mjx.put_model(mjm)

    def rotations(x):
        st = robot_qpos_qvel(spec.idx, mjm.nq, mjm.nv, x)
        kin = kinematics(spec, ctrl.cfg.command, robot_data(model, st.qpos, st.qvel))
        return kin.ee_rot_world, kin.frame_rot @ rot.quat_to_mat(x["command/ee_quat"])

    cur, tgt = jax.jit(jax.vmap(rotations))({k: jnp.asarray(v) for k, v in ins.items()})
    m64 = np.asarray(tgt, np.float64) @ np.swapaxes(np.asarray(cur, np.float64), -1, -2)
    ref = Rotation.from_matrix(m64).as_rotvec()
    print(f"1. error angle median {np.median(np.linalg.norm(ref, axis=1)):.3f} rad")
    for name, fn in (("envs.math", rot.rotation_error), ("wbc.ik", wbc.ik.rotation_error)):
        d = np.abs(np.asarray(fn(cur, tgt)) - ref)
        print(f"   {name}.rotation_error vs float64: max {d.max():.2e}, median {np.median(d):.2e},"
              f" {(d > 1e-5).sum()} of {d.size} components > 1e-5")  # fmt: skip


def part2(rec_path: Path, which: str) -> None:
    import jax
    import jax.numpy as jnp

    import envs.math
    import wbc.ik
    import wbc.task.actions as actions

    if which == "new":
        envs.math.rotation_error = wbc.ik.rotation_error
    actions.dls_step = lambda jac, err, damping, max_step=None: err
    from mujoco import mjx

    from wbc.command import Command
    from wbc.export.step import robot_qpos_qvel
    from wbc.task.deploy import ControllerState, deploy_step
    from wbc.task.kinematics import RobotSpec, training_model

    ins, _ = pickle.loads(rec_path.read_bytes())
    step, params, ctrl, loaded = _exported_step()
    exported = np.asarray(step(params, ins)["carry/arm_ik"])
    mjm = training_model(ctrl.cfg)
    spec, model = RobotSpec.from_model(mjm), mjx.put_model(mjm)
    own = jax.jit(functools.partial(deploy_step, loaded.policy, spec, ctrl.cfg))
    rows = []
    for i in range(len(ins["state/joint_pos"])):
        x = {k: jnp.asarray(v[i]) for k, v in ins.items()}
        started = x["carry/started"][0] > 0.5
        arm = jnp.where(started, x["carry/arm_ik"], x["state/joint_pos"][12:])
        st = ControllerState(x["carry/history"], x["carry/last_action"], arm, started)
        cmd = Command(x["command/twist"], x["command/ee_pos"], x["command/ee_quat"],
                      x["command/gripper"][0])  # fmt: skip
        _, new = own(model, robot_qpos_qvel(spec.idx, mjm.nq, mjm.nv, x), cmd, st)
        rows.append(np.asarray(new.arm_ik))
    d = np.abs(np.stack(rows) - exported) / ctrl.cfg.ik_gain
    print(f"2. {which} rotation error: IK error vector, controller jit vs exported step, same "
          f"inputs: max {d.max():.2e} (step {int(d.max(1).argmax())}), steps differing "
          f"{(d.max(1) > 0).sum()}, steps > 1e-5 {(d.max(1) > 1e-5).sum()}")  # fmt: skip


def part3(rec_path: Path, steps: int) -> None:
    import envs.math
    import wbc.ik

    envs.math.rotation_error = wbc.ik.rotation_error
    from wbc.export import record

    ins, outs = pickle.loads(rec_path.read_bytes())
    step, params, ctrl, _ = _exported_step()

    def report(tag, got, want):
        for k in OUTPUTS:
            d = np.abs(np.asarray(got[k]) - want[k])
            print(f"   {tag} {k}: max {d.max():.2e}, {(d > 1e-5).sum()} of {d.size} > 1e-5")

    print("3. with wbc.ik.rotation_error: behaviour change (new step vs the recorded controller)")
    report("change", step(params, ins), outs)
    rec = record(ctrl, steps, seed=0)
    print(f"   parity on {len(rec)} new recorded steps (new step vs the new controller)")
    report("parity", step(params, rec.inputs), rec.outputs)


def part4(rec_path: Path) -> None:
    ins, _ = pickle.loads(rec_path.read_bytes())
    step, params, _, _ = _exported_step()
    base = np.asarray(step(params, ins)["carry/arm_ik"])
    rng = np.random.default_rng(0)
    worst = np.zeros_like(base)
    for _ in range(4):
        x = dict(ins)
        for k in ("state/base_quat", "state/base_gyro", "state/joint_pos"):
            away = np.where(rng.random(ins[k].shape) < 0.5, -np.inf, np.inf).astype(np.float32)
            x[k] = np.nextafter(ins[k], away)
        worst = np.maximum(worst, np.abs(np.asarray(step(params, x)["carry/arm_ik"]) - base))
    print(
        f"4. envs.math rotation error: arm_ik under 1-ulp input noise: max {worst.max():.2e}, "
        f"{(worst > 1e-5).sum()} of {worst.size} > 1e-5"
    )


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--part", default="")
    p.add_argument("--rec", default="")
    p.add_argument("--which", default="old")
    a = p.parse_args()
    if a.part == "2":
        return part2(Path(a.rec), a.which)
    if a.part == "3":
        return part3(Path(a.rec), a.steps)
    if a.part == "4":
        return part4(Path(a.rec))
    rec_path = Path(tempfile.mkdtemp()) / "rec.pkl"
    _recorded(a.steps, rec_path)
    part1(rec_path)
    me = [sys.executable, __file__, "--rec", str(rec_path), "--steps", str(a.steps)]
    for which in ("old", "new"):
        subprocess.run([*me, "--part", "2", "--which", which], check=True)
    subprocess.run([*me, "--part", "3"], check=True)
    subprocess.run([*me, "--part", "4"], check=True)


if __name__ == "__main__":
    main()
