"""Raw whole-body env throughput: control steps/s (and physics steps/s) for N vmapped envs.

    python experiments/bench_env.py --num-envs 1024 --steps 100        # one JSON line per N
    python experiments/bench_env.py --num-envs 1024 4096 8192           # GPU sweep (or 1024,4096,8192)
    python experiments/bench_env.py --num-envs 8192 --ls-iterations 8,2  # solver settings sweep
    python experiments/bench_env.py --num-envs 8192 --sim-dt 0.005,0.01  # 4 vs 2 substeps

Compile time is excluded (one warm-up call of the same jitted scan). Random actions, domain
randomisation on (one model per env), auto-reset not included (raw env speed). `--physics-only`
times the same scan with only the physics substeps (`WholeBodyEnv.physics`, no observation,
reward or command code): the difference is what the task code costs.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import platform
import sys
import time
from pathlib import Path

if not __package__:  # `python experiments/bench_env.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax
import jax.numpy as jnp

from experiments.cli import parse
from wbc.task.config import Mode, TaskConfig
from wbc.task.env import WholeBodyEnv, make_randomization_fn


@dataclasses.dataclass(frozen=True)
class Args:
    """Command line of bench_env; every list flag sweeps (the product of all of them is timed).

    Attributes:
      num_envs: env counts.
      steps: control steps per timed call (`lax.scan`).
      repeats: timed calls per setting (the best is reported).
      mode: the task's mode.
      physics_only: time only the `mjx.step` substeps (task code excluded).
      out: also append the JSON lines here (None: `$OUT/bench_env.jsonl` if $OUT is set).
      ls_iterations: solver line-search caps (None: the training task's); docs/notes/solver-settings.md
        says which settings keep the trajectories.
      iterations: solver iteration counts (None: the training task's).
      sim_dt: physics timesteps [s] (None: the task's, 4 substeps per 20 ms control step); 0.01
        is 2 substeps, whose trajectories docs/notes/solver-settings.md compares.
    """

    num_envs: tuple[int, ...] = (256,)
    steps: int = 50
    repeats: int = 3
    mode: Mode = "whole_body"
    physics_only: bool = False
    out: str | None = None
    ls_iterations: tuple[int, ...] | None = None
    iterations: tuple[int, ...] | None = None
    sim_dt: tuple[float, ...] | None = None


def bench(
    env: WholeBodyEnv, num_envs: int, steps: int, repeats: int, physics_only: bool = False
) -> dict:
    rand_fn = make_randomization_fn(env)
    key = jax.random.PRNGKey(0)
    if rand_fn is None:
        models, axes = env.mjx_model, None
    else:
        models, axes = rand_fn(key, num_envs)
    reset = jax.jit(jax.vmap(env.reset_with_model, in_axes=(axes, 0)))
    step = jax.vmap(env.step_with_model, in_axes=(axes, 0, 0))
    if physics_only:

        def physics(model, state, action):
            del action
            return state.replace(data=env.physics(model, state.data))

        step = jax.vmap(physics, in_axes=(axes, 0, 0))

    @jax.jit
    def run(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (num_envs, env.action_size), minval=-0.5, maxval=0.5)
            return step(models, s, a), ()

        state, _ = jax.lax.scan(body, state, jax.random.split(key, steps))
        return state

    state = reset(models, jax.random.split(key, num_envs))
    t0 = time.perf_counter()
    state = jax.block_until_ready(run(state, key))
    compile_s = time.perf_counter() - t0
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        state = jax.block_until_ready(run(state, jax.random.PRNGKey(i + 1)))
        times.append(time.perf_counter() - t0)
    best = min(times)
    return {
        "bench": "env",
        "mode": env.cfg.mode,
        "physics_only": physics_only,
        "num_envs": num_envs,
        "steps": steps,
        "env_steps_per_s": num_envs * steps / best,
        "physics_steps_per_s": num_envs * steps * env.cfg.n_substeps / best,
        "first_call_s_incl_compile": compile_s,
        "device": str(jax.devices()[0].device_kind),
        "backend": jax.default_backend(),
        "jax": jax.__version__,
        "host": platform.node(),
        "sim_dt": env.cfg.sim_dt,
        "n_substeps": env.cfg.n_substeps,
        "solver_iterations": env.cfg.solver.iterations,
        "ls_iterations": env.cfg.solver.ls_iterations,
        "finite": bool(jnp.all(jnp.isfinite(state.data.qpos))),
    }


def main(args: Args) -> list[dict]:
    base = TaskConfig(mode=args.mode)
    caps = args.ls_iterations or (base.solver.ls_iterations,)
    iterations = args.iterations or (base.solver.iterations,)
    sim_dts = args.sim_dt or (base.sim_dt,)
    out = args.out or (
        os.path.join(os.environ["OUT"], "bench_env.jsonl") if "OUT" in os.environ else None
    )
    results = []
    for sim_dt, iters, cap in itertools.product(sim_dts, iterations, caps):
        solver = dataclasses.replace(base.solver, iterations=iters, ls_iterations=cap)
        env = WholeBodyEnv(dataclasses.replace(base, solver=solver, sim_dt=sim_dt))
        for n in args.num_envs:
            r = bench(env, n, args.steps, args.repeats, args.physics_only)
            results.append(r)
            print(json.dumps(r), flush=True)
            if out:
                with open(out, "a") as f:
                    f.write(json.dumps(r) + "\n")
    return results


if __name__ == "__main__":
    main(parse(Args, description=__doc__))
