"""Throughput of the WBC trainer and env against the anchor: Brax PPO on MuJoCo Playground Go1.

Measures, compile excluded, at several env counts on the same card in the same run:

* `env`: raw env steps/s of a jitted `lax.scan` of random actions through the batched,
  auto-resetting env: our whole-body env (`our_env_factory`), Playground's
  `Go1JoystickFlatTerrain` through our wrapper (`PlaygroundEnv` adapter) and through
  Playground's own brax wrappers (the anchor's env path);
* `ppo`: training env-steps/s of our trainer (`wbc.ppo.train.make_train_step`, timed over
  steady iterations after compile) on our env and on the Playground Go1 env, and of Brax
  0.14.2's `ppo.train` on Go1 with Playground's documented Go1 PPO defaults
  (`locomotion_params.brax_ppo_config`; 8192 envs, unroll 20, 32 minibatches, 4 updates per
  batch, 10 resets per eval) with evaluations off, timed between progress callbacks after the
  first two (which pay its two compiles).

Where the env count differs from Playground's 8192, the anchor keeps one unroll per SGD batch
(`batch_size = num_envs / num_minibatches`, as 256 = 8192 / 32 in its defaults).

Anchor caveats, printed into the JSON: MJX `impl="jax"` (warp cannot be carried to the GPU
machine); the Go1 visual meshes (menagerie STLs, contype=0 with explicit inertials) are replaced
by placeholder STLs when menagerie is absent, which leaves the physics unchanged; Brax's PPO
needs `jax.device_put_replicated`, removed in jax >= 0.10.2 here, which is shimmed with a
broadcast + `jax.device_put`.

Launch on the GPU machine (wheels under /tmp/site, see the report / DEVELOPERS notes):
  PYTHONPATH=/tmp/site:$PWD python experiments/bench_wbc.py --json --env-counts 1024,4096,8192
Tiny CPU check (minutes, compile-dominated):
  python experiments/bench_wbc.py --json --tiny
Prints one JSON line per measurement and a summary; writes `$OUT/bench_wbc.json` if $OUT is set.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import functools
import json
import os
import struct as pystruct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from envs.base import Observation, ObservationSpec, State
from envs.wrappers import RandomizationFn, wrap_for_training
from wbc.networks import NetworkConfig, make_networks
from wbc.ppo.config import PPOConfig
from wbc.ppo.sharding import make_mesh, train_state_shardings
from wbc.ppo.state import init_train_state, make_optimizer
from wbc.ppo.train import make_train_step

GO1 = "Go1JoystickFlatTerrain"
GO1_MESHES = ("trunk", "hip", "thigh", "thigh_mirror", "calf")


# ======================================================================================
# Hooks for the lead: point these at the whole-body env and its PPO settings.
# ======================================================================================


def our_env_factory(tiny: bool) -> tuple[Any, RandomizationFn | None]:
    """>>> HOOK: the env our trainer is benchmarked on (the whole-body env) and its DR. <<<

    Returns:
      (env implementing `envs.base.Env`, randomization_fn or None).
    """
    from wbc.task import TaskConfig, make_env, make_randomization_fn

    cfg = TaskConfig().smoke() if tiny else TaskConfig()
    env = make_env(cfg)
    return env, make_randomization_fn(env)


def our_ppo_config(num_envs: int, tiny: bool) -> PPOConfig:
    """>>> HOOK: our trainer's settings for the whole-body env at `num_envs` envs. <<<"""
    # The train_wbc "full" preset's PPO settings (unroll 24, 4 minibatches, 5 epochs), at n envs.
    try:
        from experiments.train_wbc import full
    except ModuleNotFoundError:  # `python experiments/bench_wbc.py`: its folder is sys.path[0]
        from train_wbc import full

    cfg = dataclasses.replace(full().ppo, num_envs=num_envs)
    if tiny:
        cfg = dataclasses.replace(
            cfg, unroll_length=4, num_minibatches=2, num_updates_per_batch=1,
            network=NetworkConfig().smoke(),
        )  # fmt: skip
    return cfg


# ======================================================================================
# Playground -> envs.base.Env
# ======================================================================================


@struct.dataclass
class PlaygroundInfo:
    """Carry of a wrapped Playground env: its own info dict and our time-limit counter."""

    inner: Any
    step: jax.Array


class PlaygroundEnv:
    """Adapter from a MuJoCo Playground `MjxEnv` to the `envs.base.Env` protocol.

    Playground envs have no time limit (brax's EpisodeWrapper adds it); here `step` counts
    control steps and sets `truncated`/`done` at `episode_length`. Dict observations map to
    `Observation(actor=obs[actor_key], critic=obs[critic_key])`. Playground binds its physics
    model as `env.unwrapped._mjx_model`, so `*_with_model` swap that attribute for the duration
    of the trace, exactly as Playground's own domain-randomisation wrapper does.
    """

    def __init__(
        self,
        env: Any,
        episode_length: int,
        actor_key: str = "state",
        critic_key: str = "privileged_state",
    ):
        self._env = env
        self._episode_length = int(episode_length)
        self._actor_key, self._critic_key = actor_key, critic_key
        size = env.observation_size
        if isinstance(size, dict):
            self._spec = ObservationSpec(
                actor=int(np.prod(size[actor_key])), critic=int(np.prod(size[critic_key]))
            )
        else:
            self._spec = ObservationSpec(actor=int(size), critic=int(size))

    @property
    def observation_spec(self) -> ObservationSpec:
        return self._spec

    @property
    def action_size(self) -> int:
        return int(self._env.action_size)

    @property
    def episode_length(self) -> int:
        return self._episode_length

    @property
    def mjx_model(self) -> Any:
        return self._env.mjx_model

    def _obs(self, obs: Any) -> Observation:
        if isinstance(obs, dict):
            return Observation(actor=obs[self._actor_key], critic=obs[self._critic_key])
        return Observation(actor=obs, critic=obs)

    def _call_with_model(self, model: Any, fn, *args):
        inner = self._env.unwrapped
        old = inner._mjx_model
        inner._mjx_model = model
        try:
            return fn(*args)
        finally:
            inner._mjx_model = old

    def _metrics(self, metrics: dict) -> dict:
        return {k: jnp.asarray(v, jnp.float32) for k, v in metrics.items()}

    def reset_with_model(self, model: Any, key: jax.Array) -> State:
        s = self._call_with_model(model, self._env.reset, key)
        zero = jnp.zeros(())
        return State(
            data=s.data,
            obs=self._obs(s.obs),
            reward=zero,
            done=zero,
            truncated=zero,
            info=PlaygroundInfo(inner=s.info, step=jnp.zeros((), jnp.int32)),
            metrics=self._metrics(s.metrics),
        )

    def step_with_model(self, model: Any, state: State, action: jax.Array) -> State:
        from mujoco_playground._src import mjx_env

        inner_state = mjx_env.State(
            data=state.data,
            obs={self._actor_key: state.obs.actor, self._critic_key: state.obs.critic},
            reward=state.reward,
            done=jnp.zeros(()),
            metrics=dict(state.metrics),
            info=state.info.inner,
        )
        s = self._call_with_model(model, self._env.step, inner_state, action)
        step = state.info.step + 1
        terminated = s.done > 0
        timeout = step >= self._episode_length
        return State(
            data=s.data,
            obs=self._obs(s.obs),
            reward=jnp.asarray(s.reward, jnp.float32),
            done=jnp.logical_or(terminated, timeout).astype(jnp.float32),
            truncated=jnp.logical_and(timeout, jnp.logical_not(terminated)).astype(jnp.float32),
            info=PlaygroundInfo(inner=s.info, step=step),
            metrics=self._metrics(s.metrics),
        )

    def reset(self, key: jax.Array) -> State:
        return self.reset_with_model(self.mjx_model, key)

    def step(self, state: State, action: jax.Array) -> State:
        return self.step_with_model(self.mjx_model, state, action)


def ensure_go1_meshes() -> bool:
    """Create placeholder Go1 visual STLs when mujoco_menagerie is absent (no network here).

    The Go1 XMLs use these meshes only for contype=0 visual geoms under bodies with explicit
    inertials, so the physics is unchanged. Returns True if placeholders are in use.
    """
    from mujoco_playground._src import mjx_env

    assets = Path(mjx_env.MENAGERIE_PATH) / "unitree_go1" / "assets"
    missing = [m for m in GO1_MESHES if not (assets / f"{m}.stl").exists()]
    marker = assets / "PLACEHOLDER_MESHES"
    if not missing:
        return marker.exists()
    assets.mkdir(parents=True, exist_ok=True)
    v = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]], np.float32)
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    blob = b"placeholder".ljust(80, b" ") + pystruct.pack("<I", len(faces))
    for f in faces:
        blob += pystruct.pack("<3f", 0, 0, 0) + v[list(f)].tobytes() + b"\0\0"
    for m in missing:
        (assets / f"{m}.stl").write_bytes(blob)
    marker.write_text("tiny placeholder visual meshes written by experiments/bench_wbc.py\n")
    return True


def shim_device_put_replicated() -> bool:
    """Give brax the `jax.device_put_replicated` that jax removed (google/brax#671).

    Returns True if the shim was installed.
    """
    try:
        jax.device_put_replicated  # noqa: B018
        return False
    except AttributeError:
        pass

    def device_put_replicated(x, devices):
        devices = list(devices)
        mesh = jax.sharding.Mesh(np.asarray(devices), ("d",))
        sharding = NamedSharding(mesh, P("d"))

        def put(a):
            a = jnp.asarray(a)
            return jax.device_put(jnp.broadcast_to(a, (len(devices),) + a.shape), sharding)

        return jax.tree.map(put, x)

    jax.device_put_replicated = device_put_replicated
    return True


def load_go1(tiny: bool) -> tuple[Any, Any, Any]:
    """Playground Go1 joystick env (impl="jax"), its randomizer and Brax PPO defaults."""
    from mujoco_playground import registry
    from mujoco_playground.config import locomotion_params

    ensure_go1_meshes()
    env_cfg = registry.get_default_config(GO1)
    env_cfg.impl = "jax"
    if tiny:
        env_cfg.episode_length = 50
    env = registry.load(GO1, config=env_cfg)
    ppo_params = locomotion_params.brax_ppo_config(GO1, impl="jax")
    return env, registry.get_domain_randomizer(GO1), ppo_params


def go1_our_ppo_config(ppo_params: Any, num_envs: int, tiny: bool) -> PPOConfig:
    """Our `PPOConfig` mirroring Playground's Brax Go1 settings (same batch and SGD shape)."""
    net = ppo_params.network_factory
    cfg = PPOConfig(
        num_envs=num_envs,
        unroll_length=int(ppo_params.unroll_length),
        num_minibatches=int(ppo_params.num_minibatches),
        num_updates_per_batch=int(ppo_params.num_updates_per_batch),
        learning_rate=float(ppo_params.learning_rate),
        lr_schedule="constant",
        gamma=float(ppo_params.discounting),
        gae_lambda=0.95,
        clip_eps=float(ppo_params.get("clipping_epsilon", 0.3)),
        value_clip=None,
        value_coef=0.5,
        entropy_coef=float(ppo_params.entropy_cost),
        reset_mode="cached",  # as Playground's wrap_for_brax_training (full_reset=False)
        max_grad_norm=float(ppo_params.max_grad_norm),
        network=NetworkConfig(
            actor_hidden=tuple(net.policy_hidden_layer_sizes),
            critic_hidden=tuple(net.value_hidden_layer_sizes),
            activation="silu",  # brax's default (swish)
        ),
    )
    if tiny:
        cfg = dataclasses.replace(
            cfg, unroll_length=4, num_minibatches=2, num_updates_per_batch=1,
            network=NetworkConfig().smoke(),
        )  # fmt: skip
    return cfg


# ======================================================================================
# Measurements
# ======================================================================================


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
    env: Any, cfg: PPOConfig, randomization_fn: RandomizationFn | None, iters: int, warmup: int
) -> dict:
    """Training env-steps/s of our jitted train step (rollout + SGD), compile excluded."""
    mesh = make_mesh()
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


def measure_brax_ppo(num_envs: int, tiny: bool, intervals: int) -> dict:
    """Training env-steps/s of Brax PPO on Playground Go1 with its documented defaults."""
    shimmed = shim_device_put_replicated()
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo
    from mujoco_playground import wrapper

    env, randomizer, p = load_go1(tiny)
    p = p.copy_and_resolve_references() if hasattr(p, "copy_and_resolve_references") else p
    params = dict(p)
    net = dict(params.pop("network_factory"))
    params["num_envs"] = num_envs
    params["batch_size"] = num_envs // int(params["num_minibatches"])
    if tiny:
        params.update(
            unroll_length=4, num_minibatches=2, num_updates_per_batch=1, batch_size=num_envs // 2
        )
        params["num_resets_per_eval"] = 1
        net = dict(net, policy_hidden_layer_sizes=(32, 32), value_hidden_layer_sizes=(32, 32))
        params["episode_length"] = 50
    resets = max(int(params.get("num_resets_per_eval", 0)), 1)
    per_train_step = params["batch_size"] * params["unroll_length"] * params["num_minibatches"]
    interval_steps = resets * per_train_step  # one training step per epoch
    params["num_evals"] = intervals + 1
    params["num_timesteps"] = intervals * interval_steps
    stamps: list[tuple[float, int]] = []

    def progress(step, metrics):
        del metrics
        stamps.append((time.perf_counter(), int(step)))

    t_start = time.perf_counter()
    ppo.train(
        environment=env,
        wrap_env_fn=wrapper.wrap_for_brax_training,
        randomization_fn=randomizer,
        network_factory=functools.partial(ppo_networks.make_ppo_networks, **net),
        progress_fn=progress,
        run_evals=False,
        **params,
    )
    total_s = time.perf_counter() - t_start
    if len(stamps) < 3:
        raise RuntimeError(f"brax PPO reported {len(stamps)} intervals; need >= 3 to skip compiles")
    steady = stamps[1:]  # intervals 1 and 2 include brax's two compiles
    dt = steady[-1][0] - steady[0][0]
    steps = steady[-1][1] - steady[0][1]
    return {
        "steps_per_s": steps / dt,
        "timed_env_steps": steps,
        "first_two_intervals_s": stamps[1][0] - t_start,
        "total_s": total_s,
        "brax_params": {k: v for k, v in params.items() if isinstance(v, int | float | bool)},
        "device_put_replicated_shim": shimmed,
    }


# ======================================================================================
# Driver
# ======================================================================================


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _emit(rows: list[dict], row: dict, as_json: bool) -> None:
    rows.append(row)
    print(json.dumps(row) if as_json else row, flush=True)


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON lines")
    ap.add_argument("--env-counts", default=None, help="comma-separated env counts")
    ap.add_argument("--tiny", action="store_true", help="tiny sizes for a CPU check")
    ap.add_argument(
        "--suites", default="env,ours,go1_ours,anchor",
        help="comma-separated subset of: env_wbc, env_go1 (raw env steps/s; env = both), "
        "ours (our trainer on our env), "
        "go1_ours (our trainer on Playground Go1), anchor (Brax PPO on Playground Go1)",
    )  # fmt: skip
    ap.add_argument("--env-steps", type=int, default=None, help="scan length of the raw env bench")
    ap.add_argument("--ppo-iters", type=int, default=None, help="timed iterations of our trainer")
    ap.add_argument("--anchor-intervals", type=int, default=None, help="brax progress intervals")
    args = ap.parse_args(argv)

    tiny = args.tiny
    counts_arg = args.env_counts or ("16" if tiny else "1024,4096,8192")
    try:
        counts = tuple(int(c) for c in counts_arg.split(","))
    except ValueError:
        ap.error(f"--env-counts must be comma-separated ints, got {counts_arg!r}")
    if any(c <= 0 for c in counts):
        ap.error(f"--env-counts must be positive, got {counts}")
    suites = set(args.suites.split(","))
    if "env" in suites:
        suites = (suites - {"env"}) | {"env_wbc", "env_go1"}
    unknown = suites - {"env_wbc", "env_go1", "ours", "go1_ours", "anchor"}
    if unknown:
        ap.error(f"unknown suites {sorted(unknown)}")
    env_steps = args.env_steps or (10 if tiny else 200)
    ppo_iters = args.ppo_iters or (2 if tiny else 5)
    warmup = 1 if tiny else 2
    intervals = args.anchor_intervals or (3 if tiny else 4)

    dev = jax.devices()[0]
    meta = {
        "bench": "meta",
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "git_commit": _git_commit(),
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "device": dev.device_kind,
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
    rows: list[dict] = []
    ours_env = go1 = None
    if suites & {"env_wbc", "ours"}:
        ours_env, ours_dr = our_env_factory(tiny)
    if suites & {"env_go1", "go1_ours", "anchor"}:
        go1_env, go1_dr, go1_params = load_go1(tiny)
        meta["go1_placeholder_meshes"] = ensure_go1_meshes()
        go1 = PlaygroundEnv(go1_env, episode_length=50 if tiny else int(go1_params.episode_length))

        def go1_rand(key, n):
            return go1_dr(go1_env.mjx_model, jax.random.split(key, n))

    _emit(rows, meta, args.json)

    # Training suites first, the anchor right after ours: a call cut short by its time limit
    # still has the headline ratio in its log.
    for n in counts:
        if "ours" in suites:
            cfg = our_ppo_config(n, tiny)
            r = measure_our_ppo(ours_env, cfg, ours_dr, ppo_iters, warmup)
            _emit(
                rows,
                {"bench": "ppo", "trainer": "ours", "env": "wbc", "num_envs": n, **r},
                args.json,
            )
        if "anchor" in suites:
            r = measure_brax_ppo(n, tiny, intervals)
            _emit(
                rows,
                {"bench": "ppo", "trainer": "brax", "env": "go1", "num_envs": n, **r},
                args.json,
            )
        if "go1_ours" in suites:
            cfg = go1_our_ppo_config(go1_params, n, tiny)
            r = measure_our_ppo(go1, cfg, go1_rand, ppo_iters, warmup)
            _emit(
                rows,
                {"bench": "ppo", "trainer": "ours", "env": "go1", "num_envs": n, **r},
                args.json,
            )
        if "env_wbc" in suites:
            mode = our_ppo_config(n, tiny).reset_mode
            tenv = wrap_for_training(
                ours_env, num_envs=n, randomization_fn=ours_dr, reset_mode=mode
            )
            r = measure_env(tenv.step, tenv.reset, n, ours_env.action_size, env_steps)
            row = {"bench": "env", "env": "wbc", "wrapper": f"ours-{mode}", "num_envs": n, **r}
            _emit(rows, row, args.json)
        if "env_go1" in suites:
            for mode in ("cached", "fresh"):
                tenv = wrap_for_training(
                    go1, num_envs=n, randomization_fn=go1_rand, reset_mode=mode
                )
                r = measure_env(tenv.step, tenv.reset, n, go1.action_size, env_steps)
                row = {"bench": "env", "env": "go1", "wrapper": f"ours-{mode}", "num_envs": n, **r}
                _emit(rows, row, args.json)
            from mujoco_playground import wrapper

            benv = wrapper.wrap_for_brax_training(
                go1_env,
                episode_length=go1.episode_length,
                action_repeat=1,
                randomization_fn=functools.partial(
                    go1_dr, rng=jax.random.split(jax.random.PRNGKey(0), n)
                ),
            )
            r = measure_env(
                benv.step,
                lambda k, benv=benv, n=n: benv.reset(jax.random.split(k, n)),
                n,
                go1.action_size,
                env_steps,
            )
            _emit(
                rows,
                {"bench": "env", "env": "go1", "wrapper": "playground", "num_envs": n, **r},
                args.json,
            )

    def sps(trainer, env, n):
        for row in rows:
            if row.get("bench") == "ppo" and (row["trainer"], row["env"], row["num_envs"]) == (
                trainer,
                env,
                n,
            ):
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
    _emit(rows, summary, args.json)
    out = os.environ.get("OUT")
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "bench_wbc.json").write_text(json.dumps(rows, indent=2) + "\n")
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])
