"""Sharded PPO on 2 fake CPU devices (a subprocess, so XLA_FLAGS applies before JAX starts).

Envs (and the randomised models' batched leaves) are split over the "env" mesh axis, params
replicated; a checkpoint restores into the same shardings (the path `--resume` takes; the
bit-for-bit continuation itself is tested unsharded in test_train.py).
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

SCRIPT = textwrap.dedent(
    """
    import dataclasses, json, sys
    import chex, jax, numpy as np
    from jax.sharding import PartitionSpec as P
    from envs.toy import PointMass, damping_randomization
    from wbc.ppo.config import PPOConfig
    from wbc.checkpoint import Checkpointer
    from wbc.ppo.loop import train

    run_dir = sys.argv[1]
    env = PointMass()
    base = PPOConfig().smoke()
    cfg = dataclasses.replace(
        base, total_env_steps=base.batch_size * 3, checkpoint_interval=2, eval_interval=3,
        num_eval_envs=8,
    )
    kw = dict(run_dir=run_dir, progress=False, randomization_fn=damping_randomization(env))
    res = train(cfg, env, **kw)
    s = res.state
    obs, damping, mass = s.env_state.env.obs.actor, s.env_state.model.dof_damping, s.env_state.model.body_mass
    kernel = s.params["actor"]["mlp"]["out"]["kernel"]
    # Restore the checkpoint into the sharded abstract state (what --resume does).
    target = jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding), s
    )
    learner, env_state, meta = Checkpointer(run_dir).restore_state(
        3, target.replace(env_state=None), target.env_state
    )
    restored = learner.replace(env_state=env_state)
    chex.assert_trees_all_equal(jax.device_get(restored), jax.device_get(s))
    print(json.dumps({
        "devices": jax.device_count(),
        "obs_spec": list(obs.sharding.spec),
        "obs_shards": [list(x.data.shape) for x in obs.addressable_shards],
        "damping_spec": list(damping.sharding.spec),
        "mass_replicated": mass.sharding.is_fully_replicated,
        "params_replicated": kernel.sharding.is_fully_replicated,
        "restored_spec": list(restored.env_state.env.obs.actor.sharding.spec),
        "restored_params_replicated": restored.params["actor"]["mlp"]["out"]["kernel"].sharding.is_fully_replicated,
        "eval_return": res.history[-1]["eval/episode_return"],
        "finite": bool(all(np.isfinite(h["train/loss"]) for h in res.history)),
        "iterations": [h["iteration"] for h in res.history],
    }))
    """
)


def test_sharded_training_on_two_cpu_devices(tmp_path):
    env = dict(
        os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu"
    )
    root = Path(__file__).resolve().parents[3]
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path / "run")],
        env=env, cwd=root, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-4000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["devices"] == 2
    assert out["obs_spec"] == ["env"] and out["obs_shards"] == [[32, 4], [32, 4]]
    assert out["damping_spec"] == ["env"] and out["mass_replicated"]
    assert out["params_replicated"] and out["restored_params_replicated"]
    assert out["restored_spec"] == ["env"]
    assert out["finite"] and out["iterations"] == [1, 2, 3]
