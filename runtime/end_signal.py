"""The 'end' signal at deployment: a sliding-window detector over the end head's probabilities.

The end head is trained on labels marking each demo's last n frames
(`skills.data.episodes.end_labels`). At deployment the skill stops once the end probability exceeds
tau for `window` consecutive predictions; any prediction at or below tau resets the count, so one
spike never stops a skill.
`end_detector_step` is the pure (jit/scan-able) form; `EndDetector` wraps it for a Python loop.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp


def end_detector_step(count, prob, *, tau: float = 0.8, window: int = 10):
    """One update of the consecutive-high counter.

    Args:
      count: () int, consecutive predictions above tau so far.
      prob: () end probability of the newest prediction.
      tau: threshold (strict: prob > tau counts).
      window: predictions in a row that stop the skill.

    Returns:
      (count, stop): the new count and whether the skill should stop now.
    """
    count = jnp.where(prob > tau, count + 1, 0)
    return count, count >= window


@dataclasses.dataclass
class EndDetector:
    """Stateful sliding-window end detector for the deployment loop.

    Attributes:
      tau: probability threshold.
      window: consecutive predictions above tau that stop the skill.
    """

    tau: float = 0.8
    window: int = 10
    count: int = 0

    def __post_init__(self):
        if not 0.0 < self.tau < 1.0:
            raise ValueError(f"EndDetector.tau must be in (0, 1), got {self.tau}")
        if self.window < 1:
            raise ValueError(f"EndDetector.window must be >= 1, got {self.window}")

    def reset(self):
        self.count = 0

    def update(self, prob: float) -> bool:
        """Feed one end probability; True once the skill should stop."""
        self.count = self.count + 1 if float(prob) > self.tau else 0
        return self.count >= self.window
