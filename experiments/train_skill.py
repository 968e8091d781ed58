"""Train a CLIP-ACT skill policy on demonstration episodes (ACT-layout hdf5, `skills.data`).

    python experiments/train_skill.py --data DIR --backbone clip
    python experiments/train_skill.py --data DIR --backbone resnet18 --no-cross-attention
    python experiments/train_skill.py --data DIR --backbone resnet18 --no-cross-attention \
        --train-backbone                  # the paper's ACT baseline: ResNet-18 trained end to end
    python experiments/train_skill.py --preset cpu-e2e --data DIR   # that baseline on 2 cores
    python experiments/train_skill.py --data DIR --backbone clip --cameras head      # camera ablation
    python experiments/train_skill.py --preset cpu --data data/demos/tabletop_grasp_id  # 2 cores, < 1 h
    python experiments/train_skill.py --preset smoke --synthetic                      # CPU, < 2 min
    python experiments/train_skill.py --resume runs/skill/<timestamp>-<name>           # continue

Frozen backbone features are computed once and cached (`--cache-dir`, keyed by backbone, weights
fingerprint, image size, cameras and dataset); training steps touch only the policy. Outputs in
`runs/skill/<timestamp>-<name>/`: `config.json`, `metrics.jsonl`, `tb/` (tensorboard), `loss.png`,
`checkpoints/<step>/` (orbax; embeds the policy config, data spec, backbone record and norm stats).
Without `--weights`, `--backbone clip` (the default) uses the shipped sim CLIP
(`checkpoints/clip-sim/`, variant "sim" at 128 px: a CLIP pretrained on rendered sim scenes, not
OpenAI's; the run's config.json records it); other backbones, an explicit `--variant`, and the
smoke preset are randomly initialised from `--backbone-seed` (no pretrained weights can be
downloaded here; see `docs/WEIGHTS.md` for converting real ones).
With `--train-backbone` there is no feature cache: the backbone trains with the policy from the
raw frames (held in memory), at its own `--e2e.backbone-lr`, its BatchNorm statistics frozen
(calibrated on training frames for a random init); the checkpoints store the trained backbone
(`skills.act.train_e2e`, docs/notes/act-baseline.md).
Expected: the smoke preset's val/l1 falls well below its first value (about 1.0, normalised).
All flags: `--help`; nested policy / optimiser fields are `--act.*` and `--train.*`
(`--cameras` and `--[no-]cross-attention` override `--act.cameras` / `--act.cross-attention`).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any, Literal

if not __package__:  # `python experiments/train_skill.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from experiments.cli import parse_with_preset
from skills.act.backbone import load_backbone
from skills.act.checkpoint import CheckpointError
from skills.act.config import ACTConfig
from skills.act.train import TrainConfig
from skills.act.train_e2e import E2EConfig, train_end_to_end
from skills.act.train_frozen import train_on_features
from skills.data.dataset import episode_paths, load_dataset
from skills.data.synthetic import write_synthetic_dataset
from skills.encoders import EncoderConfig
from skills.encoders.layers import check_attention_impl
from skills.encoders.simclip.io import SHIPPED_DIR as SIM_CLIP_DIR
from skills.encoders.simclip.io import WEIGHTS_FILE as SIM_CLIP_WEIGHTS
from skills.encoders.simclip.io import encoder_config_of

Preset = Literal["default", "cpu", "cpu-e2e", "smoke"]


@dataclasses.dataclass(frozen=True)
class TrainSkillConfig:
    """One skill-training run.

    Attributes:
      data: folder of `episode_<i>.hdf5` (with `--synthetic`: where to write / reuse the
        synthetic episodes; default `<run>/data`).
      synthetic: generate a synthetic dataset (`skills.data.write_synthetic_dataset`) if `data`
        has no episodes.
      synthetic_episodes: episodes to generate.
      preset: "default" (the paper's ACT: chunk 100, d 512, 4 / 1 layers, KL 10; full backbone),
        "cpu" (a quarter-width ACT on the shipped sim CLIP: trains on 2 cores in under an hour),
        "cpu-e2e" (the ACT baseline on 2 cores: that ACT with a ResNet-18 trained end to end at
        64 px, batch 8) or "smoke" (tiny policy and backbone, CPU, a minute).
      backbone: frozen image backbone.
      variant: backbone variant (default: the full-size one, "tiny" for the smoke preset).
      weights: pretrained backbone file (None: the shipped sim CLIP for `--backbone clip` without
        `--variant` outside the smoke preset, else random init from `backbone_seed`).
      backbone_seed: random-init seed of the backbone.
      image_size: backbone input side (default 224, the encoder's smoke size for the smoke preset).
      encoder_dtype: compute dtype of the frozen backbone (`EncoderConfig.dtype`): "bfloat16"
        is faster on a GPU; its features get their own cache entry.
      encoder_attention_impl: the ViT backbone's attention (`EncoderConfig.attention_impl`):
        "cudnn" (fused, GPU, needs `encoder_dtype` bfloat16) shares the einsum cache entry.
      cross_attention: feed the text-image map (needs CLIP).
      train_backbone: train the backbone with the policy from raw frames (`skills.act.train_e2e`;
        the paper's ACT baseline with `--backbone resnet18 --no-cross-attention`) instead of on
        cached frozen features.
      cameras: comma-separated camera names, e.g. "head,wrist", "head", "wrist".
      name: run name suffix.
      runs_dir: parent of run folders.
      cache_dir: feature-cache root.
      resume: run folder to continue (its saved config is used; only `train.steps` may grow).
      skip_corrupt: leave corrupt or truncated episodes out (each reported by file, and listed
        in the summary's "skipped") instead of failing (`--no-skip-corrupt`).
      quiet: no progress bars.
      act: policy config.
      train: optimisation config.
      e2e: the backbone's optimisation with `train_backbone` (its lr, weight decay, BN
        calibration); ignored otherwise.
    """

    data: Path | None = None
    synthetic: bool = False
    synthetic_episodes: int = 6
    preset: Preset = "default"
    backbone: Literal["clip", "resnet18", "dinov2"] = "clip"
    variant: str | None = None
    weights: Path | None = None
    backbone_seed: int = 0
    image_size: int | None = None
    encoder_dtype: Literal["float32", "bfloat16"] = "float32"
    encoder_attention_impl: Literal["einsum", "xla", "cudnn"] = "einsum"
    cross_attention: bool = True
    train_backbone: bool = False
    cameras: str = "head,wrist"
    name: str = "skill"
    runs_dir: Path = Path("runs/skill")
    cache_dir: Path = Path("runs/skill/feature_cache")
    resume: Path | None = None
    skip_corrupt: bool = True
    quiet: bool = False
    act: ACTConfig = dataclasses.field(default_factory=ACTConfig)
    train: TrainConfig = dataclasses.field(default_factory=TrainConfig)
    e2e: E2EConfig = dataclasses.field(default_factory=E2EConfig)

    def __post_init__(self):
        cams = self.camera_tuple
        if not cams or any(not c for c in cams):
            raise ValueError(f"--cameras must be comma-separated names, got {self.cameras!r}")
        if self.cross_attention and self.backbone != "clip":
            raise ValueError(
                f"cross-attention compares the image map with CLIP text embeddings, so it needs "
                f"--backbone clip (got {self.backbone!r}); add --no-cross-attention"
            )
        if self.train_backbone and self.cross_attention:
            raise ValueError(
                "--train-backbone trains the image tower, which would leave CLIP's joint space the "
                "cross-attention map needs: add --no-cross-attention (the ACT baseline has no text)"
            )
        if self.synthetic_episodes < 1:
            raise ValueError("--synthetic-episodes must be >= 1")
        check_attention_impl(
            self.encoder_attention_impl,
            self.encoder_dtype,
            owner="--encoder-attention-impl",
            dtype_owner="--encoder-dtype",
        )

    @property
    def camera_tuple(self) -> tuple[str, ...]:
        return tuple(c.strip() for c in self.cameras.split(","))

    @property
    def uses_sim_clip(self) -> bool:
        """No weights given for CLIP: the shipped sim CLIP stands in for a pretrained one."""
        return (
            self.backbone == "clip"
            and self.weights is None
            and self.variant is None
            and self.preset != "smoke"
        )

    @property
    def backbone_weights(self) -> Path | None:
        if self.uses_sim_clip:
            return SIM_CLIP_DIR / SIM_CLIP_WEIGHTS
        return self.weights

    @property
    def encoder_config(self) -> EncoderConfig:
        if self.uses_sim_clip:  # its variant, size and activation as it was trained
            sim = encoder_config_of(SIM_CLIP_DIR)
            return dataclasses.replace(
                sim,
                image_size=self.image_size or sim.image_size,
                dtype=self.encoder_dtype,
                attention_impl=self.encoder_attention_impl,
            )
        smoke = EncoderConfig.smoke(self.backbone)
        if self.preset == "smoke":
            variant, size = self.variant or smoke.variant, self.image_size or smoke.image_size
        else:
            full = EncoderConfig.default(self.backbone)
            variant, size = self.variant or full.variant, self.image_size or full.image_size
        return EncoderConfig(
            backbone=self.backbone,
            variant=variant,
            image_size=size,
            dtype=self.encoder_dtype,
            attention_impl=self.encoder_attention_impl,
        )

    @property
    def act_config(self) -> ACTConfig:
        return dataclasses.replace(
            self.act, cameras=self.camera_tuple, cross_attention=self.cross_attention
        )

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return json.loads(json.dumps(d, default=str))

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> TrainSkillConfig:
        d = dict(d)
        for k in ("data", "weights", "runs_dir", "cache_dir", "resume"):
            if d.get(k) is not None:
                d[k] = Path(d[k])
        d["act"] = ACTConfig.from_json(d["act"])
        d["train"] = TrainConfig(**d["train"])
        d["e2e"] = E2EConfig(**d.get("e2e", {}))  # absent in runs from before it existed
        return cls(**d)


def get_config(preset: Preset = "default") -> TrainSkillConfig:
    """The run config of a preset (CLI flags override it)."""
    if preset == "smoke":
        return TrainSkillConfig(
            preset="smoke",
            synthetic=True,
            act=ACTConfig.smoke(),
            train=TrainConfig.smoke(),
            name="smoke",
        )
    if preset == "cpu":
        return TrainSkillConfig(
            preset="cpu",
            act=CPU_ACT,
            train=TrainConfig(
                steps=4_000,
                batch_size=16,
                lr=2e-4,
                warmup_steps=300,
                log_every=100,
                val_every=500,
                ckpt_every=1_000,
                val_frames=512,
            ),
            name="cpu",
        )
    if preset == "cpu-e2e":  # ResNet-18 forward + backward dominates a CPU step: 64 px, batch 8
        return TrainSkillConfig(
            preset="cpu-e2e",
            backbone="resnet18",
            image_size=64,
            cross_attention=False,
            train_backbone=True,
            act=CPU_ACT,
            train=TrainConfig(
                steps=4_000,
                batch_size=8,
                lr=1e-4,
                warmup_steps=500,
                log_every=50,
                val_every=1_000,
                ckpt_every=2_000,
                val_frames=256,
            ),
            name="cpu-e2e",
        )
    if preset == "default":
        return TrainSkillConfig()
    raise ValueError(f"unknown preset {preset!r}; expected one of {list(PRESETS)}")


# The CPU preset's policy: ACT's layout (VAE, camera tokens, text map, end head) at a quarter of
# the width, its image tokens 2 x 2-pooled (the text map is pooled after it is computed), and a
# 2 s chunk (50 frames at 25 Hz), so a 2-core machine trains it in well under an hour on cached
# sim-CLIP features. Deployed as ACT is: queried every step with temporal ensembling (m = 0.01).
CPU_ACT = ACTConfig(
    chunk_size=50,
    n_action_steps=1,
    d_model=128,
    n_heads=4,
    dim_feedforward=512,
    n_encoder_layers=2,
    n_decoder_layers=1,
    n_vae_encoder_layers=1,
    temporal_ensemble_coeff=0.01,
    feature_pool=2,
)

PRESETS = {p: (lambda p=p: get_config(p)) for p in ("default", "cpu", "cpu-e2e", "smoke")}


def parse_args(argv: list[str] | None = None) -> TrainSkillConfig:
    """The CLI over `TrainSkillConfig`, starting from `--preset`'s defaults."""
    return parse_with_preset(TrainSkillConfig, PRESETS, argv, description=__doc__)


def _resolve_resume(cfg: TrainSkillConfig) -> tuple[TrainSkillConfig, Path]:
    run_dir = Path(cfg.resume)  # type: ignore[arg-type]
    saved_path = run_dir / "config.json"
    if not saved_path.is_file():
        raise CheckpointError(f"--resume {run_dir}: no config.json there (not a skill run folder)")
    saved = TrainSkillConfig.from_json(json.loads(saved_path.read_text()))
    steps = cfg.train.steps
    if steps == get_config(cfg.preset).train.steps:
        steps = saved.train.steps
    saved = dataclasses.replace(
        saved,
        resume=run_dir,
        quiet=cfg.quiet,
        # the wall budget belongs to this invocation, not to the run
        train=dataclasses.replace(saved.train, steps=steps, max_minutes=cfg.train.max_minutes),
    )
    return saved, run_dir


def _new_run_dir(runs_dir: Path, name: str) -> Path:
    """`<runs_dir>/<timestamp>-<name>`, made; `~2`, `~3`, ... when two runs start in one second."""
    run_dir = runs_dir / f"{time.strftime('%Y%m%d-%H%M%S')}-{name}"
    suffix = 1
    while run_dir.exists():
        suffix += 1
        run_dir = run_dir.with_name(f"{run_dir.name.rsplit('~', 1)[0]}~{suffix}")
    run_dir.mkdir(parents=True)
    return run_dir


def main(cfg: TrainSkillConfig) -> dict[str, Any]:
    """Run training; returns a summary (run folder, final metrics)."""
    if cfg.resume is not None:
        cfg, run_dir = _resolve_resume(cfg)
    else:
        if cfg.data is None and not cfg.synthetic:
            raise ValueError("give --data DIR (or --synthetic, or --resume RUN)")
        run_dir = _new_run_dir(Path(cfg.runs_dir), cfg.name)
    log = (lambda *a: None) if cfg.quiet else (lambda *a: print(*a, file=sys.stderr))

    # ---- data -------------------------------------------------------------------------------
    data_dir = Path(cfg.data) if cfg.data is not None else run_dir / "data"
    if cfg.synthetic:
        try:
            episode_paths(data_dir)
        except FileNotFoundError:
            log(f"writing {cfg.synthetic_episodes} synthetic episodes to {data_dir}")
            write_synthetic_dataset(
                data_dir, n_episodes=cfg.synthetic_episodes, cameras=cfg.camera_tuple
            )
    cfg = dataclasses.replace(cfg, data=data_dir)
    if cfg.resume is None:
        (run_dir / "config.json").write_text(json.dumps(cfg.to_json(), indent=1))
    dataset = load_dataset(data_dir, skip_corrupt=cfg.skip_corrupt, images=False)
    act_cfg = cfg.act_config
    backbone = load_backbone(
        cfg.encoder_config, weights=cfg.backbone_weights, seed=cfg.backbone_seed
    )
    if cfg.train_backbone:  # raw frames through a backbone trained with the policy: no cache
        rows, n_params, skipped = train_end_to_end(
            dataset=dataset,
            backbone=backbone,
            act_cfg=act_cfg,
            cfg=cfg.train,
            e2e=cfg.e2e,
            run_dir=run_dir,
            calibrate=cfg.backbone_weights is None,
            resume=cfg.resume is not None,
            skip_corrupt=cfg.skip_corrupt,
            log=log,
        )
    else:
        rows, n_params, skipped = train_on_features(
            dataset=dataset,
            backbone=backbone,
            act_cfg=act_cfg,
            cfg=cfg.train,
            run_dir=run_dir,
            cache_dir=cfg.cache_dir,
            resume=cfg.resume is not None,
            skip_corrupt=cfg.skip_corrupt,
            quiet=cfg.quiet,
            log=log,
        )
    return _summary(run_dir, cfg, n_params, skipped, rows)


def _summary(run_dir: Path, cfg: TrainSkillConfig, n_params: int, skipped, rows) -> dict[str, Any]:
    summary = {"run_dir": str(run_dir), "steps": cfg.train.steps, "params": int(n_params)}
    if rows:  # fewer than `steps` when `--train.max-minutes` ran out
        summary["steps_done"] = int(rows[-1]["step"])
    summary["skipped"] = [{"path": path, "reason": why} for path, why in skipped]
    if rows:
        summary["first"] = rows[0]
        summary["last"] = rows[-1]
    return summary


if __name__ == "__main__":
    print(json.dumps(main(parse_args())))
