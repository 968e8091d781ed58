"""Checkpoint conversion: upstream PyTorch state dicts -> this package's Flax params trees.

Each layout is a list of `rules.Rule`s ("this upstream key, transformed, goes to this params
path"); `rules.apply_rules` applies them and names missing, unexpected or ill-shaped keys in a
`CheckpointMismatchError`. Layouts:

- `clip_openai`: OpenAI CLIP (`ViT-B-16.pt`, TorchScript or plain) and open_clip checkpoints
  (`open_clip_pytorch_model.bin` / `open_clip_model.safetensors`; same key names).
- `clip_hf`: `transformers.CLIPModel` (`model.safetensors` / `pytorch_model.bin`).
- `resnet_torchvision`: `torchvision.models.resnet18` (`resnet18-f37072fd.pth`).
- `resnet_hf`: `transformers.ResNetModel` / `ResNetForImageClassification` (microsoft/resnet-18).
- `dinov2_hub`: torch hub `dinov2_vits14` / `dinov2_vitb14` (`dinov2_vits14_pretrain.pth`).
- `dinov2_hf`: `transformers.Dinov2Model` (facebook/dinov2-small, -base).
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from skills.encoders.rules import (
    Rule,
    StateDict,
    apply_rules,
    conv_t,
    dense_rules,
    fused_chunk,
    layernorm_rules,
    linear_t,
    squeeze_leading,
)

# ----------------------------------------------------------------------------------------- CLIP


def _openai_tower(prefix: str, dst: tuple[str, ...], layers: int) -> list[Rule]:
    """Rules of one OpenAI-layout transformer (`{prefix}resblocks.i.*`)."""
    rules: list[Rule] = []
    for i in range(layers):
        s = f"{prefix}resblocks.{i}."
        d = (*dst, "transformer", f"blocks_{i}")
        rules += layernorm_rules(s + "ln_1", (*d, "ln1")) + layernorm_rules(s + "ln_2", (*d, "ln2"))
        for j, name in enumerate(("q", "k", "v")):
            rules.append(
                Rule(
                    s + "attn.in_proj_weight",
                    (*d, "attn", name, "kernel"),
                    fused_chunk(j, then=linear_t),
                )
            )
            rules.append(Rule(s + "attn.in_proj_bias", (*d, "attn", name, "bias"), fused_chunk(j)))
        rules += dense_rules(s + "attn.out_proj", (*d, "attn", "out"))
        rules += dense_rules(s + "mlp.c_fc", (*d, "mlp", "fc1"))
        rules += dense_rules(s + "mlp.c_proj", (*d, "mlp", "fc2"))
    return rules


def clip_openai_rules(vision_layers: int, text_layers: int) -> list[Rule]:
    """Rules for OpenAI CLIP / open_clip ViT state dicts (`visual.*` + top-level text keys)."""
    v = ("visual",)
    t = ("text",)
    rules = [
        Rule("visual.conv1.weight", (*v, "conv1", "kernel"), conv_t),
        Rule("visual.class_embedding", (*v, "class_embedding")),
        Rule("visual.positional_embedding", (*v, "positional_embedding")),
        *layernorm_rules("visual.ln_pre", (*v, "ln_pre")),
        *_openai_tower("visual.transformer.", v, vision_layers),
        *layernorm_rules("visual.ln_post", (*v, "ln_post")),
        Rule("visual.proj", (*v, "proj")),
        Rule("token_embedding.weight", (*t, "token_embedding", "embedding")),
        Rule("positional_embedding", (*t, "positional_embedding")),
        *_openai_tower("transformer.", t, text_layers),
        *layernorm_rules("ln_final", (*t, "ln_final")),
        Rule("text_projection", (*t, "text_projection")),
        Rule("logit_scale", ("logit_scale",)),
    ]
    return rules


# TorchScript archives carry these as tensors; open_clip keeps a causal `attn_mask` buffer.
CLIP_OPENAI_IGNORE = ("input_resolution", "context_length", "vocab_size", r"(.*\.)?attn_mask")


def _hf_tower(prefix: str, dst: tuple[str, ...], layers: int) -> list[Rule]:
    """Rules of one HF CLIP encoder (`{prefix}encoder.layers.i.*`)."""
    rules: list[Rule] = []
    for i in range(layers):
        s = f"{prefix}encoder.layers.{i}."
        d = (*dst, "transformer", f"blocks_{i}")
        rules += layernorm_rules(s + "layer_norm1", (*d, "ln1")) + layernorm_rules(
            s + "layer_norm2", (*d, "ln2")
        )
        for name in ("q", "k", "v"):
            rules += dense_rules(s + f"self_attn.{name}_proj", (*d, "attn", name))
        rules += dense_rules(s + "self_attn.out_proj", (*d, "attn", "out"))
        rules += dense_rules(s + "mlp.fc1", (*d, "mlp", "fc1"))
        rules += dense_rules(s + "mlp.fc2", (*d, "mlp", "fc2"))
    return rules


def clip_hf_rules(vision_layers: int, text_layers: int) -> list[Rule]:
    """Rules for `transformers.CLIPModel` state dicts."""
    v = ("visual",)
    t = ("text",)
    vm, tm = "vision_model.", "text_model."
    return [
        Rule(vm + "embeddings.patch_embedding.weight", (*v, "conv1", "kernel"), conv_t),
        Rule(vm + "embeddings.class_embedding", (*v, "class_embedding")),
        Rule(vm + "embeddings.position_embedding.weight", (*v, "positional_embedding")),
        *layernorm_rules(vm + "pre_layrnorm", (*v, "ln_pre")),  # sic: HF's spelling
        *_hf_tower(vm, v, vision_layers),
        *layernorm_rules(vm + "post_layernorm", (*v, "ln_post")),
        Rule("visual_projection.weight", (*v, "proj"), linear_t),
        Rule(tm + "embeddings.token_embedding.weight", (*t, "token_embedding", "embedding")),
        Rule(tm + "embeddings.position_embedding.weight", (*t, "positional_embedding")),
        *_hf_tower(tm, t, text_layers),
        *layernorm_rules(tm + "final_layer_norm", (*t, "ln_final")),
        Rule("text_projection.weight", (*t, "text_projection"), linear_t),
        Rule("logit_scale", ("logit_scale",)),
    ]


CLIP_HF_IGNORE = (r".*position_ids",)


# --------------------------------------------------------------------------------------- ResNet


def _bn(src: str, dst: tuple[str, ...], names: tuple[str, str, str, str]) -> list[Rule]:
    """BatchNorm weight, bias, running mean, running var -> FrozenBatchNorm params."""
    return [
        Rule(f"{src}.{n}", (*dst, d))
        for n, d in zip(names, ("scale", "bias", "mean", "var"), strict=True)
    ]


_TORCH_BN = ("weight", "bias", "running_mean", "running_var")


def _has_shortcut(stem: int, widths: tuple[int, ...], stage: int, block: int) -> bool:
    in_width = (stem if stage == 0 else widths[stage - 1]) if block == 0 else widths[stage]
    return block == 0 and (stage > 0 or in_width != widths[stage])


def resnet_torchvision_rules(
    stem: int, widths: tuple[int, ...], depths: tuple[int, ...]
) -> list[Rule]:
    """Rules for `torchvision.models.resnet18` state dicts (the `fc` classifier is dropped)."""
    rules = [Rule("conv1.weight", ("conv1", "kernel"), conv_t), *_bn("bn1", ("bn1",), _TORCH_BN)]
    for s, depth in enumerate(depths):
        for b in range(depth):
            src, dst = f"layer{s + 1}.{b}", (f"layer{s + 1}_{b}",)
            for j in (1, 2):
                rules.append(Rule(f"{src}.conv{j}.weight", (*dst, f"conv{j}", "kernel"), conv_t))
                rules += _bn(f"{src}.bn{j}", (*dst, f"bn{j}"), _TORCH_BN)
            if _has_shortcut(stem, widths, s, b):
                rules.append(
                    Rule(f"{src}.downsample.0.weight", (*dst, "down_conv", "kernel"), conv_t)
                )
                rules += _bn(f"{src}.downsample.1", (*dst, "down_bn"), _TORCH_BN)
    return rules


RESNET_TORCHVISION_IGNORE = (r".*num_batches_tracked", r"fc\.(weight|bias)")


def resnet_hf_rules(stem: int, widths: tuple[int, ...], depths: tuple[int, ...]) -> list[Rule]:
    """Rules for `transformers.ResNetModel` (basic layers) state dicts."""
    e = "embedder.embedder"
    rules = [
        Rule(f"{e}.convolution.weight", ("conv1", "kernel"), conv_t),
        *_bn(f"{e}.normalization", ("bn1",), _TORCH_BN),
    ]
    for s, depth in enumerate(depths):
        for b in range(depth):
            src, dst = f"encoder.stages.{s}.layers.{b}", (f"layer{s + 1}_{b}",)
            for j in (0, 1):
                rules.append(
                    Rule(
                        f"{src}.layer.{j}.convolution.weight",
                        (*dst, f"conv{j + 1}", "kernel"),
                        conv_t,
                    )
                )
                rules += _bn(f"{src}.layer.{j}.normalization", (*dst, f"bn{j + 1}"), _TORCH_BN)
            if _has_shortcut(stem, widths, s, b):
                rules.append(
                    Rule(
                        f"{src}.shortcut.convolution.weight", (*dst, "down_conv", "kernel"), conv_t
                    )
                )
                rules += _bn(f"{src}.shortcut.normalization", (*dst, "down_bn"), _TORCH_BN)
    return rules


RESNET_HF_IGNORE = (r".*num_batches_tracked", r"classifier\..*")


# --------------------------------------------------------------------------------------- DINOv2


def _block_rules_dinov2_hub(i: int) -> list[Rule]:
    s, d = f"blocks.{i}.", ("transformer", f"blocks_{i}")
    rules = layernorm_rules(s + "norm1", (*d, "ln1")) + layernorm_rules(s + "norm2", (*d, "ln2"))
    for j, name in enumerate(("q", "k", "v")):
        rules.append(
            Rule(s + "attn.qkv.weight", (*d, "attn", name, "kernel"), fused_chunk(j, then=linear_t))
        )
        rules.append(Rule(s + "attn.qkv.bias", (*d, "attn", name, "bias"), fused_chunk(j)))
    rules += dense_rules(s + "attn.proj", (*d, "attn", "out"))
    rules += dense_rules(s + "mlp.fc1", (*d, "mlp", "fc1")) + dense_rules(
        s + "mlp.fc2", (*d, "mlp", "fc2")
    )
    rules += [Rule(s + "ls1.gamma", (*d, "ls1")), Rule(s + "ls2.gamma", (*d, "ls2"))]
    return rules


def dinov2_hub_rules(layers: int) -> list[Rule]:
    """Rules for torch hub `dinov2_vit*14` state dicts (`blocks.i.*`, chunked blocks unfolded)."""
    rules = [
        Rule("patch_embed.proj.weight", ("patch_embed", "kernel"), conv_t),
        Rule("patch_embed.proj.bias", ("patch_embed", "bias")),
        Rule("cls_token", ("cls_token",), squeeze_leading),
        Rule("pos_embed", ("pos_embed",), squeeze_leading),
        *layernorm_rules("norm", ("norm",)),
    ]
    for i in range(layers):
        rules += _block_rules_dinov2_hub(i)
    return rules


DINOV2_HUB_IGNORE = ("mask_token",)


def unchunk_dinov2_hub(sd: StateDict) -> dict[str, np.ndarray]:
    """`blocks.<chunk>.<i>.*` (training checkpoints with block_chunks > 0) -> `blocks.<i>.*`."""
    pat = re.compile(r"^blocks\.\d+\.(\d+)\.")
    if not any(pat.match(k) for k in sd):
        return dict(sd)
    return {pat.sub(r"blocks.\1.", k): v for k, v in sd.items()}


def dinov2_hf_rules(layers: int) -> list[Rule]:
    """Rules for `transformers.Dinov2Model` state dicts."""
    rules = [
        Rule("embeddings.patch_embeddings.projection.weight", ("patch_embed", "kernel"), conv_t),
        Rule("embeddings.patch_embeddings.projection.bias", ("patch_embed", "bias")),
        Rule("embeddings.cls_token", ("cls_token",), squeeze_leading),
        Rule("embeddings.position_embeddings", ("pos_embed",), squeeze_leading),
        *layernorm_rules("layernorm", ("norm",)),
    ]
    for i in range(layers):
        s, d = f"encoder.layer.{i}.", ("transformer", f"blocks_{i}")
        rules += layernorm_rules(s + "norm1", (*d, "ln1")) + layernorm_rules(
            s + "norm2", (*d, "ln2")
        )
        for src, name in (("query", "q"), ("key", "k"), ("value", "v")):
            rules += dense_rules(s + f"attention.attention.{src}", (*d, "attn", name))
        rules += dense_rules(s + "attention.output.dense", (*d, "attn", "out"))
        rules += dense_rules(s + "mlp.fc1", (*d, "mlp", "fc1")) + dense_rules(
            s + "mlp.fc2", (*d, "mlp", "fc2")
        )
        rules += [
            Rule(s + "layer_scale1.lambda1", (*d, "ls1")),
            Rule(s + "layer_scale2.lambda1", (*d, "ls2")),
        ]
    return rules


DINOV2_HF_IGNORE = ("embeddings.mask_token",)

# transformers >= 5 names the attention projections q/k/v/o_proj in memory (`state_dict()` of a
# live model); files on the hub keep the original names. Both are accepted.
_DINOV2_HF_V5 = {
    ".attention.q_proj.": ".attention.attention.query.",
    ".attention.k_proj.": ".attention.attention.key.",
    ".attention.v_proj.": ".attention.attention.value.",
    ".attention.o_proj.": ".attention.output.dense.",
}


def rename_dinov2_hf_v5(sd: StateDict) -> dict[str, np.ndarray]:
    """transformers-5 in-memory Dinov2 attention names -> the names of released checkpoints."""
    out = {}
    for k, v in sd.items():
        for new, old in _DINOV2_HF_V5.items():
            k = k.replace(new, old)
        out[k] = v
    return out


# ------------------------------------------------------------------------------------- dispatch


def convert_layout(layout: str, sd: StateDict, spec: Any) -> dict[str, Any]:
    """Converts a state dict of a named layout for the sizes in `spec`.

    Args:
      layout: one of the layouts in the module docstring (`checkpoints.detect_layout`).
      sd: upstream state dict (numpy), with any wrapper prefix removed.
      spec: `ClipSpec`, `ResNetSpec` or `Dinov2Spec` of the target model.

    Returns:
      Params tree as nested dicts of float32 numpy arrays.
    """
    if layout == "clip_openai":
        rules, ignore = clip_openai_rules(spec.layers, spec.text_layers), CLIP_OPENAI_IGNORE
    elif layout == "clip_hf":
        rules, ignore = clip_hf_rules(spec.layers, spec.text_layers), CLIP_HF_IGNORE
    elif layout == "resnet_torchvision":
        rules = resnet_torchvision_rules(spec.stem, spec.widths, spec.depths)
        ignore = RESNET_TORCHVISION_IGNORE
    elif layout == "resnet_hf":
        rules, ignore = resnet_hf_rules(spec.stem, spec.widths, spec.depths), RESNET_HF_IGNORE
    elif layout == "dinov2_hub":
        sd = unchunk_dinov2_hub(sd)
        rules, ignore = dinov2_hub_rules(spec.layers), DINOV2_HUB_IGNORE
    elif layout == "dinov2_hf":
        sd = rename_dinov2_hf_v5(sd)
        rules, ignore = dinov2_hf_rules(spec.layers), DINOV2_HF_IGNORE
    else:
        raise ValueError(f"unknown layout {layout!r}")
    return apply_rules(sd, rules, ignore, layout)
