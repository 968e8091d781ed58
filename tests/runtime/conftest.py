"""Fixtures shared by the runtime tests: the robot's trained PD gains and control period (the
shipped WBC's: legs 300 / 6, arm 400 / 40, 50 Hz) and the `RobotSpec` built from them, so a test
reads gains from one place instead of repeating the constants."""

import dataclasses

import pytest

from runtime import robot_io
from runtime.manifest import RobotSpec


@dataclasses.dataclass(frozen=True)
class Gains:
    """Per policy joint kp [N m / rad] and kd [N m s / rad], and the control period dt [s]."""

    kp: tuple[float, ...]
    kd: tuple[float, ...]
    dt: float


@pytest.fixture(scope="session")
def gains() -> Gains:
    return Gains(kp=(300.0,) * 12 + (400.0,) * 6, kd=(6.0,) * 12 + (40.0,) * 6, dt=0.02)


@pytest.fixture(scope="session")
def robot_spec(gains) -> RobotSpec:
    """The manifest's robot section for `envs.robot` with those gains."""
    return robot_io.robot_spec(gains.kp, gains.kd, gains.dt)
