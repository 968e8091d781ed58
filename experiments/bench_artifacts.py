"""Latency of the exported policies on this machine's default JAX backend (CPU here, CUDA on the
device): the WBC artifact's `step` and a CLIP-ACT skill artifact's batch-1 `chunk`, each beside
the in-process model it was exported from.

    python experiments/bench_artifacts.py --skill checkpoints/skills/button_press   # a trained skill
    python experiments/bench_artifacts.py --skill full      # random-init CLIP B/16 at 224, chunk 100
    python experiments/bench_artifacts.py --skill smoke --steps 50                  # the test's size

`--skill` is a trained run / shipped skill folder, or `full` / `smoke` for a random-init policy
of that size normalised on synthetic episodes (the weights do not change the latency). The skill
is exported into a temporary folder and loaded through `runtime.load` (which re-checks its golden
pairs on this backend); the WBC artifact is the shipped one. p50 / p99 over `--steps` calls
after a warm-up, wall time around the call including the host->device copy and the result's
copy back (what the control loop pays). Writes JSON to `--out`, else `$OUT/bench_artifacts.json`
when `$OUT` is set, and prints it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

if not __package__:  # `python experiments/bench_artifacts.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax
import numpy as np
import tyro

from envs.robot import proprio_from_qpos
from experiments.cli import DEFAULT_WBC_CHECKPOINT


@dataclasses.dataclass(frozen=True)
class Args:
    """Args:
    wbc: WBC artifact folder ("" skips it).
    skill: trained skill folder, or "full" / "smoke" (random init of that size), or "" to skip.
    steps: timed calls per function.
    warmup: untimed calls first (compilation, autotuning).
    out: JSON output file.
    """

    wbc: str = str(DEFAULT_WBC_CHECKPOINT / "artifact")
    skill: str = "full"
    steps: int = 200
    warmup: int = 10
    out: Path | None = None


def percentiles(seconds: list[float]) -> dict[str, float]:
    ms = 1e3 * np.asarray(seconds)
    return {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
            "mean_ms": float(ms.mean()), "n": int(ms.size)}  # fmt: skip


def time_calls(call, steps: int, warmup: int) -> dict[str, float]:
    for _ in range(warmup):
        call()
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return percentiles(times)


def bench_wbc(folder: Path, steps: int, warmup: int) -> dict:
    import runtime

    art = runtime.load(folder)
    spec = art.manifest.functions["step"]
    gold = np.load(art.directory / spec.golden)
    row = {k[3:]: gold[k][:1] for k in gold.files if k.startswith("in/")}
    step = art.functions["step"]
    return {"artifact": str(folder), "step": time_calls(lambda: step(row), steps, warmup)}


def random_policy(size: str, data_dir: Path):
    """A random-init CLIP-ACT `SkillPolicy` of `size` ("full": CLIP B/16 at 224, the ACT
    defaults; "smoke": the test size), normalised on synthetic episodes, and their paths."""
    from skills.act.arrays import data_spec
    from skills.act.backbone import load_backbone
    from skills.act.config import ACTConfig
    from skills.act.model import init_act, make_act
    from skills.act.policy import SkillPolicy
    from skills.data.episodes import read_episode
    from skills.data.normalize import dataset_norm_stats
    from skills.data.synthetic import write_synthetic_dataset
    from skills.encoders import EncoderConfig

    if size == "full":
        enc, act_cfg, hw = (
            EncoderConfig(backbone="clip", variant="B/16", image_size=224),
            ACTConfig(),
            (224, 224),
        )
    else:
        enc, act_cfg, hw = EncoderConfig.smoke("clip"), ACTConfig.smoke(), (32, 32)
    paths = write_synthetic_dataset(data_dir, n_episodes=2, length=8, image_hw=hw)
    episodes = [read_episode(p) for p in paths]
    backbone = load_backbone(enc)
    spec = data_spec(episodes, feature_dim=backbone.encoder.feature_dim, grid=backbone.encoder.grid,
                     text_dim=backbone.text_encoder.embed_dim)  # fmt: skip
    policy = SkillPolicy(
        act_cfg=act_cfg, spec=spec, params=init_act(make_act(act_cfg, spec), jax.random.key(0)),
        norm_stats=dataset_norm_stats(episodes, proprio=spec.proprio), backbone=backbone,
        fps=episodes[0].fps,
    )  # fmt: skip
    return policy, paths


def trained_policy(folder: Path, data_dir: Path):
    """A trained skill and synthetic episodes at its cameras' resolution (frames for export)."""
    from skills.act.policy import load_policy
    from skills.data.synthetic import write_synthetic_dataset

    policy = load_policy(folder)
    size = policy.backbone.cfg.image_size
    paths = write_synthetic_dataset(data_dir, n_episodes=2, length=8, image_hw=(size, size),
                                    cameras=policy.cfg.cameras)  # fmt: skip
    return policy, paths


def bench_skill(which: str, steps: int, warmup: int) -> dict:
    import runtime
    from runtime.skill import ArtifactSkill
    from skills import export as sx

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if which in ("full", "smoke"):
            policy, paths = random_policy(which, tmp / "data")
        else:
            policy, paths = trained_policy(Path(which), tmp / "data")
        frames = sx.episode_frames(paths[0], policy.cfg.cameras, [0, 4])
        t0 = time.perf_counter()
        sx.export_skill(policy, tmp / "art", frames, name="bench", commit="bench")
        export_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        art = runtime.load(tmp / "art")
        load_s = time.perf_counter() - t0
        skill = ArtifactSkill(art, ["red ball"])
        images = {c: frames.images[c][0] for c in policy.cfg.cameras}
        qpos = np.asarray(frames.qpos[0], np.float32)
        prop = np.asarray(proprio_from_qpos(qpos), np.float32)
        artifact = time_calls(lambda: skill.predict(images, prop), steps, warmup)
        obs = {"images": images, "qpos": qpos}
        in_process = time_calls(lambda: policy(obs, ["red ball"]), steps, warmup)
        sizes = {p.name: p.stat().st_size for p in (tmp / "art").rglob("*") if p.is_file()}
    return {
        "skill": which,
        "backbone": dataclasses.asdict(policy.backbone.cfg),
        "chunk_size": policy.cfg.chunk_size,
        "cameras": list(policy.cfg.cameras),
        "export_s": export_s,
        "load_s": load_s,
        "artifact_chunk": artifact,
        # SkillPolicy.__call__ also runs the text tower on every call (the artifact caches it).
        "in_process_chunk": in_process,
        "artifact_bytes": sizes,
    }


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(Args, args=argv, description=__doc__)
    result = {"backend": jax.default_backend(), "devices": [str(d) for d in jax.devices()]}
    if args.wbc:
        result["wbc"] = bench_wbc(Path(args.wbc), args.steps, args.warmup)
    if args.skill:
        result["skill"] = bench_skill(args.skill, args.steps, args.warmup)
    text = json.dumps(result, indent=1)
    out = args.out or (
        Path(os.environ["OUT"]) / "bench_artifacts.json" if "OUT" in os.environ else None
    )
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
