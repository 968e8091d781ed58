"""The WBC command: the whole-body controller's public input.

A command is a base twist in the base's yaw frame, a 6-DoF end-effector pose w.r.t. the arm base
expressed in a gravity-aligned frame that follows the base yaw (as VBC does, so pitching or
lowering the trunk changes where the arm base is but not what the command means), and a gripper
closure. Teleop, scripted experts, skills and the planner's navigation skill all produce this.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

# Layout of `Command.to_array()`: twist(3) + ee_pos(3) + ee_quat(4, wxyz) + gripper(1).
COMMAND_SIZE = 11
# A gripper command at or above this closes the jaws (0 open, 1 shut; learned skills emit values
# in between).
GRIPPER_CLOSED = 0.5


@struct.dataclass
class Command:
    """Whole-body command.

    Attributes:
      base_twist: (..., 3) vx [m/s], vy [m/s], yaw rate [rad/s] in the base yaw frame.
      ee_pos: (..., 3) EE position [m] w.r.t. the arm base, in the yaw-aligned, gravity-aligned frame.
      ee_quat: (..., 4) EE orientation (w, x, y, z) in that same frame.
      gripper: (...,) 0 = open, 1 = closed.
    """

    base_twist: jax.Array
    ee_pos: jax.Array
    ee_quat: jax.Array
    gripper: jax.Array

    def to_array(self) -> jax.Array:
        """Flat (..., 11) vector in the layout of COMMAND_SIZE."""
        xp = jnp if isinstance(self.base_twist, jax.Array) else np
        return xp.concatenate(
            [self.base_twist, self.ee_pos, self.ee_quat, xp.asarray(self.gripper)[..., None]],
            axis=-1,
        )

    @classmethod
    def from_array(cls, x: jax.Array) -> Command:
        """Inverse of `to_array`."""
        if x.shape[-1] != COMMAND_SIZE:
            raise ValueError(
                f"command vector must have {COMMAND_SIZE} entries, got shape {x.shape}"
            )
        return cls(
            base_twist=x[..., 0:3], ee_pos=x[..., 3:6], ee_quat=x[..., 6:10], gripper=x[..., 10]
        )


@dataclasses.dataclass(frozen=True)
class CommandLimits:
    """Ranges of the commands the WBC is trained on (VBC's b1z1_config, widened in vy).

    Teleop and skills clip to these; the training task samples within them.
    """

    vx: tuple[float, float] = (-0.8, 0.8)
    vy: tuple[float, float] = (-0.4, 0.4)
    yaw_rate: tuple[float, float] = (-1.0, 1.0)

    def __post_init__(self):
        for f in dataclasses.fields(self):
            lo, hi = getattr(self, f.name)
            if not lo <= 0.0 <= hi:
                raise ValueError(f"CommandLimits.{f.name}={lo, hi} must contain 0 (lo <= 0 <= hi)")

    def clip_twist(self, twist: jax.Array) -> jax.Array:
        """Clip a (..., 3) twist to the limits."""
        lo = jnp.array([self.vx[0], self.vy[0], self.yaw_rate[0]])
        hi = jnp.array([self.vx[1], self.vy[1], self.yaw_rate[1]])
        return jnp.clip(twist, lo, hi)


def stand_still(ee_pos=(0.45, 0.0, 0.25), gripper: float = 0.0) -> Command:
    """A zero-twist command holding the EE in front of the arm base, gripper open."""
    return Command(
        base_twist=jnp.zeros(3),
        ee_pos=jnp.asarray(ee_pos, dtype=jnp.float32),
        ee_quat=jnp.array([1.0, 0.0, 0.0, 0.0]),
        gripper=jnp.asarray(gripper, dtype=jnp.float32),
    )


# The loop's high-level command entries (the WBC artifact's `command/<key>` inputs) by Command
# field; "twist" is the entry the safety gate zeroes when commands go stale.
COMMAND_KEYS = {
    "base_twist": "twist",
    "ee_pos": "ee_pos",
    "ee_quat": "ee_quat",
    "gripper": "gripper",
}
TWIST_KEY = COMMAND_KEYS["base_twist"]


def command_inputs(command: Command) -> dict[str, np.ndarray]:
    """A Command as the loop's high-level command mapping."""
    return {
        key: np.atleast_1d(np.asarray(getattr(command, field), np.float32))
        for field, key in COMMAND_KEYS.items()
    }


def command_from_inputs(cmd: Mapping[str, np.ndarray]) -> Command:
    return Command(
        base_twist=np.asarray(cmd[TWIST_KEY], np.float32).reshape(3),
        ee_pos=np.asarray(cmd["ee_pos"], np.float32).reshape(3),
        ee_quat=np.asarray(cmd["ee_quat"], np.float32).reshape(4),
        gripper=np.float32(np.asarray(cmd["gripper"]).reshape(-1)[0]),
    )
