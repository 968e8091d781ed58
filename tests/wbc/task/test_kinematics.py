"""wbc.task.kinematics: the kinematic trunk-thigh check against C MuJoCo's self-contacts."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs import robot
from wbc.task.config import TaskConfig
from wbc.task.kinematics import RobotSpec, kinematics, training_model


def test_thigh_clearance_check_agrees_with_mujoco_self_contacts():
    """The kinematic trunk-thigh check (training model: no self-contacts) flags the poses where
    C MuJoCo's full model has trunk-thigh contacts, and only those legs."""
    cfg = TaskConfig()
    mj_model = training_model(cfg)
    model = mjx.put_model(mj_model)
    spec = RobotSpec.from_model(mj_model)
    full = robot.load_model("full")
    full_data = mujoco.MjData(full)
    idx = spec.idx
    fk = jax.jit(mjx.kinematics)
    for hip in (0.0, 0.4, 0.5, 0.6):
        q = np.array(robot.DEFAULT_LEG_POS)
        q[0], q[3] = -hip, hip  # FR and FL abducted, rear legs at the default
        qpos = robot.default_qpos(mj_model)
        qpos[idx.leg_qpos] = q
        qpos[idx.root_qpos + 2] = 1.0  # in the air: only self-contacts
        full_data.qpos[:] = qpos
        mujoco.mj_forward(full, full_data)
        touching = set()
        for c in full_data.contact[: full_data.ncon]:
            names = {full.geom(c.geom1).name, full.geom(c.geom2).name}
            if "trunk_collision" in names:
                touching |= {leg for leg in robot.LEGS if f"{leg}_thigh_collision" in names}
        d = fk(model, mjx.make_data(model).replace(qpos=jnp.asarray(qpos)))
        flagged = {
            leg
            for leg, pen in zip(
                robot.LEGS,
                np.asarray(kinematics(spec, cfg.command, d).thigh_penetration),
                strict=True,
            )
            if pen > 0
        }
        assert flagged == touching, (hip, flagged, touching)
        assert touching == (set() if hip < 0.45 else {"FR", "FL"})
