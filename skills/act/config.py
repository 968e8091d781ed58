"""ACTConfig: hyperparameters of the CLIP-ACT skill policy, and the data spec it is built for.

Defaults follow LeRobot's ACT (chunk 100, d_model 512, 8 heads, FFN 3200, 4 encoder layers, one
decoder layer, latent 32, dropout 0.1, post-norm, KL weight 10, AdamW 1e-5); the WildLMa parts
(image-text cross-attention map, end head) are on by default. Deployment defaults to ACT's own:
the policy is queried at every step and overlapping chunks are temporally ensembled (m = 0.01),
and the skill stops when the end probability exceeds tau = 0.8 on 10 consecutive predictions, as
WildLMa does (LeRobot defaults to open-loop chunks instead). These fields only shape deployment
(`chunk_spec`), never training. Input sizes are not here: they come from the data (`ACTSpec`).
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, Literal

from runtime.manifest import ChunkSpec
from skills.data.proprio import Proprio, check_kind, qpos_dim, state_dim
from skills.encoders.layers import check_attention_impl


@dataclasses.dataclass(frozen=True)
class ACTConfig:
    """The policy.

    Attributes:
      chunk_size: k, actions predicted per query.
      n_action_steps: actions executed per query at deployment (<= k); 1 with ensembling.
      d_model: transformer width.
      n_heads: attention heads (must divide d_model).
      dim_feedforward: FFN hidden width.
      feedforward_activation: "relu" (ACT) or "gelu".
      n_encoder_layers: transformer encoder layers.
      n_decoder_layers: transformer decoder layers (ACT's original 7 only used the first).
      n_vae_encoder_layers: layers of the CVAE's action encoder.
      use_vae: train as a CVAE (False: deterministic, latent 0).
      latent_dim: CVAE latent size.
      dropout: dropout in attention weights, residual branches and FFN.
      pre_norm: pre-norm blocks (LeRobot default False, i.e. post-norm as in DETR).
      kl_weight: weight of the KL term.
      end_weight: weight of the end-head BCE.
      target_weight: weight of an auxiliary training loss (0: off, the paper's ACT): a head on
        the encoder's state token predicts the task target's position in the trunk's yaw frame
        (`skills.data.privileged`), taught from the simulator's state, so the encoder learns to
        localise the object; the deployed policy never reads the head nor the position.
      point_weight: weight of a second training-only loss (0: off): a per-token head on the
        encoder's image tokens says which token of each camera shows the task target
        (cross-entropy over the camera's tokens; labels from the simulator,
        `skills.data.pointing`), so the tokens themselves learn where the named object is.
      cameras: camera names, in token order (head+wrist, head or wrist for the ablation).
      camera_embedding: add a learned per-camera embedding to the image tokens' positions
        (LeRobot has none: its cameras share one 2-D sinusoidal embedding).
      image_pos_embedding: "sinusoidal" (ACT's normalised 2-D sine/cosine) or "learned".
      cross_attention: feed the text-image cosine map(s) (WildLMa); off for the ablation. Needs a
        backbone whose dense map lives in CLIP's joint space.
      n_texts: maps per camera (texts per query); episodes with fewer texts repeat their last.
      map_dropout: dropout rate on the map at training time (per element; the paper uses dropout
        on it to prevent over-reliance).
      temporal_ensemble_coeff: m of ACT's exponential temporal ensembling w_i = exp(-m i), i = 0
        the oldest prediction (ACT's 0.01, the default); None = off: chunks of n_action_steps run
        open loop (LeRobot's default). Needs n_action_steps == 1.
      end_tau: end-probability threshold of the deployment end detector.
      end_window: consecutive predictions above `end_tau` that stop the skill (with ensembling,
        each query's own end probability counts, see `runtime.skill`).
      dtype: compute dtype of the policy ("float32" or "bfloat16"; params stay float32).
      attention_impl: how every attention layer's softmax(q k^T / sqrt(d)) v runs (the params are
        the same, so a checkpoint runs under any choice):
        "einsum" (default): flax's `dot_product_attention`, with dropout on the weights;
        "xla": `jax.nn.dot_product_attention(implementation="xla")`, the same math with float32
          logits and softmax (equal to "einsum" within float32 rounding);
        "cudnn": the same call with `implementation="cudnn"`, cuDNN's fused flash attention:
          NVIDIA GPU and dtype "bfloat16" only; a key-padding mask (the CVAE encoder's) becomes
          a bias, so training then needs an even 2 + chunk_size (a cuDNN limit).
        "xla" and "cudnn" have no dropout on attention weights: training with them needs
        `attention_dropout=0` (an error at the first traced train step otherwise); inference
        (train=False) runs with any dropout setting.
      attention_dropout: dropout on attention weights; None (default) takes `dropout`, as
        LeRobot's ACT does. Set 0.0 to train with a fused `attention_impl` (residual and FFN
        dropout keep `dropout`).
      feature_pool: p, average-pool each camera's (h, w) feature map over non-overlapping p x p
        windows before it becomes transformer tokens: 14 x 14 -> 7 x 7 with 2 (4x fewer image
        tokens). The cross-attention map is computed on the full-resolution features and then
        pooled the same way (the mean of per-patch cosines, still in [-1, 1]), not computed on
        pooled features. Image positions are sized to the pooled grid. h and w must be
        multiples of p. 1 (default): no pooling, the original model.
    """

    chunk_size: int = 100
    n_action_steps: int = 1
    d_model: int = 512
    n_heads: int = 8
    dim_feedforward: int = 3200
    feedforward_activation: Literal["relu", "gelu"] = "relu"
    n_encoder_layers: int = 4
    n_decoder_layers: int = 1
    n_vae_encoder_layers: int = 4
    use_vae: bool = True
    latent_dim: int = 32
    dropout: float = 0.1
    pre_norm: bool = False
    kl_weight: float = 10.0
    end_weight: float = 1.0
    target_weight: float = 0.0
    point_weight: float = 0.0
    cameras: tuple[str, ...] = ("head", "wrist")
    camera_embedding: bool = True
    image_pos_embedding: Literal["sinusoidal", "learned"] = "sinusoidal"
    cross_attention: bool = True
    n_texts: int = 1
    map_dropout: float = 0.1
    temporal_ensemble_coeff: float | None = 0.01
    end_tau: float = 0.8
    end_window: int = 10
    dtype: Literal["float32", "bfloat16"] = "float32"
    attention_impl: Literal["einsum", "xla", "cudnn"] = "einsum"
    attention_dropout: float | None = None
    feature_pool: int = 1

    def __post_init__(self):
        def need(ok: bool, msg: str):
            if not ok:
                raise ValueError(f"ACTConfig: {msg}")

        need(self.chunk_size >= 1, f"chunk_size must be >= 1, got {self.chunk_size}")
        need(
            1 <= self.n_action_steps <= self.chunk_size,
            f"n_action_steps must be in [1, chunk_size={self.chunk_size}], got {self.n_action_steps}",
        )
        need(
            self.n_heads >= 1 and self.d_model % self.n_heads == 0,
            f"d_model={self.d_model} must be divisible by n_heads={self.n_heads}",
        )
        need(
            self.d_model % 4 == 0,
            f"d_model={self.d_model} must be divisible by 4 (2-D sinusoidal embedding)",
        )
        need(self.dim_feedforward >= 1, "dim_feedforward must be >= 1")
        need(
            self.feedforward_activation in ("relu", "gelu"),
            f"feedforward_activation must be 'relu' or 'gelu', got {self.feedforward_activation!r}",
        )
        need(self.n_encoder_layers >= 1, "n_encoder_layers must be >= 1")
        need(self.n_decoder_layers >= 1, "n_decoder_layers must be >= 1")
        need(
            not self.use_vae or self.n_vae_encoder_layers >= 1,
            "n_vae_encoder_layers must be >= 1 when use_vae",
        )
        need(self.latent_dim >= 1, "latent_dim must be >= 1")
        need(0.0 <= self.dropout < 1.0, f"dropout must be in [0, 1), got {self.dropout}")
        need(
            0.0 <= self.map_dropout < 1.0, f"map_dropout must be in [0, 1), got {self.map_dropout}"
        )
        need(
            min(self.kl_weight, self.end_weight, self.target_weight, self.point_weight) >= 0,
            "loss weights must be >= 0",
        )
        need(
            isinstance(self.cameras, tuple) and len(self.cameras) >= 1,
            f"cameras must be a non-empty tuple, got {self.cameras!r}",
        )
        need(len(set(self.cameras)) == len(self.cameras), f"duplicate cameras in {self.cameras}")
        need(
            self.image_pos_embedding in ("sinusoidal", "learned"),
            f"image_pos_embedding must be 'sinusoidal' or 'learned', got {self.image_pos_embedding!r}",
        )
        need(self.n_texts >= 1, f"n_texts must be >= 1, got {self.n_texts}")
        need(
            self.temporal_ensemble_coeff is None or self.n_action_steps == 1,
            f"temporal ensembling queries every step: set n_action_steps=1 (got "
            f"{self.n_action_steps}), or temporal_ensemble_coeff=None for open-loop chunks",
        )
        need(0.0 < self.end_tau < 1.0, f"end_tau must be in (0, 1), got {self.end_tau}")
        need(self.end_window >= 1, f"end_window must be >= 1, got {self.end_window}")
        need(
            self.dtype in ("float32", "bfloat16"),
            f"dtype must be float32/bfloat16, got {self.dtype!r}",
        )
        check_attention_impl(
            self.attention_impl,
            self.dtype,
            owner="ACTConfig.attention_impl",
            dtype_owner="ACTConfig.dtype",
        )
        need(
            self.attention_dropout is None or 0.0 <= self.attention_dropout < 1.0,
            f"attention_dropout must be None or in [0, 1), got {self.attention_dropout}",
        )
        need(
            isinstance(self.feature_pool, int) and self.feature_pool >= 1,
            f"feature_pool must be an int >= 1, got {self.feature_pool!r}",
        )

    @classmethod
    def smoke(cls, **overrides: Any) -> ACTConfig:
        """A tiny policy for tests and CPU smoke runs.

        Asking for `n_action_steps` > 1 (and no `temporal_ensemble_coeff`) means open-loop chunks.
        """
        if overrides.get("n_action_steps", 1) > 1:
            overrides.setdefault("temporal_ensemble_coeff", None)
        base = dict(
            chunk_size=8,
            d_model=32,
            n_heads=2,
            dim_feedforward=64,
            n_encoder_layers=1,
            n_decoder_layers=1,
            n_vae_encoder_layers=1,
            latent_dim=8,
            dropout=0.0,
            map_dropout=0.0,
            end_window=3,
        )
        base.update(overrides)
        return cls(**base)

    @property
    def attention_dropout_rate(self) -> float:
        """Dropout on attention weights: `attention_dropout`, or `dropout` when that is None."""
        return self.dropout if self.attention_dropout is None else self.attention_dropout

    def chunk_spec(self) -> ChunkSpec:
        """The deploy-time chunking and end rule (`runtime.skill.ChunkExecutor`, the manifest)."""
        return ChunkSpec(
            chunk_size=self.chunk_size,
            action_steps=self.n_action_steps,
            ensemble_coeff=self.temporal_ensemble_coeff,
            end_threshold=self.end_tau,
            end_consecutive=self.end_window,
        )

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ACTConfig:
        return cls(**_tuples(cls, d))


@dataclasses.dataclass(frozen=True)
class ACTSpec:
    """Input and output sizes, taken from the data and the backbone.

    Attributes:
      state_dim: S, the policy's state size (`skills.data.proprio.state_dim`).
      action_dim: A.
      feature_dim: C of the backbone's dense map.
      grid: (h, w) of the backbone's dense map.
      text_dim: D of the text embedding (0 without cross-attention).
      proprio: how the state comes from the recorded qpos (`skills.data.proprio`): "robot"
        (`envs.robot.proprio_from_qpos` of our robot's 27-wide qpos: no world position or yaw),
        "privileged" (that and the target's position: a simulator-only bound), either with
        "_hand" (and the hand's position), or "qpos" (as recorded; the default, so specs
        written before the field load unchanged).
    """

    state_dim: int
    action_dim: int
    feature_dim: int
    grid: tuple[int, int]
    text_dim: int = 0
    proprio: Proprio = "qpos"

    def __post_init__(self):
        for name in ("state_dim", "action_dim", "feature_dim"):
            if getattr(self, name) < 1:
                raise ValueError(f"ACTSpec.{name} must be >= 1, got {getattr(self, name)}")
        if len(self.grid) != 2 or min(self.grid) < 1:
            raise ValueError(f"ACTSpec.grid must be (h, w) >= 1, got {self.grid}")
        object.__setattr__(self, "grid", tuple(int(g) for g in self.grid))
        check_kind(self.proprio)
        if self.proprio != "qpos" and self.state_dim != state_dim(self.proprio, 0):
            raise ValueError(
                f"ACTSpec.state_dim must be {state_dim(self.proprio, 0)} with proprio "
                f"{self.proprio!r} (skills.data.proprio.state_dim), got {self.state_dim}"
            )

    @property
    def qpos_dim(self) -> int:
        """Width of the qpos the policy takes (`skills.data.proprio.qpos_dim`: the full recorded
        robot qpos, with the target's position for the privileged kinds; the state for "qpos")."""
        return qpos_dim(self.proprio, self.state_dim)

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ACTSpec:
        return cls(**_tuples(cls, d))


def _tuples(cls, d: dict[str, Any]) -> dict[str, Any]:
    """JSON lists back to the tuples a frozen config holds; unknown keys are an error."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(d) - names
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown fields {sorted(unknown)} in {json.dumps(d)}")
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
