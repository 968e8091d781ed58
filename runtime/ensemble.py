"""Temporal ensembling of overlapping action chunks (ACT, Zhao et al. 2023, Algorithm 2).

When the policy is queried every step, step t is predicted by every chunk made at t-k+1..t. The
executed action is their weighted mean with w_i = exp(-m i), i = 0 the oldest prediction (ACT's
m = 0.01 favours older predictions; m = 0 is the plain mean; m < 0 favours newer ones). Off by
default, as in LeRobot. The end probabilities are ensembled the same way.
"""

from __future__ import annotations

import collections

import numpy as np


class TemporalEnsembler:
    """Online ensembler over the last k chunks.

    Args:
      coeff: m of the exponential weights.
      chunk_size: k.
    """

    def __init__(self, coeff: float, chunk_size: int):
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
        self.coeff = float(coeff)
        self.chunk_size = chunk_size
        self.reset()

    def reset(self):
        self._chunks: collections.deque = collections.deque(maxlen=self.chunk_size)

    def update(self, actions: np.ndarray, end_prob: np.ndarray | None = None):
        """Add the chunk predicted now and return this step's ensembled values.

        Args:
          actions: (k, A) chunk predicted at this step.
          end_prob: (k,) its end probabilities, optional.

        Returns:
          (action (A,), end_prob () or None).
        """
        actions = np.asarray(actions)
        if actions.shape[0] != self.chunk_size:
            raise ValueError(f"chunk has {actions.shape[0]} steps, expected {self.chunk_size}")
        ends = None if end_prob is None else np.asarray(end_prob)
        # Each stored chunk advances by one step; the oldest (made k steps ago) drops out.
        self._chunks.append([actions, ends, 0])
        preds, end_preds = [], []
        for entry in self._chunks:  # oldest first
            a, e, age = entry
            preds.append(a[age])
            if e is not None:
                end_preds.append(e[age])
            entry[2] = age + 1
        w = np.exp(-self.coeff * np.arange(len(preds)))
        w = w / w.sum()
        action = np.tensordot(w, np.stack(preds), axes=1)
        end = float(np.dot(w, end_preds)) if end_preds and len(end_preds) == len(preds) else None
        return action, end
