"""experiments/scaling.py: the device counts it runs, the efficiencies it reports, and one real
sharded run on 2 fake CPU devices (a subprocess, so XLA_FLAGS applies before JAX starts)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from experiments.scaling import ScalingConfig, efficiencies

ROOT = Path(__file__).resolve().parents[2]


def test_device_counts_double_up_to_every_device():
    cfg = ScalingConfig()
    assert cfg.device_counts(1) == (1,)
    assert cfg.device_counts(8) == (1, 2, 4, 8)
    assert cfg.device_counts(6) == (1, 2, 4, 6)
    assert ScalingConfig(devices=(2, 4)).device_counts(4) == (2, 4)
    with pytest.raises(ValueError, match=r"--devices \[8\]: this machine has 4"):
        ScalingConfig(devices=(1, 8)).device_counts(4)
    with pytest.raises(ValueError, match="--envs-per-device 0"):
        ScalingConfig(envs_per_device=0)


def test_efficiencies():
    rows = [
        {"mode": "weak", "devices": 1, "steps_per_s": 100.0},
        {"mode": "weak", "devices": 2, "steps_per_s": 180.0},
        {"mode": "strong", "devices": 1, "steps_per_s": 100.0},
        {"mode": "strong", "devices": 4, "steps_per_s": 200.0},
    ]
    assert efficiencies(rows) == {"weak": {"1": 1.0, "2": 0.9}, "strong": {"1": 1.0, "4": 0.5}}
    assert efficiencies(rows[1:2]) == {}  # no one-device run to compare with


def test_sharded_run_on_two_cpu_devices(tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")  # fmt: skip
    out = tmp_path / "scaling.json"
    proc = subprocess.run(
        [sys.executable, "experiments/scaling.py", "--tiny", "--env", "toy", "--devices", "2",
         "--envs-per-device", "8", "--strong-envs", "0", "--iters", "1", "--out", str(out)],
        env=env, cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-4000:]
    result = json.loads(out.read_text())
    assert result["devices_available"] == 2 and result["env"] == "toy"
    (row,) = result["rows"]
    assert row["mode"] == "weak" and row["devices"] == 2 and row["num_envs"] == 16
    assert row["steps_per_s"] > 0 and row["batch_env_steps"] > 0
