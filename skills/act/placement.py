"""Where skill training puts its state, dataset and batches: one device, or data parallel.

Data parallel over the first n devices is GSPMD's: the train state (params, optimizer) and the
device-resident feature cache are replicated, each step's sampled frame indices (and a
host-gathered batch) are split along the batch over a 1-D "data" mesh, and the jitted step is
unchanged: XLA inserts the all-reduce of the gradients and of the batch-mean metrics. So the
same step function, loss and checkpoints serve 1 or n devices, and n devices see exactly the
batch one device would (the step's mean over it, up to the reduction order).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, Sharding, SingleDeviceSharding
from jax.sharding import PartitionSpec as P

DATA_AXIS = "data"


@dataclasses.dataclass(frozen=True)
class Placement:
    """Shardings of the replicated state and of a batch-leading array."""

    replicated: Sharding
    batch: Sharding
    devices: int

    @classmethod
    def make(cls, devices: int, batch_size: int) -> Placement:
        """One device (`devices` = 1) or a data mesh of the first `devices` devices.

        Raises:
          ValueError: more devices than visible, or a batch they do not split evenly.
        """
        available = jax.devices()
        if not 1 <= devices <= len(available):
            raise ValueError(
                f"TrainConfig.devices = {devices}: {len(available)} device(s) visible "
                f"({available[0].platform})"
            )
        if devices == 1:
            one = SingleDeviceSharding(available[0])
            return cls(one, one, 1)
        if batch_size % devices:
            raise ValueError(
                f"TrainConfig.batch_size {batch_size} does not split over {devices} devices"
            )
        mesh = Mesh(np.asarray(available[:devices]), (DATA_AXIS,))
        return cls(NamedSharding(mesh, P()), NamedSharding(mesh, P(DATA_AXIS)), devices)

    def put_replicated(self, tree: Any) -> Any:
        """Commit every leaf of `tree` to all devices (or the one)."""
        return jax.device_put(tree, self.replicated)

    def put_batch(self, tree: Any) -> Any:
        """Split every (batch-leading) leaf of `tree` over the devices."""
        return jax.device_put(tree, self.batch)
