"""Benchmark the CLIP-ACT skill policy against LeRobot's ACT on the same machine.

    python experiments/bench_skill.py --json                # GPU: full B/16 CLIP + LeRobot-sized ACT
    python experiments/bench_skill.py --json --tiny         # CPU smoke: tiny backbone and policy

    # GPU: the speed options, every combination in one process (4 variants), JSON to --out
    python experiments/bench_skill.py --json --no-lerobot --dtypes bfloat16 --no-train-e2e \
        --encoder-dtype bfloat16 --attention-impls einsum cudnn --feature-pools 1 2 \
        --attention-dropout 0 --out bench_skill_fast.json

Measures, with random weights (no pretrained weights exist here; speed does not depend on them):
- inference latency at batch 1, two cameras of `image_size`^2: the whole jitted step (uint8
  images -> resize -> frozen CLIP B/16 MaskCLIP map -> cross-attention map -> ACT -> denormalised
  chunk + end probabilities), with inputs already on the device and, separately, from numpy
  through `SkillPolicy.__call__` (host transfers included);
- training samples/s on cached features (what `train_skill.py` runs) and end to end (frozen
  backbone forward inside the step), at each `--batch-sizes` (`experiments/skill_steps.py`);
- the same for LeRobot's `ACTPolicy` (`experiments/anchors/lerobot_act.py`), same state / action
  sizes, chunk and cameras; skipped, with the reason, when lerobot cannot be imported.

Speed options (`ACTConfig.attention_impl`, `ACTConfig.feature_pool`): every combination of
`--attention-impls` x `--feature-pools` x `--dtypes` is one variant. The baseline (einsum, pool 1)
keeps the key `ours[<dtype>]`; the others are `ours["<dtype>/<impl>/pool<p>"]`. Each entry
records its `variant`, the full `act_config`, its `image_tokens`, and for a non-einsum impl an
`inference_check`: the largest difference of its action chunk from the einsum variant's of the
same dtype and pool (same params and inputs), the on-card numerical check. A failing variant or
measurement records its error and traceback, and the run goes on. A variant's attention impl also
runs the CLIP image tower's attention (`EncoderConfig.attention_impl`) where the tower's dtype
allows it, unless `--encoder-attention-impl` fixes it. `--dtypes` is the policy's dtype; the
tower's is `--encoder-dtype` (default float32, also under a bfloat16 policy).
The fused impls ("xla", "cudnn") have no attention-weight dropout: their training runs use
`attention_dropout=0` (recorded), unless `--attention-dropout` sets it for every variant. "cudnn"
needs bfloat16 (float32 combinations are skipped, with the reason) and an NVIDIA GPU (on another
backend the script stops at once with an error: use "xla" for CPU smoke runs).
Prints one JSON line and writes `$OUT/bench_skill.json` when `$OUT` is set, and `--out` if given
(partial results as they come: `$OUT/bench_skill.partial.json`, `<out>.partial.json`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
from pathlib import Path
from typing import Annotated, Any, Literal

if not __package__:  # `python experiments/bench_skill.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from experiments.anchors.lerobot_act import bench_lerobot
from experiments.cli import parse
from experiments.skill_steps import train_cached, train_end_to_end
from experiments.timing import error_record, guarded, log, time_calls
from skills.act.backbone import load_backbone
from skills.act.config import ACTConfig, ACTSpec
from skills.act.model import init_act, make_act, token_grid
from skills.act.policy import SkillObservation, SkillPolicy
from skills.data.normalize import NormStats
from skills.encoders import EncoderConfig
from skills.encoders.api import ImageEncoder
from skills.encoders.layers import ATTENTION_IMPLS, check_attention_impl

AttentionImpl = Literal["einsum", "xla", "cudnn"]


@dataclasses.dataclass(frozen=True)
class BenchConfig:
    """Benchmark settings.

    Attributes:
      json: print only the JSON line (progress goes to stderr either way).
      tiny: tiny backbone and policy on small images (CPU smoke test of this script).
      iters: timed calls / steps per measurement.
      warmup: untimed calls first (compilation).
      batch_sizes: training batch sizes.
      state_dim: proprio size (LeRobot's FACTS run: 19).
      action_dim: action size (the WBC command: 11).
      image_size: camera side in pixels (both systems get this size).
      dtypes: compute dtypes of our policy to time ("float32", "bfloat16").
      lerobot: also time LeRobot's ACT.
      lerobot_device: torch device ("cuda" when available, else "cpu").
      train: also time training steps (off: inference only, e.g. to compare XLA flags).
      train_e2e: also time end-to-end training (backbone forward in the step).
      attention_impls: `ACTConfig.attention_impl` values to time ("einsum", "xla", "cudnn").
      feature_pools: `ACTConfig.feature_pool` values to time.
      encoder_dtype: compute dtype of the frozen CLIP image tower (`EncoderConfig.dtype`) for
        every variant (float32 also under a bfloat16 policy, unless set).
      encoder_attention_impl: the CLIP image tower's attention impl for every variant; None: the
        variant's own where the encoder dtype allows it ("cudnn" needs a bfloat16 encoder),
        else "einsum". Each entry records the impl it ran.
      attention_dropout: `ACTConfig.attention_dropout` for every variant; None: the config's
        default for "einsum" (= dropout, 0.1) and 0.0 for the fused impls.
      out: also write the final JSON here (and partial results to `<out>.partial.json`).
    """

    json: bool = False
    tiny: bool = False
    iters: int = 50
    warmup: int = 3
    batch_sizes: tuple[int, ...] = (8, 64)
    state_dim: int = 19
    action_dim: int = 11
    image_size: int = 224
    dtypes: tuple[Literal["float32", "bfloat16"], ...] = ("float32", "bfloat16")
    lerobot: bool = True
    lerobot_device: str | None = None
    train: bool = True
    train_e2e: bool = True
    attention_impls: Annotated[
        tuple[AttentionImpl, ...], tyro.conf.arg(aliases=("--attention-impl",))
    ] = ("einsum",)
    feature_pools: Annotated[tuple[int, ...], tyro.conf.arg(aliases=("--feature-pool",))] = (1,)
    encoder_dtype: Literal["float32", "bfloat16"] = "float32"
    encoder_attention_impl: AttentionImpl | None = None
    attention_dropout: float | None = None
    out: str | None = None

    def __post_init__(self):
        if self.iters < 1 or self.warmup < 0 or not self.batch_sizes:
            raise ValueError("need iters >= 1, warmup >= 0 and at least one batch size")
        impls = (*self.attention_impls, self.encoder_attention_impl or "einsum")
        if not self.attention_impls or any(i not in ATTENTION_IMPLS for i in impls):
            raise ValueError(f"attention impls must be among {ATTENTION_IMPLS}, got {impls}")
        if self.encoder_dtype not in ("float32", "bfloat16"):
            raise ValueError(f"encoder dtype must be float32/bfloat16, got {self.encoder_dtype!r}")
        check_attention_impl(
            self.encoder_attention_impl or "einsum",
            self.encoder_dtype,
            owner="--encoder-attention-impl",
            dtype_owner="--encoder-dtype",
        )
        if not self.feature_pools or min(self.feature_pools) < 1:
            raise ValueError(f"feature pools must be >= 1, got {self.feature_pools}")
        fused = [i for i in self.attention_impls if i != "einsum"]
        if fused and self.train and self.attention_dropout:
            raise ValueError(
                f"attention impls {fused} have no attention-weight dropout: training them needs "
                f"--attention-dropout 0 (got {self.attention_dropout}); leave it unset to use 0 "
                "for the fused impls and the config's default for einsum"
            )

    def variants(self) -> list[tuple[str, str, int]]:
        """(dtype, attention_impl, feature_pool) of every variant, baseline first per dtype."""
        return [
            (dt, impl, p)
            for dt in self.dtypes
            for impl in self.attention_impls
            for p in self.feature_pools
        ]


def variant_name(dtype: str, impl: str, pool: int) -> str:
    """`ours` key of a variant: the dtype alone for the baseline (einsum, pool 1), as before."""
    if (impl, pool) == ("einsum", 1):
        return dtype
    return f"{dtype}/{impl}/pool{pool}"


def _configs(cfg: BenchConfig) -> tuple[EncoderConfig, ACTConfig, int]:
    if cfg.tiny:
        enc = dataclasses.replace(EncoderConfig.smoke("clip"), dtype=cfg.encoder_dtype)
        return enc, ACTConfig.smoke(chunk_size=16, n_action_steps=16), enc.image_size
    enc = dataclasses.replace(
        EncoderConfig.default("clip", cfg.image_size), dtype=cfg.encoder_dtype
    )
    return enc, ACTConfig(), cfg.image_size


def _random_stats(dim: int) -> NormStats:
    return NormStats(mean=np.zeros(dim), std=np.ones(dim), min=-np.ones(dim), max=np.ones(dim))


def _write_json(path: Path, result: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result) + "\n")


def _save_partial(result: dict[str, Any], out: str | None = None) -> None:
    """Write what is measured so far (a run cut off by a time limit keeps it)."""
    if os.environ.get("OUT"):
        _write_json(Path(os.environ["OUT"]) / "bench_skill.partial.json", result)
    if out:
        _write_json(Path(out).with_suffix(".partial.json"), result)


def _variant_config(base: ACTConfig, cfg: BenchConfig, dtype: str, impl: str, pool: int):
    """The variant's ACTConfig: fused impls train with attention_dropout 0 unless it is set."""
    drop = cfg.attention_dropout
    if drop is None and impl != "einsum":
        drop = 0.0
    return dataclasses.replace(
        base, dtype=dtype, attention_impl=impl, feature_pool=pool, attention_dropout=drop
    )


def bench_ours(cfg: BenchConfig, partial: dict[str, Any] | None = None) -> dict[str, Any]:
    enc_cfg, base_act, size = _configs(cfg)
    backbone = load_backbone(enc_cfg, seed=0)
    n_backbone = sum(x.size for x in jax.tree.leaves(backbone.params["visual"]))
    spec = ACTSpec(
        state_dim=cfg.state_dim,
        action_dim=cfg.action_dim,
        feature_dim=backbone.encoder.feature_dim,
        grid=tuple(backbone.encoder.grid),
        text_dim=backbone.text_encoder.embed_dim,
    )
    stats = {"state": _random_stats(cfg.state_dim), "action": _random_stats(cfg.action_dim)}
    rng = np.random.default_rng(0)
    images = tuple(rng.integers(0, 255, (size, size, 3), dtype=np.uint8) for _ in range(2))
    qpos = rng.normal(size=cfg.state_dim).astype(np.float32)
    out: dict[str, Any] = {
        "backbone": f"clip {enc_cfg.variant} MaskCLIP @ {size}px",
        "params_backbone": n_backbone,
    }

    def save():
        if partial is not None:
            partial["ours"] = out
            _save_partial(partial, cfg.out)

    # The same inputs for every variant: on the device for the compiled step, and as numpy.
    text = jnp.asarray(backbone.text_embeddings(["red ball"]))
    dev_images = tuple(jax.device_put(im) for im in images)
    dev_qpos = jax.device_put(qpos)
    obs = SkillObservation({"head": images[0], "wrist": images[1]}, qpos)
    refs: dict[tuple[str, int], tuple[str, np.ndarray]] = {}  # einsum chunk per (dtype, pool)
    for dtype, impl, pool in cfg.variants():
        name = variant_name(dtype, impl, pool)
        enc_impl = cfg.encoder_attention_impl or impl
        if enc_impl == "cudnn" and cfg.encoder_dtype != "bfloat16":
            enc_impl = "einsum"  # cuDNN has no float32 kernel; the policy still runs `impl`
        res: dict[str, Any] = {
            "variant": {
                "dtype": dtype,
                "attention_impl": impl,
                "encoder_dtype": cfg.encoder_dtype,
                "encoder_attention_impl": enc_impl,
                "feature_pool": pool,
            }
        }
        out[name] = res
        if "cudnn" in (impl, enc_impl) and dtype != "bfloat16":
            log(f"ours {name}: skipped (cudnn needs bfloat16)")
            res["skipped"] = "attention_impl 'cudnn' needs bfloat16"
            save()
            continue
        act_cfg = _variant_config(base_act, cfg, dtype, impl, pool)
        res["act_config"] = act_cfg.to_json()
        res["image_tokens"] = len(act_cfg.cameras) * math.prod(token_grid(act_cfg, spec))
        var_backbone = backbone
        if enc_impl != "einsum":
            encoder = ImageEncoder(dataclasses.replace(backbone.cfg, attention_impl=enc_impl))
            var_backbone = dataclasses.replace(backbone, encoder=encoder)
        log(f"ours {name}: inference")
        try:  # one failing variant (e.g. a cuDNN limit) must not cost the others' numbers
            model = make_act(act_cfg, spec)
            params = init_act(model, jax.random.key(0))
            out["params_policy"] = sum(x.size for x in jax.tree.leaves(params))
            policy = SkillPolicy(
                act_cfg=act_cfg, spec=spec, params=params, norm_stats=stats, backbone=var_backbone
            )
            infer = policy._infer  # the policy's own compiled step, timed without host transfers
            args = (params, backbone.params, dev_images, dev_qpos, text)
            res["inference_device"] = time_calls(
                lambda infer=infer, args=args: infer(*args), cfg.iters, cfg.warmup
            )
            res["inference_from_numpy"] = time_calls(
                lambda policy=policy, obs=obs: policy(obs, ["red ball"]), cfg.iters, cfg.warmup
            )
            chunk = np.asarray(infer(*args)[0], np.float32)  # (k, A), same params and inputs
        except Exception as e:
            res["error"] = error_record(e)
            log(f"ours {name}: failed: {res['error']['error']}")
            save()
            continue
        if (impl, enc_impl) == ("einsum", "einsum"):
            refs[(dtype, pool)] = (name, chunk)
        elif (dtype, pool) in refs:  # the numerical check of the other impls, on this card
            ref_name, ref = refs[(dtype, pool)]
            res["inference_check"] = {
                "vs": ref_name,
                "max_abs_diff": float(np.abs(chunk - ref).max()),
                "max_abs": float(np.abs(ref).max()),
            }
        res["train_cached"], res["train_end_to_end"] = {}, {}
        save()
        for b in cfg.batch_sizes if cfg.train else ():
            log(f"ours {name}: train batch {b}")
            res["train_cached"][str(b)] = guarded(
                train_cached, act_cfg, spec, params, b, cfg.iters, cfg.warmup
            )
            save()
            if not cfg.train_e2e:
                continue
            log(f"ours {name}: train batch {b} end to end")
            res["train_end_to_end"][str(b)] = guarded(
                train_end_to_end, act_cfg, spec, params, var_backbone, b, size, cfg.iters,
                cfg.warmup,
            )  # fmt: skip
            save()
    return out


def main(cfg: BenchConfig) -> dict[str, Any]:
    if "cudnn" in (*cfg.attention_impls, cfg.encoder_attention_impl) and (
        jax.default_backend() != "gpu"
    ):
        raise SystemExit(
            f"--attention-impl cudnn needs an NVIDIA GPU (cuDNN fused attention); the backend "
            f"here is {jax.default_backend()!r}. Use --attention-impl xla (same math) on CPU."
        )
    device = jax.devices()[0]
    result: dict[str, Any] = {
        "bench": "skill",
        "tiny": cfg.tiny,
        "jax": jax.__version__,
        "device": f"{device.platform} {getattr(device, 'device_kind', '')}".strip(),
        "state_dim": cfg.state_dim,
        "action_dim": cfg.action_dim,
        "cameras": 2,
        "iters": cfg.iters,
        "bench_config": dataclasses.asdict(cfg),
    }
    if cfg.lerobot:  # first: it compiles nothing, so a time limit never costs its numbers
        try:
            _, act, size = _configs(cfg)
            result["lerobot"] = bench_lerobot(
                act, state_dim=cfg.state_dim, action_dim=cfg.action_dim, image_size=size,
                batch_sizes=cfg.batch_sizes, iters=cfg.iters, warmup=cfg.warmup,
                device=cfg.lerobot_device, match_sizes=cfg.tiny,
            )  # fmt: skip
        except Exception as e:  # report, do not lose our numbers
            result["lerobot"] = error_record(e)
        _save_partial(result, cfg.out)
    result["ours"] = bench_ours(cfg, result)
    le = result.get("lerobot", {})
    if "inference" in le:
        ours32 = result["ours"].get("float32", {})
        ratios = {}
        if "inference_device" in ours32:
            ratios = {
                k.replace("speedup", "speedup_fp32"): v for k, v in _ratios(ours32, le).items()
            }
        result["ratios"] = ratios
        result["ratios_by_variant"] = {
            name: _ratios(res, le)
            for name, res in result["ours"].items()
            if isinstance(res, dict) and "inference_device" in res
        }
    return result


def _ratios(ours: dict[str, Any], le: dict[str, Any]) -> dict[str, float]:
    """Our speed over LeRobot's (same card): inference latency, training samples/s per batch."""
    ratios = {
        "inference_speedup": le["inference"]["median_ms"] / ours["inference_device"]["median_ms"]
    }
    for b, r in le["train"].items():
        for kind, key in (("cached", "train_cached"), ("e2e", "train_end_to_end")):
            if "samples_per_s" in ours[key].get(b, {}):  # absent: --no-train(-e2e), or failed
                ratios[f"train_{kind}_speedup_b{b}"] = (
                    ours[key][b]["samples_per_s"] / r["samples_per_s"]
                )
    return ratios


def parse_args(argv: list[str] | None = None) -> BenchConfig:
    """The CLI over `BenchConfig`; `--tiny` also caps iters, warmup and batch sizes."""
    cfg = parse(BenchConfig, argv, description=__doc__)
    if cfg.tiny:
        cfg = dataclasses.replace(
            cfg,
            iters=min(cfg.iters, 5),
            warmup=min(cfg.warmup, 1),
            batch_sizes=tuple(b for b in cfg.batch_sizes if b <= 8) or (8,),
        )
    return cfg


if __name__ == "__main__":
    cfg = parse_args()
    result = main(cfg)
    line = json.dumps(result)
    print(line if cfg.json else json.dumps(result, indent=1))
    paths = [Path(os.environ["OUT"]) / "bench_skill.json"] if os.environ.get("OUT") else []
    paths += [Path(cfg.out)] if cfg.out else []
    for path in paths:
        _write_json(path, result)
        log(f"wrote {path}")
