"""Throughput of the WBC trainer and env against the anchor: Brax PPO on MuJoCo Playground Go1.

    python experiments/bench_wbc.py --json --env-counts 1024 4096 8192   # the device machine
    python experiments/bench_wbc.py --json --tiny                        # CPU check (minutes)
    python experiments/bench_wbc.py --json --tiny --suites go1_ours --env-counts 8

Measures, compile excluded, at each env count on the same card in the same run:

* `env`: raw env steps/s of a jitted `lax.scan` of random actions through the batched,
  auto-resetting env: our whole-body env (`our_env_factory`), Playground's
  `Go1JoystickFlatTerrain` through our wrapper (`PlaygroundEnv` adapter) and through
  Playground's own brax wrappers (the anchor's env path);
* `ppo`: training env-steps/s of our trainer (`wbc.ppo.train.make_train_step`, timed over
  steady iterations after compile) on our env and on the Playground Go1 env, and of Brax's
  `ppo.train` on Go1 with Playground's documented Go1 PPO defaults
  (`locomotion_params.brax_ppo_config`), evaluations off.

The anchor and its caveats (MJX `impl="jax"`, placeholder visual meshes without menagerie, a
`jax.device_put_replicated` stand-in for Brax) are in `experiments/anchors/playground_go1.py`;
the caveats are printed into the JSON. Prints one JSON line per measurement and a summary;
writes `$OUT/bench_wbc.json` if $OUT is set. On the device machine it runs from
`experiments/gpu_benchmarks.sh wbc` (wheels under /tmp/site).
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Literal

if not __package__:  # `python experiments/bench_wbc.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from envs.wrappers import RandomizationFn, wrap_for_training
from experiments.anchors.playground_go1 import (
    PlaygroundEnv,
    ensure_go1_meshes,
    go1_ppo_config,
    load_go1,
    measure_brax_ppo,
    playground_training_env,
)
from experiments.cli import parse
from wbc.networks import NetworkConfig, make_networks
from wbc.ppo.config import PPOConfig
from wbc.ppo.sharding import make_mesh, train_state_shardings
from wbc.ppo.state import init_train_state, make_optimizer
from wbc.ppo.train import make_train_step

Suite = Literal["env", "env_wbc", "env_go1", "ours", "go1_ours", "anchor"]
SUITES = ("env_wbc", "env_go1", "ours", "go1_ours", "anchor")


@dataclasses.dataclass(frozen=True)
class BenchWBCConfig:
    """One throughput benchmark.

    Attributes:
      json: print JSON lines.
      tiny: tiny sizes for a CPU check (also the defaults of the unset counts below).
      env_counts: env counts to time (None: 16 tiny, else 1024 4096 8192).
      suites: what to time: env_wbc, env_go1 (raw env steps/s; env = both), ours (our trainer
        on our env), go1_ours (our trainer on Playground Go1), anchor (Brax PPO on Go1).
      env_steps: scan length of the raw env bench (None: 10 tiny, else 200).
      ppo_iters: timed iterations of our trainer (None: 2 tiny, else 5).
      anchor_intervals: Brax progress intervals (None: 3 tiny, else 4).
    """

    json: bool = False
    tiny: bool = False
    env_counts: tuple[int, ...] | None = None
    suites: tuple[Suite, ...] = ("env", "ours", "go1_ours", "anchor")
    env_steps: int | None = None
    ppo_iters: int | None = None
    anchor_intervals: int | None = None

    def __post_init__(self):
        if self.env_counts is not None and (not self.env_counts or min(self.env_counts) <= 0):
            raise ValueError(f"--env-counts must be positive, got {self.env_counts}")

    @property
    def counts(self) -> tuple[int, ...]:
        return self.env_counts or ((16,) if self.tiny else (1024, 4096, 8192))

    @property
    def suite_set(self) -> set[str]:
        """The suites, with "env" expanded to both raw env benches."""
        s = set(self.suites)
        return (s - {"env"}) | {"env_wbc", "env_go1"} if "env" in s else s


def our_env_factory(tiny: bool) -> tuple[Any, RandomizationFn | None]:
    """The env our trainer is benchmarked on (the whole-body env) and its randomization."""
    from wbc.task.config import TaskConfig
    from wbc.task.env import make_env, make_randomization_fn

    cfg = TaskConfig().smoke() if tiny else TaskConfig()
    env = make_env(cfg)
    return env, make_randomization_fn(env)


def our_ppo_config(num_envs: int, tiny: bool) -> PPOConfig:
    """The train_wbc "full" preset's PPO settings, at `num_envs` envs."""
    from experiments.train_wbc import full

    cfg = dataclasses.replace(full().ppo, num_envs=num_envs)
    return tiny_ppo(cfg) if tiny else cfg


def tiny_ppo(cfg: PPOConfig) -> PPOConfig:
    """`cfg` at the tiny sizes of a CPU check (short unroll, one SGD pass, small networks)."""
    return dataclasses.replace(
        cfg, unroll_length=4, num_minibatches=2, num_updates_per_batch=1,
        network=NetworkConfig().smoke(),
    )  # fmt: skip


def _block(x):
    return jax.tree.map(lambda a: a.block_until_ready(), x)


def measure_env(
    step_fn, reset_fn, num_envs: int, action_size: int, steps: int, repeats: int = 3
) -> dict:
    """Raw env steps/s of a jitted scan of uniform random actions in [-1, 1] (best of
    `repeats` timed scans after a warm-up; the median is reported too)."""

    def run(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (num_envs, action_size), minval=-1.0, maxval=1.0)
            return step_fn(s, a), None

        state, _ = jax.lax.scan(body, state, jax.random.split(key, steps))
        return state

    key = jax.random.PRNGKey(0)
    state = _block(jax.jit(reset_fn)(key))
    t0 = time.perf_counter()
    compiled = jax.jit(run, donate_argnums=0).lower(state, key).compile()
    compile_s = time.perf_counter() - t0
    state = _block(compiled(state, jax.random.PRNGKey(1)))  # warm-up
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        state = _block(compiled(state, jax.random.PRNGKey(2 + i)))
        times.append(time.perf_counter() - t0)
    return {
        "steps_per_s": steps * num_envs / min(times),
        "steps_per_s_median": steps * num_envs / float(np.median(times)),
        "compile_s": compile_s,
        "timed_steps": steps,
        "repeats": repeats,
    }


def measure_our_ppo(
    env: Any,
    cfg: PPOConfig,
    randomization_fn: RandomizationFn | None,
    iters: int,
    warmup: int,
    mesh: Mesh | None = None,
) -> dict:
    """Training env-steps/s of our jitted train step (rollout + SGD), compile excluded, with
    the envs sharded over `mesh` (default: every device)."""
    mesh = make_mesh() if mesh is None else mesh
    tenv = wrap_for_training(
        env, num_envs=cfg.num_envs, randomization_fn=randomization_fn, reset_mode=cfg.reset_mode
    )
    nets = make_networks(cfg.network, env.observation_spec, env.action_size)
    opt = make_optimizer(cfg)
    init_fn = functools.partial(init_train_state, cfg, tenv, nets, opt)
    key = jax.random.PRNGKey(cfg.seed)
    shardings = train_state_shardings(jax.eval_shape(init_fn, key), tenv, mesh)
    state = _block(jax.jit(init_fn, out_shardings=shardings)(key))
    step = jax.jit(
        make_train_step(cfg, tenv, nets, opt, mesh=mesh),
        in_shardings=(shardings,),
        out_shardings=(shardings, NamedSharding(mesh, P())),
        donate_argnums=0,
    )
    t0 = time.perf_counter()
    compiled = step.lower(state).compile()
    compile_s = time.perf_counter() - t0
    for _ in range(warmup):
        state, metrics = compiled(state)
        _block(metrics)
    t0 = time.perf_counter()
    for _ in range(iters):
        state, metrics = compiled(state)
        metrics = jax.device_get(metrics)  # the sync train() does every iteration
    dt = time.perf_counter() - t0
    return {
        "steps_per_s": iters * cfg.batch_size / dt,
        "compile_s": compile_s,
        "iteration_s": dt / iters,
        "timed_iterations": iters,
        "batch_env_steps": cfg.batch_size,
        "reward_mean_last": float(metrics["train/reward_mean"]),
        "devices": mesh.size,
    }


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def summarize(rows: list[dict], counts: tuple[int, ...]) -> dict:
    """Per env count: the three trainers' steps/s and ours over the anchor."""

    def sps(trainer, env, n):
        for row in rows:
            if row.get("bench") == "ppo" and (row["trainer"], row["env"], row["num_envs"]) == (
                trainer, env, n,
            ):  # fmt: skip
                return row["steps_per_s"]
        return None

    summary = {"bench": "summary", "rows": []}
    for n in counts:
        ours, ours_go1, anchor = sps("ours", "wbc", n), sps("ours", "go1", n), sps("brax", "go1", n)
        summary["rows"].append({
            "num_envs": n,
            "ours_wbc_ppo_steps_per_s": ours,
            "ours_go1_ppo_steps_per_s": ours_go1,
            "anchor_brax_go1_ppo_steps_per_s": anchor,
            "ours_wbc_over_anchor": ours / anchor if ours and anchor else None,
            "ours_go1_over_anchor": ours_go1 / anchor if ours_go1 and anchor else None,
        })  # fmt: skip
    return summary


def main(argv: list[str] | None = None) -> list[dict]:
    cfg = parse(BenchWBCConfig, argv, description=__doc__)
    tiny, counts, suites = cfg.tiny, cfg.counts, cfg.suite_set
    env_steps = cfg.env_steps or (10 if tiny else 200)
    ppo_iters = cfg.ppo_iters or (2 if tiny else 5)
    warmup = 1 if tiny else 2
    intervals = cfg.anchor_intervals or (3 if tiny else 4)
    rows: list[dict] = []

    def emit(bench: str, **row) -> None:
        row = {"bench": bench, **row}
        rows.append(row)
        print(json.dumps(row) if cfg.json else row, flush=True)

    meta = {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "git_commit": _git_commit(),
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "device": jax.devices()[0].device_kind,
        "device_count": jax.device_count(),
        "tiny": tiny,
        "env_counts": counts,
        "notes": [
            'Playground Go1 with MJX impl="jax"',
            "Go1 visual meshes replaced by placeholder STLs if menagerie is absent (physics unchanged)",
            "brax jax.device_put_replicated shimmed (broadcast + jax.device_put) on jax without it",
            "all numbers exclude compilation",
        ],
    }
    ours_env = go1 = None
    if suites & {"env_wbc", "ours"}:
        ours_env, ours_dr = our_env_factory(tiny)
    if suites & {"env_go1", "go1_ours", "anchor"}:
        go1_env, go1_dr, go1_params = load_go1(tiny)
        meta["go1_placeholder_meshes"] = ensure_go1_meshes()
        go1 = PlaygroundEnv(go1_env, episode_length=50 if tiny else int(go1_params.episode_length))

        def go1_rand(key, n):
            return go1_dr(go1_env.mjx_model, jax.random.split(key, n))

    emit("meta", **meta)

    # Training suites first, the anchor right after ours: a call cut short by its time limit
    # still has the headline ratio in its log.
    for n in counts:
        if "ours" in suites:
            r = measure_our_ppo(ours_env, our_ppo_config(n, tiny), ours_dr, ppo_iters, warmup)
            emit("ppo", trainer="ours", env="wbc", num_envs=n, **r)
        if "anchor" in suites:
            emit(
                "ppo", trainer="brax", env="go1", num_envs=n, **measure_brax_ppo(n, tiny, intervals)
            )
        if "go1_ours" in suites:
            cfg_go1 = go1_ppo_config(go1_params, n)
            cfg_go1 = tiny_ppo(cfg_go1) if tiny else cfg_go1
            r = measure_our_ppo(go1, cfg_go1, go1_rand, ppo_iters, warmup)
            emit("ppo", trainer="ours", env="go1", num_envs=n, **r)
        if "env_wbc" in suites:
            mode = our_ppo_config(n, tiny).reset_mode
            tenv = wrap_for_training(
                ours_env, num_envs=n, randomization_fn=ours_dr, reset_mode=mode
            )
            r = measure_env(tenv.step, tenv.reset, n, ours_env.action_size, env_steps)
            emit("env", env="wbc", wrapper=f"ours-{mode}", num_envs=n, **r)
        if "env_go1" in suites:
            for mode in ("cached", "fresh"):
                tenv = wrap_for_training(
                    go1, num_envs=n, randomization_fn=go1_rand, reset_mode=mode
                )
                r = measure_env(tenv.step, tenv.reset, n, go1.action_size, env_steps)
                emit("env", env="go1", wrapper=f"ours-{mode}", num_envs=n, **r)
            step, reset = playground_training_env(go1_env, go1_dr, n, go1.episode_length)
            r = measure_env(step, reset, n, go1.action_size, env_steps)
            emit("env", env="go1", wrapper="playground", num_envs=n, **r)

    summary = summarize(rows, counts)
    emit(summary.pop("bench"), **summary)
    out = os.environ.get("OUT")
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "bench_wbc.json").write_text(json.dumps(rows, indent=2) + "\n")
    return rows


if __name__ == "__main__":
    main()
