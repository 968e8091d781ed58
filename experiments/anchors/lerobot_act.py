"""The skill policy's anchor: LeRobot's PyTorch `ACTPolicy`, timed as bench_skill.py times ours.

Needs `lerobot` (0.6.1) with torch and torchvision (imported lazily); without them `bench_lerobot`
returns the reason it skipped. Random weights (`pretrained_backbone_weights=None`): speed does not
depend on them.
"""

from __future__ import annotations

import time
from typing import Any

from experiments.timing import latency_stats, log
from skills.act.config import ACTConfig

# LeRobot `ACTConfig` field -> ours, for the model sizes `match_sizes` copies.
SIZE_FIELDS = {
    "dim_model": "d_model",
    "n_heads": "n_heads",
    "dim_feedforward": "dim_feedforward",
    "n_encoder_layers": "n_encoder_layers",
    "n_vae_encoder_layers": "n_vae_encoder_layers",
    "latent_dim": "latent_dim",
}


def bench_lerobot(
    act: ACTConfig,
    *,
    state_dim: int,
    action_dim: int,
    image_size: int,
    batch_sizes: tuple[int, ...],
    iters: int,
    warmup: int,
    device: str | None = None,
    match_sizes: bool = False,
) -> dict[str, Any]:
    """LeRobot's `ACTPolicy` (ResNet-18, fp32, eager) with our sizes: `predict_action_chunk` at
    batch 1 and a full AdamW step (forward, backward, clip, step) at each of `batch_sizes`.

    Args:
      act: our policy config; its chunk length (and with `match_sizes` its transformer sizes,
        for a tiny CPU run) carry over.
      state_dim, action_dim: proprio and action sizes.
      image_size: side of the two square cameras [px].
      batch_sizes: training batch sizes.
      iters, warmup: timed and untimed calls per measurement.
      device: torch device (None: "cuda" when available, else "cpu").
      match_sizes: copy `act`'s model sizes (else LeRobot's defaults).

    Returns:
      {"version", "device", "params", "inference": latency stats, "train": {batch: step_ms,
      samples_per_s}}, or {"skipped": reason} when lerobot cannot be imported.
    """
    try:
        import torch
        from lerobot.configs.types import FeatureType, PolicyFeature
        from lerobot.policies.act.configuration_act import ACTConfig as LeACTConfig
        from lerobot.policies.act.modeling_act import ACTPolicy
    except Exception as e:  # ImportError, or torchvision / lerobot import-time failures
        return {
            "skipped": f"lerobot not importable ({type(e).__name__}: {e}); install lerobot "
            "0.6.1 and its no-deps companions (see FACTS.md)"
        }
    import lerobot

    device = device or ("cuda" if torch.cuda.is_available() else "cpu")
    cams = ("observation.images.head", "observation.images.wrist")
    extra = {le: getattr(act, ours) for le, ours in SIZE_FIELDS.items()} if match_sizes else {}
    le_cfg = LeACTConfig(
        input_features={
            "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(state_dim,)),
            **{
                c: PolicyFeature(type=FeatureType.VISUAL, shape=(3, image_size, image_size))
                for c in cams
            },
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,))},
        pretrained_backbone_weights=None,
        chunk_size=act.chunk_size,
        n_action_steps=act.n_action_steps,
        device=device,
        **extra,
    )
    policy = ACTPolicy(le_cfg).to(device)
    n_params = sum(p.numel() for p in policy.parameters())

    def sync():
        if device.startswith("cuda"):
            torch.cuda.synchronize()

    def obs(b):
        return {
            "observation.state": torch.randn(b, state_dim, device=device),
            **{c: torch.rand(b, 3, image_size, image_size, device=device) for c in cams},
        }

    res: dict[str, Any] = {"version": lerobot.__version__, "device": device, "params": n_params}
    log("lerobot: inference")
    policy.eval()
    batch1 = obs(1)
    with torch.no_grad():
        for _ in range(warmup):
            policy.predict_action_chunk(batch1)
        sync()
        times = []
        for _ in range(iters):
            t = time.perf_counter()
            policy.predict_action_chunk(batch1)
            sync()
            times.append(time.perf_counter() - t)
    res["inference"] = latency_stats(times)

    policy.train()
    opt = torch.optim.AdamW(policy.get_optim_params(), lr=1e-5, weight_decay=1e-4)
    res["train"] = {}
    for b in batch_sizes:
        log(f"lerobot: train batch {b}")
        batch = obs(b)
        batch["action"] = torch.randn(b, act.chunk_size, action_dim, device=device)
        batch["action_is_pad"] = torch.zeros(b, act.chunk_size, dtype=torch.bool, device=device)

        def step(batch=batch):
            loss, _ = policy.forward(batch)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
            opt.step()
            opt.zero_grad(set_to_none=True)

        for _ in range(warmup):
            step()
        sync()
        t = time.perf_counter()
        for _ in range(iters):
            step()
        sync()
        dt = (time.perf_counter() - t) / iters
        res["train"][str(b)] = {"step_ms": dt * 1e3, "samples_per_s": b / dt}
    return res
