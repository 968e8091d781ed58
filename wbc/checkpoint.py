"""Checkpoints of the WBC trainer: params + optimiser + normaliser + env state + config, via orbax.

A run directory holds `config.json` (the full config, written once) and
`checkpoints/<iteration>/` with four items:

* `learner`: every leaf of the `TrainState` except the env state (params, optimiser state,
  normaliser, RNG, learning rate, iteration), stored flat by leaf index and restored into an
  abstract target so shardings are preserved;
* `env`: the batched env state (physics, task carry, per-env randomised models), stored the same
  way (orbax cannot store the zero-size arrays `mjx.Data` carries, so those are rebuilt from the
  target). With it `--resume` continues bit-for-bit. It is by far the largest item (it grows
  with the number of envs and their randomised models), so it may be dropped to move a run between machines
  (`tar --exclude='*/env'`): `--resume` then restores the learner and resets the envs afresh;
* `policy`: just `{"params", "normalizer"}` as plain nested dicts, loadable without building
  the env or the trainer (deploy, export, tests on CPU);
* `meta`: JSON (iteration, env steps, normaliser clip, wall time, versions, leaf paths).

Saving is synchronous: states are small next to a training iteration, and a synchronous save
lets the trainer donate the state buffers to the next step without racing the writer.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from wbc.normalizer import ObsNormalizer, RunningStats
from wbc.types import Params

CONFIG_FILE = "config.json"
CHECKPOINT_DIR = "checkpoints"
LEARNER_ITEM = "learner"
ENV_ITEM = "env"


def _flatten(tree: Any) -> tuple[dict[str, jax.Array], list[str]]:
    """Leaves by index (orbax keys), zero-size leaves left out, and every leaf's path."""
    leaves_with_path = jax.tree_util.tree_flatten_with_path(tree)[0]
    flat = {f"{i:06d}": x for i, (_, x) in enumerate(leaves_with_path) if x.size}
    return flat, [jax.tree_util.keystr(p) for p, _ in leaves_with_path]


def restore_target_here(item_dir: str | Path) -> Any:
    """The abstract tree of a saved orbax item with every array on this process's default device.

    Orbax restores arrays onto the sharding they were saved with; a checkpoint written on a CPU
    machine (`cpu:0`) then fails to restore on a GPU machine ("Topology mismatch detected ...
    Please provide a target tree with the desired topology"). Restoring into this target puts the
    arrays on the default device wherever the checkpoint came from.
    """
    meta = ocp.StandardCheckpointer().metadata(Path(item_dir).absolute())
    tree = meta.item_metadata.tree if hasattr(meta, "item_metadata") else meta
    here = jax.sharding.SingleDeviceSharding(jax.devices()[0])

    def leaf(x: Any) -> Any:
        if hasattr(x, "shape") and hasattr(x, "dtype"):
            return jax.ShapeDtypeStruct(tuple(x.shape), x.dtype, sharding=here)
        return x

    return jax.tree.map(leaf, tree)


def write_config(run_dir: str | Path, config: dict[str, Any]) -> Path:
    """Write the run's config JSON (sorted keys) and return its path."""
    path = Path(run_dir) / CONFIG_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(config, indent=2, sort_keys=True) + "\n")
    return path


def read_config(run_dir: str | Path) -> dict[str, Any]:
    """Read a run's config JSON."""
    path = Path(run_dir) / CONFIG_FILE
    if not path.exists():
        raise FileNotFoundError(f"no {CONFIG_FILE} in run directory {run_dir}")
    return json.loads(path.read_text())


def _normalizer_to_dict(norm: ObsNormalizer) -> dict[str, Any]:
    return {
        "actor": {"count": norm.actor.count, "mean": norm.actor.mean, "m2": norm.actor.m2},
        "critic": {"count": norm.critic.count, "mean": norm.critic.mean, "m2": norm.critic.m2},
    }


def _normalizer_from_dict(d: dict[str, Any], *, clip: float, enabled: bool) -> ObsNormalizer:
    def stats(s):
        return RunningStats(
            count=jnp.asarray(s["count"]), mean=jnp.asarray(s["mean"]), m2=jnp.asarray(s["m2"])
        )

    return ObsNormalizer(
        actor=stats(d["actor"]), critic=stats(d["critic"]), clip=clip, enabled=enabled
    )


class Checkpointer:
    """Saves and restores train states under `<run_dir>/checkpoints/`."""

    def __init__(self, run_dir: str | Path, max_to_keep: int = 3):
        self.directory = (Path(run_dir) / CHECKPOINT_DIR).absolute()
        self._manager = ocp.CheckpointManager(
            self.directory,
            options=ocp.CheckpointManagerOptions(
                max_to_keep=max_to_keep, enable_async_checkpointing=False, create=True
            ),
        )

    def latest_step(self) -> int | None:
        """The iteration of the newest checkpoint, or None."""
        return self._manager.latest_step()

    def all_steps(self) -> list[int]:
        return sorted(self._manager.all_steps())

    def save(
        self,
        step: int,
        learner: Any,
        *,
        env: Any,
        params: Params,
        normalizer: ObsNormalizer,
        meta: dict[str, Any],
    ) -> None:
        """Save a checkpoint at iteration `step`.

        Args:
          step: iteration number (the checkpoint's name).
          learner: the train state without its env state (a pytree).
          env: the batched env state (a pytree).
          params: the policy/value params inside `learner` (saved again as the `policy` item).
          normalizer: the observation normaliser inside `learner`.
          meta: JSON-serialisable extras.
        """
        learner_flat, learner_paths = _flatten(learner)
        env_flat, env_paths = _flatten(env)
        meta = dict(
            meta,
            normalizer_clip=normalizer.clip,
            normalizer_enabled=normalizer.enabled,
            learner_leaves=learner_paths,
            env_leaves=env_paths,
        )
        policy = {"params": params, "normalizer": _normalizer_to_dict(normalizer)}
        self._manager.save(
            step,
            args=ocp.args.Composite(
                **{LEARNER_ITEM: ocp.args.StandardSave(learner_flat)},
                **{ENV_ITEM: ocp.args.StandardSave(env_flat)},
                policy=ocp.args.StandardSave(policy),
                meta=ocp.args.JsonSave(meta),
            ),
            force=True,
        )
        self._manager.wait_until_finished()

    def has_env_state(self, step: int) -> bool:
        """Whether checkpoint `step` still holds its `env` item (it may have been dropped)."""
        return (self.directory / str(step) / ENV_ITEM).is_dir()

    def restore_state(
        self, step: int, abstract_learner: Any, abstract_env: Any
    ) -> tuple[Any, Any | None, dict[str, Any]]:
        """Restore the train state of iteration `step`.

        Args:
          step: iteration to restore.
          abstract_learner: pytree of `jax.ShapeDtypeStruct` (with shardings) of the learner.
          abstract_env: the same for the env state.

        Returns:
          (learner, env state or None when the checkpoint's `env` item was dropped, meta).

        Raises:
          ValueError: the checkpoint holds a state of another structure, or one written before
            the learner/env split.
        """
        where = self.directory / str(step)
        meta = dict(
            self._manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))[
                "meta"
            ]
        )
        if "learner_leaves" not in meta:
            raise ValueError(
                f"checkpoint {where} predates the learner/env split of train states (it has no "
                f"'{LEARNER_ITEM}' item); it cannot be resumed, but its policy still loads"
            )
        learner = self._restore_item(step, LEARNER_ITEM, abstract_learner, meta["learner_leaves"])
        env = None
        if self.has_env_state(step):
            env = self._restore_item(step, ENV_ITEM, abstract_env, meta["env_leaves"])
        return learner, env, meta

    def _restore_item(self, step: int, item: str, abstract: Any, saved_paths: list[str]) -> Any:
        leaves_with_path, treedef = jax.tree_util.tree_flatten_with_path(abstract)
        paths = [jax.tree_util.keystr(p) for p, _ in leaves_with_path]
        if paths != saved_paths:
            differing = sorted(set(saved_paths) ^ set(paths))[:10]
            raise ValueError(
                f"checkpoint {self.directory / str(step)} holds a '{item}' state of another "
                f"structure (code or config changed); differing leaves: {differing}"
            )
        target = {f"{i:06d}": x for i, (_, x) in enumerate(leaves_with_path) if math.prod(x.shape)}
        flat = self._manager.restore(
            step, args=ocp.args.Composite(**{item: ocp.args.StandardRestore(target)})
        )[item]
        leaves = []
        for i, (_, x) in enumerate(leaves_with_path):
            key = f"{i:06d}"
            if key in flat:
                leaves.append(flat[key])
            else:
                leaves.append(jax.device_put(jnp.zeros(x.shape, x.dtype), x.sharding))
        return jax.tree_util.tree_unflatten(treedef, leaves)

    def close(self) -> None:
        self._manager.close()


@dataclasses.dataclass(frozen=True)
class PolicyCheckpoint:
    """What a deployed controller needs from a run.

    Attributes:
      params: `{"actor", "critic"}` params (numpy leaves).
      normalizer: the observation normaliser.
      config: the run's config dict (`config.json`).
      step: the iteration it was saved at.
      meta: the checkpoint's meta JSON.
    """

    params: Params
    normalizer: ObsNormalizer
    config: dict[str, Any]
    step: int
    meta: dict[str, Any]


def load_policy(run_dir: str | Path, step: int | None = None) -> PolicyCheckpoint:
    """Load params, normaliser and config of a run without building its env or trainer.

    Args:
      run_dir: a run directory written by `wbc.ppo.train.train`.
      step: iteration to load; the latest when None.

    Returns:
      A `PolicyCheckpoint`.
    """
    run_dir = Path(run_dir)
    directory = (run_dir / CHECKPOINT_DIR).absolute()
    if not directory.exists():
        raise FileNotFoundError(f"no {CHECKPOINT_DIR}/ in run directory {run_dir}")
    with ocp.CheckpointManager(directory) as manager:
        step = manager.latest_step() if step is None else step
        if step is None:
            raise FileNotFoundError(f"no checkpoint in {directory}")
        target = restore_target_here(directory / str(step) / "policy")
        out = manager.restore(
            step,
            args=ocp.args.Composite(
                policy=ocp.args.StandardRestore(target), meta=ocp.args.JsonRestore()
            ),
        )
    policy, meta = out["policy"], dict(out["meta"])
    params = jax.tree.map(np.asarray, policy["params"])
    normalizer = _normalizer_from_dict(
        policy["normalizer"], clip=meta["normalizer_clip"], enabled=meta["normalizer_enabled"]
    )
    return PolicyCheckpoint(
        params=params, normalizer=normalizer, config=read_config(run_dir), step=step, meta=meta
    )
