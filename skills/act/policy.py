"""The deployed skill policy: `policy(obs, texts) -> (action chunk, end prob)` in one jitted call.

One compiled function runs the whole step: uint8 camera images and the robot's full recorded
qpos -> resize -> frozen backbone -> cross-attention map; qpos -> the policy state of the spec's
`proprio` (`skills.data.proprio`: for our robot, no world position or yaw) -> ACT (latent 0, no
dropout) -> denormalised action chunk and end probabilities. Text embeddings are computed once
per distinct text (`Backbone.text_embeddings`) and enter the call as an array, so changing the
task text never recompiles. `SkillRunner` adds the deployment loop (`runtime.skill.ChunkExecutor`:
temporal ensembling by default, and the end rule fed once per prediction).

A backbone trained with the policy (`Backbone.trained`, end-to-end runs) comes from the checkpoint
and hands its features to the policy in float32, as its training did (`feature_dtype`).

Rate: one action per recorded frame. A policy acts at its training data's frame rate
(`SkillPolicy.fps`, from the checkpoint): call `SkillRunner.step` once per frame period and hold
each action for `runtime.skill.hold_steps(policy.fps, control_hz)` control steps.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from runtime.manifest import ChunkSpec
from runtime.robot_io import RobotState
from runtime.skill import ChunkExecutor, hold_steps, qpos_from_state
from skills.act.backbone import Backbone, backbone_from_meta
from skills.act.checkpoint import CheckpointError, check_params_match, load_checkpoint
from skills.act.config import ACTConfig, ACTSpec
from skills.act.features import resize_unit
from skills.act.model import PolicyInputs, init_act, make_act
from skills.data.normalize import NormStats
from skills.data.proprio import episode_state
from skills.types import Params


@dataclasses.dataclass(frozen=True, eq=False)
class SkillObservation:
    """What the skill sees at one step.

    Attributes:
      images: camera name -> (H, W, 3) uint8 RGB (at least the policy's cameras).
      qpos: (nq,) the robot's full qpos as recorded (27 for our robot: root 7, legs 12, arm 6,
        fingers 2); the policy derives its state from it (`ACTSpec.proprio`).
    """

    images: Mapping[str, np.ndarray]
    qpos: np.ndarray

    @classmethod
    def coerce(cls, obs: Any) -> SkillObservation:
        """A SkillObservation from itself, a mapping with "images" and "qpos", a deployed robot's
        observation (`skills.deploy.robot.RuntimeRobot.observe`: "state" a `RobotState`, camera
        images at the top level; the qpos is `runtime.skill.qpos_from_state`), or any object
        with images and qpos attributes (robot interfaces return free-form observations)."""
        if isinstance(obs, cls):
            return obs
        if (
            isinstance(obs, Mapping)
            and "qpos" not in obs
            and isinstance(obs.get("state"), RobotState)
        ):
            images = obs.get("images") or {
                k: v for k, v in obs.items() if isinstance(v, np.ndarray) and v.ndim == 3
            }
            return cls(images=images, qpos=qpos_from_state(obs["state"]))
        if isinstance(obs, Mapping):
            if "images" not in obs or "qpos" not in obs:
                raise ValueError(
                    f"observation mapping needs 'images' and 'qpos', has {sorted(obs)}"
                )
            return cls(images=obs["images"], qpos=obs["qpos"])
        if hasattr(obs, "images") and hasattr(obs, "qpos"):
            return cls(images=obs.images, qpos=obs.qpos)
        raise TypeError(f"cannot read images and qpos from a {type(obs).__name__} observation")


def feature_dtype(backbone: Backbone) -> Any:
    """The dtype the policy was trained on for this backbone's features: float16 for a frozen
    backbone (its feature cache's dtype), float32 for one trained end to end (no cache)."""
    return jnp.float32 if backbone.trained else jnp.float16


def unit_image(rgb) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> float32 in [0, 1], on the host (`runtime.policy.camera_input`'s
    arithmetic for the cameras' mean 0 and std 1)."""
    return np.asarray(rgb, np.uint8).astype(np.float32) / 255.0


def make_infer_fn(
    model: Any,
    backbone: Backbone,
    norm_stats: Mapping[str, NormStats],
    cfg: ACTConfig,
):
    """Pure `(params, enc_params, images, state, text_emb) -> (actions (k, A), end_prob (k,))`.

    `images` is a tuple of (H, W, 3) float32 arrays in [0, 1] (`unit_image`) in `cfg.cameras`
    order; cameras of one size go through the backbone as one batch. `state` is the policy state
    of the full recorded qpos, `skills.data.proprio.episode_state` (the spec's kind). Both are
    built on the host, exactly as the exported skill receives them (`runtime.policy.camera_input`,
    `runtime.skill.proprio_from_state`): with the uint8 -> float conversion inside the jitted
    graph (fused there by XLA) the backbone's features came out ~1e-5 off the host-converted
    ones, and through their float16 cast the end probability past the export's parity check.
    `text_emb` is (n_texts, D) or None.
    """
    encoder = backbone.encoder
    feature_fn = lambda p, x: encoder(p, resize_unit(x, encoder.cfg.image_size))  # noqa: E731
    feats_dtype = feature_dtype(backbone)
    s_mean, s_std = jnp.asarray(norm_stats["state"].mean), jnp.asarray(norm_stats["state"].std)
    a_mean, a_std = jnp.asarray(norm_stats["action"].mean), jnp.asarray(norm_stats["action"].std)

    def infer(params, enc_params, images, state, text_emb):
        enc_params = jax.lax.stop_gradient(enc_params)
        if len({im.shape for im in images}) == 1:
            feats = feature_fn(enc_params, jnp.stack(images))  # (n_cam, h, w, C)
        else:
            feats = jnp.concatenate([feature_fn(enc_params, im[None]) for im in images])
        feats = feats.astype(feats_dtype)  # as training saw them (`feature_dtype`)
        state = (state.astype(jnp.float32) - s_mean) / s_std
        inputs = PolicyInputs(
            state=state[None],
            features=feats[None],
            text_emb=None if text_emb is None else text_emb[None],
        )
        out, _ = model.apply({"params": params}, inputs, train=False)
        actions = out.actions[0] * a_std + a_mean
        return actions, jax.nn.sigmoid(out.end_logits[0])

    return infer


class SkillPolicy:
    """Jitted inference of a trained skill.

    Args:
      act_cfg: policy config.
      spec: data spec.
      params: policy params.
      norm_stats: {"state", "action"} normalisation stats.
      backbone: the frozen backbone the policy was trained with.
      max_traces: if set, fail (chex) when the jitted step is traced more than this (catches
        recompiles in deployment and tests).
      fps: frame rate of the training data, the rate the policy acts at (None: unknown, a
        checkpoint from before it was recorded).
    """

    def __init__(
        self,
        *,
        act_cfg: ACTConfig,
        spec: ACTSpec,
        params: Params,
        norm_stats: Mapping[str, NormStats],
        backbone: Backbone,
        max_traces: int | None = None,
        fps: float | None = None,
    ):
        if fps is not None and not fps > 0:
            raise ValueError(f"SkillPolicy: fps must be > 0 or None, got {fps}")
        self.cfg, self.spec, self.params, self.backbone = act_cfg, spec, params, backbone
        self.fps = None if fps is None else float(fps)
        self.norm_stats = dict(norm_stats)
        self.model = make_act(act_cfg, spec)
        check_params_match(
            params,
            jax.eval_shape(lambda k: init_act(self.model, k), jax.random.key(0)),
            "SkillPolicy",
        )
        if (backbone.encoder.feature_dim, tuple(backbone.encoder.grid)) != (
            spec.feature_dim,
            spec.grid,
        ):
            raise ValueError(
                f"backbone gives ({backbone.encoder.feature_dim}, {backbone.encoder.grid}) features,"
                f" the policy was built for ({spec.feature_dim}, {spec.grid})"
            )
        fn = make_infer_fn(self.model, backbone, self.norm_stats, act_cfg)
        if max_traces is not None:
            import chex

            fn = chex.assert_max_traces(fn, n=max_traces)
        self._infer = jax.jit(fn)

    @property
    def chunk_size(self) -> int:
        return self.cfg.chunk_size

    def _texts(self, texts: Sequence[str]) -> np.ndarray | None:
        if not self.cfg.cross_attention:
            return None
        texts = [texts] if isinstance(texts, str) else list(texts)
        if not texts:
            raise ValueError("this policy uses cross-attention: give at least one task text")
        texts = texts[: self.cfg.n_texts]
        texts += [texts[-1]] * (self.cfg.n_texts - len(texts))
        return self.backbone.text_embeddings(texts)

    def __call__(
        self, obs: SkillObservation | Mapping[str, Any], texts: Sequence[str] | str = ()
    ) -> tuple[np.ndarray, np.ndarray]:
        """Predict one chunk.

        Args:
          obs: images of (at least) `cfg.cameras` and qpos (see `SkillObservation.coerce`).
          texts: task text(s) for the cross-attention map (ignored without it); the first
            `n_texts` are used, the last repeated if fewer.

        Returns:
          actions: (k, A) denormalised (WBC command vectors for our robot).
          end_prob: (k,) probability that the skill has ended at each step.
        """
        obs = SkillObservation.coerce(obs)
        missing = [c for c in self.cfg.cameras if c not in obs.images]
        if missing:
            raise ValueError(f"observation lacks camera(s) {missing}; has {sorted(obs.images)}")
        qpos = np.asarray(obs.qpos, np.float32)
        if qpos.shape != (self.spec.qpos_dim,):
            raise ValueError(
                f"qpos has shape {qpos.shape}, expected ({self.spec.qpos_dim},) (the full "
                f"recorded qpos; proprio {self.spec.proprio!r})"
            )
        images = tuple(unit_image(obs.images[c]) for c in self.cfg.cameras)
        state = episode_state(qpos[None], self.spec.proprio)[0]
        actions, end = self._infer(
            self.params, self.backbone.params, images, state, self._texts(texts)
        )
        return np.asarray(actions), np.asarray(end)


def load_policy(
    path: str | Path,
    *,
    step: int | None = None,
    enc_params: Params = None,
    max_traces: int | None = None,
) -> SkillPolicy:
    """A `SkillPolicy` from a checkpoint (run folder or its `checkpoints/`).

    Args:
      path: checkpoint location.
      step: which step (default newest).
      enc_params: backbone params; default: the checkpoint's trained backbone (end-to-end runs),
        else re-made from its record (weights file or init seed). Either way their fingerprint
        must equal the recorded one.
      max_traces: see `SkillPolicy`.

    Raises:
      CheckpointError: missing / foreign checkpoint, params or backbone mismatch.
    """
    ckpt = load_checkpoint(path, step=step)
    if enc_params is None:
        enc_params = ckpt.backbone_params  # None unless the backbone was trained
    try:
        backbone = backbone_from_meta(ckpt.encoder, ckpt.backbone, enc_params)
    except (ValueError, FileNotFoundError) as e:
        raise CheckpointError(f"{path}: {e}") from e
    return SkillPolicy(
        act_cfg=ckpt.act,
        spec=ckpt.spec,
        params=ckpt.params,
        norm_stats=ckpt.norm_stats,
        backbone=backbone,
        max_traces=max_traces,
        fps=ckpt.fps,
    )


class SkillRunner:
    """The deployment loop of one skill: one action per policy step, and when to stop.

    A policy step is one frame period of the training data (`fps`; hold each action for
    `hold_steps(control_hz)` control steps). With `temporal_ensemble_coeff` (the default), a
    chunk is predicted every step and overlapping predictions are averaged; without, a chunk is
    predicted every `n_action_steps` steps and executed in order. Each step's end probability
    (the newest prediction's, or the executing chunk's) feeds the sliding-window `EndDetector`
    once (see `runtime.skill`).
    """

    def __init__(
        self, policy: SkillPolicy, texts: Sequence[str] | str = (), spec: ChunkSpec | None = None
    ):
        """`spec` overrides the policy's own chunking and end rule (an evaluation's ablation)."""
        self.policy, self.texts = policy, texts
        self.executor = ChunkExecutor(spec if spec is not None else policy.cfg.chunk_spec())

    @property
    def fps(self) -> float | None:
        """Policy steps per second (the training data's frame rate)."""
        return getattr(self.policy, "fps", None)

    def hold_steps(self, control_hz: float) -> int:
        """Control steps each action is held for (`runtime.skill.hold_steps`)."""
        return hold_steps(self.fps, control_hz)

    def reset(self):
        self.executor.reset()

    def step(self, obs: SkillObservation | Mapping[str, Any]) -> tuple[np.ndarray, float, bool]:
        """(action (A,), end probability, stop) for this policy step."""
        return self.executor.step(lambda: self.policy(obs, self.texts))
