"""Which training frames a batch draws: successful episodes' frames, with failed ones capped.

A failed episode (kept by collecting without `--only-success`) trains the end head only: its
frames teach "not done" and carry no action loss (`TrainArrays.imitate`). Drawn in proportion to
their frames, failures can fill most of a batch: a trash set of 29 successes and 57 failures
gave 70 % of the samples to them, so the end head never became sure enough to fire (τ 0.8 for
10 predictions) and the action loss saw 30 % of the batch. A ground set of 113 successes and
30 failures (about 23 % of frames failed) kept the head both quiet and timely. So the share of
failed frames in a batch is capped, whatever the dataset's ratio.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from skills.data.episodes import EpisodeData
from skills.data.normalize import NormStats, dataset_norm_stats


@dataclasses.dataclass(frozen=True)
class FramePools:
    """Training frames split by whether their episode is imitated.

    Attributes:
      imitated: global frame indices of successful episodes.
      failed: global frame indices of failed episodes (trained on the end head only).
      failed_share: expected share of a batch drawn from `failed`: their share of the frames,
        at most the cap.
    """

    imitated: np.ndarray
    failed: np.ndarray
    failed_share: float

    @classmethod
    def make(
        cls, pool: np.ndarray, imitate: np.ndarray | None, max_failed_share: float
    ) -> FramePools:
        """Split `pool` (global frame indices) by `imitate` (per global frame; None: all 1)."""
        pool = np.asarray(pool)
        if imitate is None:
            return cls(pool, pool[:0], 0.0)
        keep = np.asarray(imitate)[pool] > 0
        imitated, failed = pool[keep], pool[~keep]
        if len(imitated) == 0:  # nothing to imitate: draw what there is
            return cls(failed, failed[:0], 0.0)
        natural = len(failed) / len(pool)
        return cls(imitated, failed, min(natural, max_failed_share))

    def draw(self, rng: np.random.Generator, batch: int) -> np.ndarray:
        """`batch` frame indices, sorted (memmap-friendly gathers), with replacement."""
        if len(self.failed) == 0 or self.failed_share <= 0.0:
            return np.sort(self.imitated[rng.integers(0, len(self.imitated), batch)])
        n_failed = int(rng.binomial(batch, self.failed_share))
        return np.sort(
            np.concatenate(
                [
                    self.imitated[rng.integers(0, len(self.imitated), batch - n_failed)],
                    self.failed[rng.integers(0, len(self.failed), n_failed)],
                ]
            )
        )


def imitated_norm_stats(
    episodes: Sequence[EpisodeData], train_eps: Sequence[int], *, proprio: str, min_std: float
) -> dict[str, NormStats]:
    """Normalisation stats of the training episodes that are imitated (successful ones; all of
    them where none succeeded): a failed episode's actions are not targets."""
    chosen = [episodes[i] for i in train_eps if episodes[i].success]
    chosen = chosen or [episodes[i] for i in train_eps]
    return dataset_norm_stats(chosen, proprio=proprio, min_std=min_std)


def log_failed(episodes: Sequence[EpisodeData], max_share: float, log: Callable[[str], None]):
    """One line on the failed episodes of a dataset, where there are any."""
    failed = sum(not e.success for e in episodes)
    if failed:
        log(
            f"{failed} of {len(episodes)} episodes failed: they train the end head only, at most "
            f"{max_share:.0%} of each batch"
        )
