"""End-to-end PPO on the point-mass task: learning, single trace, checkpoints, resume, NaN guard.

One smoke run (module fixture) serves the learning, trace-count, logging and checkpoint checks;
resume and the NaN guard each compile one more train step.
"""

import dataclasses
import json
import shutil
import time

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import wbc.ppo.loop as ppo_loop
from envs.toy import PointMass
from wbc.checkpoint import load_policy, read_config
from wbc.policy import make_policy
from wbc.ppo.config import PPOConfig
from wbc.ppo.loop import NonFiniteError, train

ITERS = 30


def smoke_cfg(**changes) -> PPOConfig:
    base = PPOConfig().smoke()
    cfg = dataclasses.replace(
        base,
        total_env_steps=base.batch_size * ITERS,
        checkpoint_interval=10,
        max_checkpoints=5,
        eval_interval=ITERS,
        seed=0,
    )
    return dataclasses.replace(cfg, **changes)


@pytest.fixture(scope="module")
def env():
    return PointMass()


@pytest.fixture(scope="module")
def smoke_run(env, tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("ppo") / "run"
    traced = []
    make_train_step = ppo_loop.make_train_step

    def make_counted(*args, **kwargs):
        step = make_train_step(*args, **kwargs)
        counted = chex.assert_max_traces(step, n=1)
        traced.append(counted)
        return counted

    seen = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ppo_loop, "make_train_step", make_counted)
        result = train(
            smoke_cfg(),
            env,
            run_dir=run_dir,
            progress=False,
            run_config={"task": "point_mass"},
            callbacks=[lambda it, steps, m: seen.append((it, steps))],
        )
    final = jax.device_get(result.state)
    return result, final, traced, seen


def test_smoke_training_improves_return(smoke_run):
    result, _, traced, seen = smoke_run
    assert len(traced) == 1, "train must build exactly one train step"
    hist = result.history
    assert [h["iteration"] for h in hist] == list(range(1, ITERS + 1))
    assert seen == [(h["iteration"], h["env_steps"]) for h in hist]
    early = np.mean([h["train/reward_mean"] for h in hist[:3]])
    late = np.mean([h["train/reward_mean"] for h in hist[-3:]])
    # A resting mass earns ~0.05 per step; reaching the target earns up to 1.
    assert late > 2.5 * early and late > 0.25, (early, late)
    # Deterministic evaluation over 100-step episodes (a zero policy scores ~5).
    assert hist[-1]["eval/episode_return"] > 25.0, hist[-1]["eval/episode_return"]
    for h in hist:
        assert np.isfinite(h["train/loss"]) and h["train/env_steps_per_s"] > 0


def test_run_directory_contents(smoke_run):
    result, _, _, _ = smoke_run
    run_dir = result.run_dir
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == ITERS
    keys = set().union(*rows)
    assert {"train/loss", "train/approx_kl", "reward/reach", "eval/episode_return"} <= keys
    assert all(
        k.split("/")[0] in {"train", "reward", "eval", "toy"}
        for k in keys - {"iteration", "env_steps", "time"}
    )
    assert any(p.name.startswith("events.out.tfevents") for p in (run_dir / "tb").iterdir())
    cfg = read_config(run_dir)
    assert PPOConfig.from_dict(cfg["ppo"]) == smoke_cfg() and cfg["run"] == {"task": "point_mass"}
    steps = sorted(int(p.name) for p in (run_dir / "checkpoints").iterdir() if p.name.isdigit())
    assert steps == [10, 20, 30]


def test_load_policy_matches_final_params(smoke_run, env):
    result, final, _, _ = smoke_run
    pc = load_policy(result.run_dir)
    assert pc.step == ITERS and pc.meta["env_steps"] == ITERS * smoke_cfg().batch_size
    chex.assert_trees_all_equal(pc.params, final.params)
    np.testing.assert_array_equal(pc.normalizer.actor.mean, final.normalizer.actor.mean)
    obs = jnp.asarray(
        np.random.default_rng(0).normal(size=(5, env.observation_spec.actor)), jnp.float32
    )
    ours = jax.jit(make_policy(pc.params, pc.normalizer, result.nets))(obs)
    mean, _ = jax.jit(result.nets.policy)(final.params, final.normalizer.normalize_actor(obs))
    np.testing.assert_allclose(ours, mean, rtol=1e-6, atol=1e-6)
    sampled = make_policy(pc.params, pc.normalizer, result.nets, deterministic=False)
    assert jax.jit(sampled)(obs, jax.random.PRNGKey(0)).shape == (5, env.action_size)
    with pytest.raises(ValueError, match="PRNG key"):
        sampled(obs)


def test_resume_continues_bit_for_bit(smoke_run, env, tmp_path):
    result, final, _, _ = smoke_run
    run_dir = tmp_path / "resumed"
    shutil.copytree(result.run_dir, run_dir)
    shutil.rmtree(run_dir / "checkpoints" / str(ITERS))  # "killed" after the checkpoint at 20
    with pytest.raises(FileExistsError, match="resume=True"):
        train(smoke_cfg(), env, run_dir=run_dir, progress=False, run_config={"task": "point_mass"})
    with pytest.raises(ValueError, match="entropy_coef"):
        train(smoke_cfg(entropy_coef=0.5), env, run_dir=run_dir, progress=False, resume=True,
              run_config={"task": "point_mass"})  # fmt: skip
    resumed = train(
        smoke_cfg(), env, run_dir=run_dir, progress=False, resume=True,
        run_config={"task": "point_mass"},
    )  # fmt: skip
    assert [h["iteration"] for h in resumed.history] == list(range(21, ITERS + 1))
    chex.assert_trees_all_equal(jax.device_get(resumed.state), final)
    assert resumed.history[-1]["eval/episode_return"] == result.history[-1]["eval/episode_return"]


def test_resume_without_env_state_and_deadline(smoke_run, env, tmp_path, capsys):
    """A run moved between machines without its (large) `env` items still resumes; a deadline
    that has passed stops it after one iteration, which is evaluated and checkpointed."""
    result, final, _, _ = smoke_run
    run_dir = tmp_path / "moved"
    shutil.copytree(result.run_dir, run_dir)
    shutil.rmtree(run_dir / "checkpoints" / str(ITERS))
    for step_dir in (run_dir / "checkpoints").iterdir():
        if step_dir.name.isdigit():
            shutil.rmtree(step_dir / "env")
    resumed = train(
        smoke_cfg(), env, run_dir=run_dir, progress=False, resume=True,
        run_config={"task": "point_mass"}, deadline=time.time(),
    )  # fmt: skip
    assert "no env state" in capsys.readouterr().out
    assert [h["iteration"] for h in resumed.history] == [21]
    assert load_policy(run_dir).step == 21  # off the every-10 schedule: saved because it stopped
    # The learner (params, optimiser, normaliser) came back: one iteration after iteration 20 it
    # clears the learning test's bar of 25 (a zero policy, like a fresh learner, scores ~5).
    first = jax.tree.leaves(jax.device_get(resumed.state.params))[0]
    assert not np.array_equal(first, jax.tree.leaves(final.params)[0])
    assert resumed.history[-1]["eval/episode_return"] > 25.0


def test_init_from_starts_a_new_run_from_a_trained_policy(smoke_run, env, tmp_path):
    """`init_from` copies params and normaliser into a fresh run (new optimiser, iteration 0),
    records where they came from, and rejects a checkpoint whose networks do not fit."""
    result, final, _, _ = smoke_run
    one = smoke_cfg(total_env_steps=smoke_cfg().batch_size, eval_interval=1, seed=1)
    run_dir = tmp_path / "warm"
    warm = train(
        one, env, run_dir=run_dir, progress=False, run_config={"task": "point_mass"},
        init_from=result.run_dir,
    )  # fmt: skip
    assert [h["iteration"] for h in warm.history] == [1]
    assert read_config(run_dir)["init_from"] == str(result.run_dir)
    # The normaliser carried on from the trained one's statistics.
    count = float(jax.device_get(warm.state.normalizer.actor.count))
    assert count > float(final.normalizer.actor.count)
    # One iteration after a trained policy clears the learning test's bar (a fresh one scores ~5).
    assert warm.history[-1]["eval/episode_return"] > 25.0
    # A cold start with the same settings does not.
    cold = train(
        one, env, run_dir=tmp_path / "cold", progress=False, run_config={"task": "point_mass"}
    )
    assert cold.history[-1]["eval/episode_return"] < 25.0

    wider = dataclasses.replace(one.network, actor_hidden=(8,))
    with pytest.raises(ValueError, match=r"init_from: .*\['actor'\]"):
        train(
            dataclasses.replace(one, network=wider), env, run_dir=tmp_path / "bad",
            progress=False, init_from=result.run_dir,
        )  # fmt: skip
    assert not (tmp_path / "bad" / "config.json").exists()  # nothing written for a bad init
    with pytest.raises(FileNotFoundError):
        train(one, env, run_dir=tmp_path / "missing", progress=False, init_from=tmp_path / "nope")


class PoisonedPointMass(PointMass):
    """Reward turns NaN from the 40th step of every episode."""

    def step_with_model(self, model, state, action):
        nxt = super().step_with_model(model, state, action)
        return nxt.replace(reward=jnp.where(nxt.info.step >= 40, jnp.nan, nxt.reward))


def test_nan_guard_stops_and_keeps_last_good_checkpoint(tmp_path):
    cfg = smoke_cfg(
        total_env_steps=smoke_cfg().batch_size * 6, checkpoint_interval=1, eval_interval=0
    )
    run_dir = tmp_path / "nan"
    # unroll 16: iteration 3 covers episode steps 33..48, the first NaN rewards.
    with pytest.raises(NonFiniteError, match=r"NaN/inf at iteration 3 .*iteration 2"):
        train(cfg, PoisonedPointMass(), run_dir=run_dir, progress=False)
    pc = load_policy(run_dir)
    assert pc.step == 2
    assert all(np.isfinite(x).all() for x in jax.tree.leaves(pc.params))
