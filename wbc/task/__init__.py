"""The whole-body command-tracking task: the environment the WBC is trained in, and the pure
observation and action maps its deploy-time step shares.

Modules: `config` (frozen configs), `commands` (command frame and sampling), `kinematics`,
`observation`, `actions`, `rewards` (reward wiring), `env` (`WholeBodyEnv`), `deploy` (the pure
deploy-time step).
"""

# merge shim: re-exports for importers outside this change; the lead rewrites them
from wbc.task.commands import EETrajectory, command_frame
from wbc.task.config import (
    ARM_PRIORS,
    FALL_HEIGHT,
    FALL_UPRIGHT,
    MODES,
    ArmPrior,
    CommandConfig,
    Mode,
    RandomizationConfig,
    RewardScales,
    RewardShape,
    TaskConfig,
    reward_term_names,
)
from wbc.task.env import WBCInfo, WholeBodyEnv, make_env, make_randomization_fn
from wbc.task.kinematics import Kinematics
from wbc.task.observation import nominal_parameters

__all__ = [
    "ARM_PRIORS",
    "FALL_HEIGHT",
    "FALL_UPRIGHT",
    "MODES",
    "ArmPrior",
    "CommandConfig",
    "EETrajectory",
    "Kinematics",
    "Mode",
    "RandomizationConfig",
    "RewardScales",
    "RewardShape",
    "TaskConfig",
    "WBCInfo",
    "WholeBodyEnv",
    "command_frame",
    "make_env",
    "make_randomization_fn",
    "nominal_parameters",
    "reward_term_names",
]
