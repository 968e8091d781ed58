"""A skill checkpoint saved on other devices restores here (a CPU-trained skill on a GPU machine).

Orbax restores onto the saved sharding by default, and fails with "Topology mismatch detected"
when that device layout does not exist (it failed so for every shipped, CPU-trained skill on an
H200). The saving process here has one more (fake) host device than this one and puts every
array on its last device, which this process does not have.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np

from skills.act.checkpoint import load_checkpoint

REPO = Path(__file__).resolve().parents[3]

SAVE = textwrap.dedent(
    """
    import os, sys
    n = int(sys.argv[2])
    os.environ["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={n}"
    import jax, jax.numpy as jnp
    sys.path.insert(0, sys.argv[3])
    from skills.act.checkpoint import CheckpointWriter
    last = jax.devices()[n - 1]
    params = {"w": jax.device_put(jnp.arange(6.0).reshape(2, 3), last)}
    opt = {"mu": jax.device_put(jnp.ones(3), last)}
    meta = {"format": "wildlma-skill-act", "version": int(sys.argv[4])}
    w = CheckpointWriter(sys.argv[1], meta)
    w.save(7, params, opt)
    w.close()
    """
)


def test_checkpoint_from_another_topology_restores_on_this_device(tmp_path, monkeypatch):
    from skills.act import checkpoint as ckpt_lib

    n_here = len(jax.devices())
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    subprocess.run(
        [sys.executable, "-c", SAVE, str(tmp_path / "ckpt"), str(n_here + 1), str(REPO),
         str(ckpt_lib.VERSION)],
        check=True, env={**env, "JAX_PLATFORMS": "cpu"}, capture_output=True,
    )  # fmt: skip
    # Only the state item matters here: a stand-in for the configs the real meta carries.
    monkeypatch.setattr(ckpt_lib.ACTConfig, "from_json", classmethod(lambda cls, d: d))
    monkeypatch.setattr(ckpt_lib.ACTSpec, "from_json", classmethod(lambda cls, d: d))
    meta, _ = ckpt_lib.load_meta(tmp_path / "ckpt")
    meta.update(act={}, spec={}, encoder={}, backbone={}, norm_stats={})
    monkeypatch.setattr(ckpt_lib, "load_meta", lambda path, step=None: (meta, 7))
    back = load_checkpoint(tmp_path / "ckpt")
    np.testing.assert_array_equal(back.params["w"], np.arange(6.0).reshape(2, 3))
    assert back.params["w"].devices() == {jax.devices()[0]}
    assert back.step == 7
