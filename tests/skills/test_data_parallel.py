"""Data-parallel skill training (`TrainConfig.devices`) on 2 fake CPU devices (a subprocess, so
XLA_FLAGS applies before JAX starts): the same run on one device and split over two gives the
same losses and weights (up to the reduction order), with the state replicated."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from skills.act.placement import Placement

SCRIPT = textwrap.dedent(
    """
    import dataclasses, json, sys
    from pathlib import Path
    import jax, numpy as np
    from experiments import train_skill
    from skills.act.policy import load_policy

    root = Path(sys.argv[1])
    out = {"devices": jax.device_count()}
    for n in (1, 2):
        cfg = train_skill.get_config("smoke")
        cfg = dataclasses.replace(
            cfg, data=root / "data", runs_dir=root / f"runs{n}", cache_dir=root / "cache",
            quiet=True, name=f"dp{n}",
            train=dataclasses.replace(cfg.train, steps=6, log_every=3, val_every=6,
                                      ckpt_every=6, batch_size=8, devices=n),
        )
        s = train_skill.main(cfg)
        leaves = jax.tree.leaves(load_policy(s["run_dir"]).params)
        out[n] = {"loss": [r["train/loss"] for r in s.get("rows", [])] or [s["last"]["train/loss"]],
                  "val": s["last"]["val/l1"], "sum": float(sum(np.abs(np.asarray(x)).sum() for x in leaves))}
    print(json.dumps(out))
    """
)


def test_two_devices_train_like_one(tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")  # fmt: skip
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], env=env, cwd=root,
                          capture_output=True, text=True, timeout=900)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-4000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["devices"] == 2
    one, two = out["1"], out["2"]
    assert one["loss"] == pytest.approx(two["loss"], rel=1e-4)
    assert one["val"] == pytest.approx(two["val"], rel=1e-4)
    assert one["sum"] == pytest.approx(two["sum"], rel=1e-5)


def test_placement_checks_devices_and_batch():
    with pytest.raises(ValueError, match=r"TrainConfig.devices = 64: \d+ device\(s\) visible"):
        Placement.make(64, 8)
    one = Placement.make(1, 7)
    assert one.devices == 1 and one.batch == one.replicated
