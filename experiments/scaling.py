"""Multi-device scaling of WBC PPO training: env-steps/s on 1, 2, 4, ... devices of one host.

    python experiments/scaling.py --envs-per-device 4096 --strong-envs 8192 --out $OUT/scaling.json
    XLA_FLAGS=--xla_force_host_platform_device_count=2 python experiments/scaling.py --tiny --env toy

For each device count n (default: 1, 2, 4, ... up to every visible device), our jitted train
step (rollout + SGD, `bench_wbc.measure_our_ppo`) runs with the envs sharded over a mesh of the
first n devices, compile excluded:

* weak scaling: `envs_per_device * n` envs (the per-device load fixed at the one-GPU optimum);
  efficiency = steps/s(n) / (n * steps/s(1));
* strong scaling: `strong_envs` envs in total; efficiency = speedup / n.

Where the time goes: each row has the iteration time and, with `--profile DIR`, a
`jax.profiler` trace of a few iterations per run (the all-reduce of gradients and normaliser
statistics and any host sync show there; open it in TensorBoard / Perfetto). Prints one JSON
line per run and writes the whole result to `--out`.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import sys
from pathlib import Path
from typing import Literal

if not __package__:  # `python experiments/scaling.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax

from experiments.bench_wbc import _git_commit, measure_our_ppo, our_env_factory, our_ppo_config
from experiments.cli import parse
from wbc.ppo.sharding import make_mesh


@dataclasses.dataclass(frozen=True)
class ScalingConfig:
    """One scaling measurement.

    Attributes:
      env: "wbc" (the whole-body env) or "toy" (a point mass: a CPU check of the mechanics).
      tiny: the tiny sizes of a CPU check (small networks, short unroll).
      devices: device counts to run (default 1, 2, 4, ... up to `jax.device_count()`).
      envs_per_device: weak scaling's per-device env count.
      strong_envs: strong scaling's total env count (0: no strong-scaling runs).
      iters: timed iterations per run.
      warmup: untimed iterations after compile.
      profile: folder for a jax.profiler trace of each run's timed iterations.
      out: JSON file of the whole result.
    """

    env: Literal["wbc", "toy"] = "wbc"
    tiny: bool = False
    devices: tuple[int, ...] | None = None
    envs_per_device: int = 4096
    strong_envs: int = 8192
    iters: int = 5
    warmup: int = 1
    profile: Path | None = None
    out: Path | None = None

    def __post_init__(self):
        if self.envs_per_device < 1 or self.strong_envs < 0 or self.iters < 1:
            raise ValueError(
                f"--envs-per-device {self.envs_per_device} and --iters {self.iters} must be >= 1, "
                f"--strong-envs {self.strong_envs} >= 0"
            )

    def device_counts(self, available: int) -> tuple[int, ...]:
        if self.devices is not None:
            bad = [n for n in self.devices if not 1 <= n <= available]
            if bad:
                raise ValueError(f"--devices {bad}: this machine has {available} device(s)")
            return tuple(self.devices)
        counts, n = [], 1
        while n <= available:
            counts.append(n)
            n *= 2
        if counts[-1] != available:
            counts.append(available)
        return tuple(counts)


def _env(cfg: ScalingConfig):
    if cfg.env == "toy":
        from envs.toy import PointMass, damping_randomization

        env = PointMass()
        return env, damping_randomization(env)
    return our_env_factory(cfg.tiny)


def _ppo(cfg: ScalingConfig, num_envs: int):
    if cfg.env == "toy":
        from experiments.bench_wbc import tiny_ppo
        from wbc.ppo.config import PPOConfig

        return tiny_ppo(dataclasses.replace(PPOConfig().smoke(), num_envs=num_envs))
    return our_ppo_config(num_envs, cfg.tiny)


def efficiencies(rows: list[dict]) -> dict[str, dict[str, float]]:
    """Per mode and device count: weak = sps(n) / (n sps(1)); strong = sps(n) / sps(1) / n."""
    out: dict[str, dict[str, float]] = {}
    for mode in ("weak", "strong"):
        runs = {r["devices"]: r["steps_per_s"] for r in rows if r["mode"] == mode}
        if 1 not in runs:
            continue
        out[mode] = {str(n): round(sps / (n * runs[1]), 4) for n, sps in sorted(runs.items())}
    return out


def run(cfg: ScalingConfig) -> dict:
    env, rand = _env(cfg)
    available = jax.device_count()
    rows = []
    for n in cfg.device_counts(available):
        mesh = make_mesh(jax.devices()[:n])
        modes = [("weak", cfg.envs_per_device * n)]
        if cfg.strong_envs and cfg.strong_envs % n == 0:
            modes.append(("strong", cfg.strong_envs))
        for mode, num_envs in modes:
            ppo = _ppo(cfg, num_envs)
            trace = None
            if cfg.profile is not None:
                trace = Path(cfg.profile) / f"{mode}-{n}"
                jax.profiler.start_trace(str(trace))
            try:
                res = measure_our_ppo(env, ppo, rand, cfg.iters, cfg.warmup, mesh=mesh)
            finally:
                if trace is not None:
                    jax.profiler.stop_trace()
            row = {"mode": mode, "devices": n, "num_envs": num_envs, **res}
            if trace is not None:
                row["trace"] = str(trace)
            print(json.dumps(row), flush=True)
            rows.append(row)
    result = {
        "what": "WBC PPO training env-steps/s per device count (compile excluded)",
        "env": cfg.env,
        "tiny": cfg.tiny,
        "device_kind": jax.devices()[0].device_kind,
        "devices_available": available,
        "date": datetime.date.today().isoformat(),
        "commit": _git_commit(),
        "rows": rows,
        "efficiency": efficiencies(rows),
    }
    if cfg.out is not None:
        Path(cfg.out).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.out).write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    out = run(parse(ScalingConfig, description=__doc__))
    print(json.dumps({"efficiency": out["efficiency"]}))
