"""A trained CLIP-ACT skill -> a runtime artifact (`runtime.write_artifact`), the skill ABI of
`runtime.skill`: `chunk` (camera images, proprio, text embeddings -> action chunk, end
probabilities) and `text` (CLIP tokens -> embedding), plus the tokenizer's merges file.

`chunk` traces the deployed step of `SkillPolicy` (`skills.act.policy.make_infer_fn`) batched:
resize -> backbone -> float16 features (as the trainer's feature cache stored them; float32 for a
backbone trained end to end, whose trained params are the artifact's image weights) ->
ACT with latent 0 -> denormalised actions and sigmoid end probabilities, with the state and action
normalisation inside, so deploy runs no feature or normalisation code. The one step done outside
is `runtime.policy.camera_input` (uint8 / 255, the cameras' declared mean 0 and std 1: the
backbone's own mean/std are applied inside, where training applied them). Policy, backbone and
normalisation arrays are the `params` argument (safetensors), not constants, so the StableHLO
stays small.

The `proprio` input is the policy state, not the raw qpos: for our robot
`envs.robot.proprio_from_qpos` (gravity, joint angles, gripper; no world pose), which the runtime
builds from a driver's `RobotState` (`runtime.skill.proprio_from_state`). `skill.json`
(`runtime.skill.SKILL_FILE`) records that kind and the rate the skill acts at (the training data's
fps). The golden pairs are recorded frames run through the training-time `SkillPolicy`, so every
load re-checks parity with the trained model, not only with the exporter's own trace.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import traverse_util
from jax import export

from runtime.artifact import (
    ArtifactFields,
    config_hash,
    export_function,
    full_precision,
    write_artifact,
)
from runtime.manifest import CameraSpec, Manifest
from runtime.policy import camera_input
from runtime.skill import (
    ACTIONS,
    CHUNK_FN,
    END_PROB,
    IMAGE_PREFIX,
    PROPRIO,
    SKILL_FILE,
    TEXT_EMB,
    TEXT_FN,
    TOKENS,
)
from runtime.tokenizer import VOCAB_FILE
from skills.act.features import resize_unit
from skills.act.model import PolicyInputs
from skills.act.policy import SkillPolicy, feature_dtype
from skills.data.proprio import episode_state, is_privileged
from skills.encoders.tokenizer import DEFAULT_BPE_PATH

PLATFORMS = ("cpu", "cuda")
# The loader re-checks the golden pairs on the platform it loads for, which may not be the one
# they were recorded on: bf16 policies round every matmul to 8 mantissa bits, so a re-check on
# another backend allows bf16-sized errors; float32 policies keep the 1e-5 parity bar.
TOLERANCE = {"float32": 1e-5, "bfloat16": 2e-2}


def flatten(tree: Mapping[str, Any], prefix: str) -> dict[str, np.ndarray]:
    """Nested params -> {"prefix/a/b": array}: safetensors stores flat names."""
    flat = traverse_util.flatten_dict(dict(tree), sep="/")
    return {f"{prefix}/{k}": np.asarray(v) for k, v in flat.items()}


def unflatten(flat: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """Inverse of `flatten` for the entries under `prefix`."""
    cut = len(prefix) + 1
    inner = {k[cut:]: v for k, v in flat.items() if k.startswith(prefix + "/")}
    return traverse_util.unflatten_dict(inner, sep="/")


def _image_params(policy: SkillPolicy) -> dict[str, Any]:
    """The backbone params the image encoder reads (CLIP: the visual tower, not the text one)."""
    p = policy.backbone.params
    return {"visual": p["visual"]} if policy.backbone.cfg.backbone == "clip" else dict(p)


def chunk_weights(policy: SkillPolicy) -> dict[str, np.ndarray]:
    stats = policy.norm_stats
    norm = {
        "norm/state_mean": stats["state"].mean,
        "norm/state_std": stats["state"].std,
        "norm/action_mean": stats["action"].mean,
        "norm/action_std": stats["action"].std,
    }
    return {**flatten(policy.params, "policy"), **flatten(_image_params(policy), "image"), **norm}


def make_chunk_fn(policy: SkillPolicy):
    """`f(params, inputs) -> {actions (B, k, A), end_prob (B, k)}` of the skill ABI."""
    encoder, model, cameras = policy.backbone.encoder, policy.model, policy.cfg.cameras
    size = encoder.cfg.image_size
    use_text = policy.cfg.cross_attention
    feats_dtype = feature_dtype(policy.backbone)

    def features(enc_params, images):  # (B, H, W, 3) in [0, 1] -> (B, h, w, C)
        return encoder(enc_params, resize_unit(images, size))  # as `SkillPolicy` does

    def chunk(params, inputs):
        enc_params = unflatten(params, "image")
        images = [inputs[IMAGE_PREFIX + c] for c in cameras]
        batch = images[0].shape[0]
        if len({im.shape for im in images}) == 1:  # one backbone call, cameras major as in policy
            feats = features(enc_params, jnp.concatenate(images))
            feats = feats.reshape((len(cameras), batch, *feats.shape[1:])).swapaxes(0, 1)
        else:
            feats = jnp.stack([features(enc_params, im) for im in images], axis=1)
        state = (inputs[PROPRIO] - params["norm/state_mean"]) / params["norm/state_std"]
        model_in = PolicyInputs(
            state=state,
            features=feats.astype(feats_dtype),  # as training saw them (`feature_dtype`)
            text_emb=inputs[TEXT_EMB] if use_text else None,
        )
        out, _ = model.apply({"params": unflatten(params, "policy")}, model_in, train=False)
        actions = out.actions * params["norm/action_std"] + params["norm/action_mean"]
        return {ACTIONS: actions, END_PROB: jax.nn.sigmoid(out.end_logits)}

    return chunk


def make_text_fn(policy: SkillPolicy):
    """`f(params, {tokens (B, L)}) -> {text_emb (B, D)}`: the CLIP text tower."""
    text_encoder = policy.backbone.text_encoder

    def text(params, inputs):
        return {TEXT_EMB: text_encoder(unflatten(params, "text"), inputs[TOKENS])}

    return text


def _specs(arrays: Mapping[str, np.ndarray], batch=None) -> dict[str, jax.ShapeDtypeStruct]:
    """Shape structs; with `batch`, the leading dim of every array becomes that symbol."""
    lead = (lambda s: (batch, *s[1:])) if batch is not None else (lambda s: s)
    return {k: jax.ShapeDtypeStruct(lead(v.shape), v.dtype) for k, v in arrays.items()}


def export_fn(fn, weights, example_inputs, platforms=PLATFORMS) -> export.Exported:
    """`jax.export` of `fn(params, inputs)` with a symbolic batch dimension "B"."""
    (b,) = export.symbolic_shape("B")
    return export_function(fn, platforms, _specs(weights), _specs(example_inputs, b))


@dataclasses.dataclass(frozen=True, eq=False)
class Frames:
    """Recorded frames for the golden pairs: images camera -> (T, H, W, 3) uint8, qpos (T, nq) the
    full recorded qpos (the policy's observation; the artifact's `proprio` is derived from it)."""

    images: Mapping[str, np.ndarray]
    qpos: np.ndarray
    texts: tuple[str, ...]


def camera_specs(policy: SkillPolicy, frames: Frames) -> tuple[CameraSpec, ...]:
    """The policy's cameras at the recorded resolution; mean 0, std 1: the artifact takes
    uint8 / 255 and applies the backbone's own normalisation inside, as training did."""
    return tuple(
        CameraSpec(c, *map(int, frames.images[c].shape[1:3]), mean=(0.0,) * 3, std=(1.0,) * 3)
        for c in policy.cfg.cameras
    )


def chunk_golden(
    policy: SkillPolicy, frames: Frames, cameras: Sequence[CameraSpec]
) -> tuple[dict, dict]:
    """(inputs, outputs) of `chunk` on every frame: inputs as deploy builds them
    (`camera_input`), outputs from the training-time policy."""
    n = frames.qpos.shape[0]
    outs = [
        policy(
            {"images": {c.name: frames.images[c.name][t] for c in cameras}, "qpos": frames.qpos[t]},
            list(frames.texts),
        )
        for t in range(n)
    ]
    inputs = {
        IMAGE_PREFIX + c.name: np.concatenate([camera_input(im, c) for im in frames.images[c.name]])
        for c in cameras
    }
    inputs[PROPRIO] = episode_state(frames.qpos, policy.spec.proprio)  # (T, S)
    if policy.cfg.cross_attention:
        emb = policy._texts(list(frames.texts))  # the policy's rule: first n_texts, last repeated
        inputs[TEXT_EMB] = np.repeat(emb[None].astype(np.float32), n, axis=0)
    outputs = {ACTIONS: np.stack([a for a, _ in outs]), END_PROB: np.stack([e for _, e in outs])}
    return inputs, outputs


REPO = Path(__file__).resolve().parents[1]


def git_commit(repo: Path = REPO) -> str:
    """HEAD of the repo the exporter runs from ("unknown" outside a git checkout)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out.stdout.strip()


def skill_config(policy: SkillPolicy) -> dict[str, Any]:
    """What the manifest's config hash covers: the policy, its data spec, backbone and stats."""
    return {
        "act": policy.cfg.to_json(),
        "spec": policy.spec.to_json(),
        "encoder": policy.backbone.encoder_json(),
        "backbone": policy.backbone.info(),
        "norm_stats": {k: v.to_json() for k, v in policy.norm_stats.items()},
        "fps": policy.fps,
    }


def skill_info(policy: SkillPolicy) -> dict[str, Any]:
    """`SKILL_FILE`'s content: the proprio kind and sizes, and the rate the skill acts at."""
    return {
        "proprio": policy.spec.proprio,
        "qpos_dim": policy.spec.qpos_dim,
        "state_dim": policy.spec.state_dim,
        "fps": policy.fps,
    }


@full_precision
def export_skill(
    policy: SkillPolicy,
    out_dir: str | Path,
    frames: Frames,
    *,
    name: str = "skill",
    platforms: tuple[str, ...] = PLATFORMS,
    commit: str | None = None,
) -> Manifest:
    """Export `policy` into `out_dir`; the golden pairs are `frames` (recorded episode frames,
    whose resolution becomes the cameras' declared resolution).

    Raises:
      ValueError: a policy of a "privileged" proprio (it reads the simulator's object position,
        which no robot measures).
    """
    if is_privileged(policy.spec.proprio):
        raise ValueError(
            f"export_skill: the policy's proprio is {policy.spec.proprio!r} (it reads the "
            "target's position from the simulator, skills.data.privileged); it cannot deploy"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = policy.cfg
    cameras = camera_specs(policy, frames)
    g_in, g_out = chunk_golden(policy, frames, cameras)
    weights = {CHUNK_FN: chunk_weights(policy)}
    exported = {CHUNK_FN: export_fn(make_chunk_fn(policy), weights[CHUNK_FN], g_in, platforms)}
    golden = {CHUNK_FN: (g_in, g_out)}
    (out / SKILL_FILE).write_text(json.dumps(skill_info(policy), indent=1))
    extra: tuple[str, ...] = (SKILL_FILE,)
    if policy.backbone.text_encoder is not None:
        weights[TEXT_FN] = flatten({"text": policy.backbone.params["text"]}, "text")
        words = sorted(set(frames.texts)) or ["object"]
        tokens = policy.backbone.text_encoder.tokenize(words)
        t_in = {TOKENS: tokens}
        t_out = {TEXT_EMB: policy.backbone.text_embeddings(words)}
        exported[TEXT_FN] = export_fn(make_text_fn(policy), weights[TEXT_FN], t_in, platforms)
        golden[TEXT_FN] = (t_in, t_out)
        shutil.copyfile(DEFAULT_BPE_PATH, out / VOCAB_FILE)
        notice = DEFAULT_BPE_PATH.parent / "NOTICE"  # the merges file's MIT licence travels along
        shutil.copyfile(notice, out / "NOTICE.tokenizer")
        extra += (VOCAB_FILE, "NOTICE.tokenizer")
    tol = TOLERANCE[
        "bfloat16" if "bfloat16" in (cfg.dtype, policy.backbone.cfg.dtype) else "float32"
    ]
    fields = ArtifactFields(
        kind="skill",
        name=name,
        git_commit=commit or git_commit(),
        config_hash=config_hash(skill_config(policy)),
        entry=CHUNK_FN,
        cameras=cameras,
        chunking=cfg.chunk_spec(),
        golden_atol=tol,
        golden_rtol=tol,
        extra_files=extra,
    )
    return write_artifact(out, exported, weights, fields, golden)


def episode_frames(path: str | Path, cameras: Sequence[str], frames: Sequence[int]) -> Frames:
    """`Frames` of chosen time steps of a recorded episode file, with its task texts."""
    from skills.data.episodes import read_episode

    ep = read_episode(path)
    idx = np.asarray(list(frames))
    return Frames(
        images={c: np.asarray(ep.images[c])[idx] for c in cameras},
        qpos=np.asarray(ep.qpos, np.float32)[idx],
        texts=tuple(ep.task_texts),
    )


GOLDEN_FRAMES_FILE = "golden_frames.npz"


def save_frames(path: str | Path, frames: Frames) -> None:
    """`Frames` as one compressed npz (a shipped skill's golden inputs: a few recorded frames,
    so its export needs no dataset on a fresh checkout)."""
    arrays = {f"image/{c}": np.asarray(v, np.uint8) for c, v in frames.images.items()}
    np.savez_compressed(path, qpos=np.asarray(frames.qpos, np.float32),
                        texts=np.asarray(frames.texts, dtype=str), **arrays)  # fmt: skip


def load_frames(path: str | Path) -> Frames:
    """The `Frames` of `save_frames`; a file without qpos, texts or images is named in the error."""
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in ("qpos", "texts") if k not in z.files]
        images = {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith("image/")}
        if missing or not images:
            raise ValueError(f"{path}: not a golden-frames file (missing {missing or ['image/*']})")
        return Frames(images=images, qpos=z["qpos"], texts=tuple(str(t) for t in z["texts"]))
