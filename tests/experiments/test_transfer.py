"""`experiments/transfer.py`: the closed-loop transfer check on a tiny policy and a tiny grid.

The tiny policy is a real run folder (config.json + an orbax checkpoint of a smoke-sized actor
at its initialisation, which acts with small actions: the legs stand near the default pose, the
arm tracks by its IK prior). Run in C MuJoCo at the training env's own settings, each episode is
the twin of its MJX episode (same reset draw, command and push), so the two must agree episode by
episode: that is what pins the pairing and the shared scoring.
"""

import dataclasses
import json

import jax
import numpy as np
import pytest

from experiments.transfer import main
from wbc.checkpoint import Checkpointer, write_config
from wbc.networks import make_networks
from wbc.normalizer import ObsNormalizer
from wbc.ppo.config import PPOConfig
from wbc.task.config import TaskConfig, action_size
from wbc.task.observation import observation_spec

# One ground-level and one mid-height target, one walk twist, each with and without a push.
GRID = ["--ee-heights", "0.2,0.6", "--ee-distances", "0.55", "--ee-yaws", "0", "--vx", "0.5",
        "--yaw-rate", "0", "--episode-seconds", "1.0", "--measure-seconds", "0.4",
        "--push-at-seconds", "0.3"]  # fmt: skip


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("tiny_wbc")
    task, ppo = TaskConfig(), PPOConfig().smoke()
    spec = observation_spec(task)
    nets = make_networks(ppo.network, spec, action_size(task.mode))
    params = nets.init(jax.random.PRNGKey(0))
    norm = ObsNormalizer.create(spec.actor, spec.critic)
    write_config(run, {"ppo": ppo.to_dict(), "run": {"task": dataclasses.asdict(task)}})
    ckpt = Checkpointer(run)
    ckpt.save(0, {"params": params}, env={"step": np.zeros(1)}, params=params, normalizer=norm,
              meta={})  # fmt: skip
    ckpt.close()
    return run


def _run(run, out, *extra):
    code = main([str(run), "--out", str(out), *GRID, *extra])
    return code, json.loads((out / "transfer.json").read_text()), (out / "transfer.md").read_text()


@pytest.fixture(scope="module")
def paired(tiny_run, tmp_path_factory):
    """The check in C MuJoCo at the training env's settings, MJX rolled here."""
    return _run(
        tiny_run, tmp_path_factory.mktemp("paired"), "--physics.timestep", "0.005",
        "--physics.collisions", "feet", "--physics.solver", "training", "--hold-distances",
        "0.45", "--hold-yaws", "0",
    )  # fmt: skip


def test_training_settings_in_c_mujoco_reproduce_the_mjx_episodes(paired):
    code, res, table = paired
    assert res["mjx_source"].startswith("run here")
    mjx, ref = res["mjx"], res["mujoco"]
    assert mjx["episodes"] == ref["episodes"] == 6
    # Episode by episode: the same reset, command and push, the same physics settings.
    np.testing.assert_allclose(ref["reach_err_cm"], mjx["reach_err_cm"], atol=0.5)
    np.testing.assert_allclose(ref["reached_z"], mjx["reached_z"], atol=0.01)
    assert abs(ref["vx_err"]["median"] - mjx["vx_err"]["median"]) < 0.03
    assert ref["fall_rate"] == mjx["fall_rate"]
    assert ref["fall_rate_pushed"] == mjx["fall_rate_pushed"]
    # The verdict is the rule applied to the numbers it reports.
    checks = res["grid"]["checks"]
    for name in ("ee_pos_err_cm", "vx_err", "yaw_rate_err"):
        c = checks[name]
        assert c["ratio"] == pytest.approx(c["mujoco"] / c["mjx"])
        assert c["pass"] == (c["ratio"] <= 1.25)
    holds = res["holds"]
    assert set(holds) == {"standing", "grasp"}
    assert holds["standing"]["baseline"]["targets"] == 1
    assert holds["grasp"]["mujoco"]["targets"] == 3
    # Each set ran twice (the baseline in hold_targets.py's physics); its gate is the rule.
    for h in holds.values():
        assert h["baseline"]["targets"] == h["mujoco"]["targets"]
        ee = h["mujoco"]["ee_err_cm"]["median"] / h["baseline"]["ee_err_cm"]["median"]
        assert h["ratios"]["ee_err_cm"] == pytest.approx(ee)
        assert h["pass"] == (ee <= 1.25 and h["mujoco"]["falls"] == 0)
    grid_pass = all(c["pass"] for c in checks.values())
    assert res["pass"] == (grid_pass and all(h["pass"] for h in holds.values()))
    assert code == (0 if res["pass"] else 1)
    assert ("PASS" if res["pass"] else "FAIL") in table and "EE position error" in table


def test_accurate_physics_against_a_recorded_eval(paired, tiny_run, tmp_path):
    """`--mjx recorded` reads RUN/eval/eval.json (here: the MJX numbers the paired run rolled)
    and takes its grid; the default physics is the accurate reference."""
    _, first, _ = paired
    rec = {"config": first["grid_config"], "modes": [first["mjx"]], "run_dir": str(tiny_run),
           "step": 0, "meta": {"jax_backend": "cpu", "device": "cpu"}}  # fmt: skip
    (tiny_run / "eval").mkdir(exist_ok=True)
    (tiny_run / "eval" / "eval.json").write_text(json.dumps(rec))
    code = main([str(tiny_run), "--mjx", "recorded", "--no-holds", "--out", str(tmp_path)])
    res = json.loads((tmp_path / "transfer.json").read_text())
    assert res["mjx_source"].startswith("recorded") and res["mjx"] == first["mjx"]
    assert res["physics"] == {"timestep": 0.002, "collisions": "full", "solver": "mujoco"}
    assert res["grid_config"] == first["grid_config"] and "holds" not in res
    assert res["mujoco"]["episodes"] == 6 and code == (0 if res["pass"] else 1)
    assert np.isfinite(res["mujoco"]["ee_pos_err_cm"]["median"])


def test_bad_input_is_named(tiny_run, tmp_path, capsys):
    assert main([str(tmp_path / "missing")]) == 2
    assert "not a train_wbc run folder" in capsys.readouterr().err
    assert main([str(tiny_run), "--tolerance", "0.9"]) == 2
    assert "--tolerance" in capsys.readouterr().err
    assert main([str(tiny_run), "--physics.timestep", "0.003", "--out", str(tmp_path)]) == 2
    assert "whole number of physics steps" in capsys.readouterr().err
