"""CLIP-ACT: the WildLMa skill policy (ACT CVAE + image-text cross-attention map + end head).

Modules: `config` (ACTConfig, ACTSpec), `model` (the Flax ACT), `layers` (its positions,
attention, encoder and decoder layers), `cross_attention` (the cosine map), `loss` (L1 + KL + end
BCE), `features` (frozen-backbone feature cache), `backbone` (frozen encoders + text-embedding
cache), `arrays` (the dataset's frames on one axis, splits, batches), `train` (pure train step +
loop), `run_log` (metrics.jsonl, tensorboard, loss plot), `checkpoint` (orbax + config/stats JSON),
`policy` (jitted inference, deployment runner; its end detector and temporal ensembling are
deploy-time logic and live in `runtime.end_signal` / `runtime.ensemble`).
Train with `experiments/train_skill.py`.
"""

from skills.act.config import ACTConfig, ACTSpec

__all__ = ["ACTConfig", "ACTSpec"]
