"""Skill checkpoints: policy params (+ optimizer state) and the JSON that rebuilds the policy.

An orbax `CheckpointManager` folder (`<run>/checkpoints/<step>/`) with two items:
- `state`: {"params", "opt_state", "step"} (orbax StandardSave), plus "backbone_params" when the
  backbone was trained with the policy (`skills.act.train_e2e`);
- `meta`: JSON with the ACTConfig, the data spec, the encoder config and the fingerprint of the
  frozen backbone weights the features came from, the per-dimension normalisation stats, and the
  frame rate of the training data (`fps`: one action per recorded frame, so the deployed policy
  acts at that rate; absent in checkpoints written before it was recorded).
So a checkpoint reloads without the experiment file, and a policy refuses backbone weights other
than those it was trained on. The backbone weights themselves are not stored (they are frozen and
large); `meta["backbone"]` says where they came from (a weights file, or a seed for random init).
An end-to-end run's backbone is part of what was trained: its params are stored in `state`, and
`meta["backbone"]` has `"trained": true` and the stored params' fingerprint (so each checkpoint
step carries its own meta).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import jax
import orbax.checkpoint as ocp

from skills.act.config import ACTConfig, ACTSpec
from skills.data.normalize import NormStats
from skills.types import Params
from wbc.checkpoint import restore_target_here

FORMAT = "wildlma-skill-act"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint is missing, of another format, or does not match what it is loaded into."""


@dataclasses.dataclass(frozen=True, eq=False)
class SkillCheckpoint:
    """What a skill checkpoint holds (params restored as arrays).

    Attributes:
      act: policy config.
      spec: data spec.
      encoder: the backbone's EncoderConfig as a dict (see `skills.encoders`).
      backbone: {"fingerprint", "weights" (path or None), "seed"} of the frozen backbone.
      norm_stats: {"state": NormStats, "action": NormStats}.
      params: policy params.
      step: training step.
      opt_state: optimizer state (only when restored with a target).
      fps: frames per second of the training data, the rate the policy acts at (None: a
        checkpoint from before the rate was recorded).
      backbone_params: the trained backbone's params (end-to-end runs), else None.
    """

    act: ACTConfig
    spec: ACTSpec
    encoder: dict[str, Any]
    backbone: dict[str, Any]
    norm_stats: dict[str, NormStats]
    params: Params
    step: int
    opt_state: Any = None
    fps: float | None = None
    backbone_params: Params = None


def make_meta(
    act: ACTConfig,
    spec: ACTSpec,
    encoder: dict[str, Any],
    backbone: dict[str, Any],
    norm_stats: dict[str, NormStats],
    *,
    fps: float,
) -> dict[str, Any]:
    """The JSON item of a checkpoint; `fps` is the training data's frame rate
    (`skills.data.dataset.recording_fps`)."""
    if not (isinstance(fps, int | float) and fps > 0):
        raise ValueError(f"make_meta: fps must be a positive frame rate, got {fps!r}")
    return {
        "format": FORMAT,
        "version": VERSION,
        "act": act.to_json(),
        "spec": spec.to_json(),
        "encoder": dict(encoder),
        "backbone": dict(backbone),
        "norm_stats": {k: v.to_json() for k, v in norm_stats.items()},
        "fps": float(fps),
    }


def _manager(directory: Path, *, create: bool, max_to_keep: int | None = None):
    options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=create)
    return ocp.CheckpointManager(directory, options=options, item_names=("state", "meta"))


def checkpoint_dir(path: str | os.PathLike) -> Path:
    """`<run>/checkpoints` for a run folder, or `path` itself if it is the checkpoints folder."""
    path = Path(path)
    return path / "checkpoints" if (path / "checkpoints").is_dir() else path


class CheckpointWriter:
    """Saves `state` + `meta` every call; keeps the newest `max_to_keep`.

    `save(..., backbone_params=, meta=)` stores a trained backbone beside the policy, with this
    step's own meta (its fingerprint changes as it trains).
    """

    def __init__(self, directory: str | os.PathLike, meta: dict[str, Any], max_to_keep: int = 3):
        self._mngr = _manager(Path(directory).absolute(), create=True, max_to_keep=max_to_keep)
        self._meta = meta

    def save(
        self,
        step: int,
        params: Params,
        opt_state: Any,
        *,
        backbone_params: Params = None,
        meta: dict[str, Any] | None = None,
    ):
        state = {"params": params, "opt_state": opt_state, "step": step}
        if backbone_params is not None:
            state["backbone_params"] = backbone_params
        meta = self._meta if meta is None else meta
        self._mngr.save(
            step,
            args=ocp.args.Composite(
                state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta)
            ),
            force=True,
        )

    def close(self):
        self._mngr.wait_until_finished()
        self._mngr.close()


def latest_step(path: str | os.PathLike) -> int | None:
    d = checkpoint_dir(path)
    if not d.is_dir():
        return None
    return _manager(d.absolute(), create=False).latest_step()


def load_meta(path: str | os.PathLike, step: int | None = None) -> tuple[dict[str, Any], int]:
    """The JSON item of the newest (or given) checkpoint, and its step."""
    d = checkpoint_dir(path).absolute()
    if not d.is_dir():
        raise CheckpointError(f"no checkpoint folder at {path}")
    mngr = _manager(d, create=False)
    step = mngr.latest_step() if step is None else step
    if step is None or step not in mngr.all_steps():
        raise CheckpointError(
            f"no checkpoint {'' if step is None else f'at step {step} '}in {d} "
            f"(steps there: {sorted(mngr.all_steps())})"
        )
    try:
        meta = mngr.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore())).meta
    except Exception as e:  # orbax raises several types for a missing / broken item
        raise CheckpointError(f"{d}/{step}: cannot read the checkpoint's meta item ({e})") from e
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{d}/{step}: not a {FORMAT} checkpoint (meta: {str(meta)[:200]})")
    if meta.get("version") != VERSION:
        raise CheckpointError(
            f"{d}/{step}: format version {meta.get('version')}, expected {VERSION}"
        )
    return meta, step


def load_checkpoint(
    path: str | os.PathLike, *, step: int | None = None, target: Any = None
) -> SkillCheckpoint:
    """Restore a skill checkpoint.

    Args:
      path: run folder or its `checkpoints/` folder.
      step: which step (default the newest).
      target: optional {"params", "opt_state", "step"} pytree (arrays or ShapeDtypeStructs) to
        restore into, for resuming; its shapes must match the checkpoint's (with
        "backbone_params" for an end-to-end checkpoint).

    Returns:
      The checkpoint.

    Raises:
      CheckpointError: missing folder / step, another format, or a params mismatch.
    """
    meta, step = load_meta(path, step)
    mngr = _manager(checkpoint_dir(path).absolute(), create=False)
    try:
        if target is None:  # on this machine's default device, whichever device saved it
            item = checkpoint_dir(path).absolute() / str(step) / "state"
            restore = ocp.args.StandardRestore(restore_target_here(item))
        else:
            abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, target)
            restore = ocp.args.StandardRestore(abstract)
        state = mngr.restore(step, args=ocp.args.Composite(state=restore)).state
    except Exception as e:
        raise CheckpointError(
            f"{checkpoint_dir(path)}/{step}: cannot restore the policy state into the requested "
            f"structure ({type(e).__name__}: {str(e)[:500]})"
        ) from e
    act = ACTConfig.from_json(meta["act"])
    spec = ACTSpec.from_json(meta["spec"])
    return SkillCheckpoint(
        act=act,
        spec=spec,
        encoder=meta["encoder"],
        backbone=meta["backbone"],
        norm_stats={k: NormStats.from_json(v) for k, v in meta["norm_stats"].items()},
        params=state["params"],
        step=int(state["step"]),
        opt_state=state.get("opt_state"),
        fps=None if meta.get("fps") is None else float(meta["fps"]),
        backbone_params=state.get("backbone_params"),
    )


def check_params_match(params: Params, expected: Params, what: str) -> None:
    """Raise a CheckpointError naming every path whose presence or shape differs."""
    got = {jax.tree_util.keystr(p): x.shape for p, x in jax.tree_util.tree_leaves_with_path(params)}
    want = {
        jax.tree_util.keystr(p): x.shape for p, x in jax.tree_util.tree_leaves_with_path(expected)
    }
    problems = [f"missing {k} {want[k]}" for k in sorted(set(want) - set(got))]
    problems += [f"unexpected {k} {got[k]}" for k in sorted(set(got) - set(want))]
    problems += [
        f"{k}: {got[k]} != expected {want[k]}"
        for k in sorted(set(got) & set(want))
        if tuple(got[k]) != tuple(want[k])
    ]
    if problems:
        raise CheckpointError(f"{what}: params do not match the model:\n  " + "\n  ".join(problems))
