"""wbc.policy and the deploy-time controller stay free of the trainer."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_controller_and_policy_import_neither_the_trainer_nor_optax():
    """A fresh interpreter that loads the shipped WBC into a controller and runs one step has
    imported neither `wbc.ppo.train` nor optax."""
    code = """
import sys
import mujoco
from envs import robot
from wbc.command import stand_still
from wbc.controller import WholeBodyPolicyController
from wbc.policy import load_wbc, make_policy

model = robot.load_model("full")
data = mujoco.MjData(model)
data.qpos[:] = robot.default_qpos(model)
mujoco.mj_forward(model, data)
ctl = WholeBodyPolicyController("checkpoints/wbc")
ctl.reset(model, data)
ctl(data, stand_still())
bad = sorted(m for m in sys.modules if m.split(".")[0] == "optax" or m == "wbc.ppo.train")
print("BAD", bad)
sys.exit(1 if bad else 0)
"""
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "BAD []" in out.stdout
