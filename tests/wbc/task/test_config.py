"""wbc.task.config: validation errors, named reward terms, the smoke variant, the deploy-time
arm residual gain."""

import dataclasses

import pytest

from wbc.command import CommandLimits
from wbc.task.config import CommandConfig, RandomizationConfig, RewardScales, TaskConfig


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: TaskConfig(mode="legs_only"), "mode"),
        (lambda: TaskConfig(ctrl_dt=0.013, sim_dt=0.005), "multiple"),
        (lambda: TaskConfig(obs_history=0), "obs_history"),
        (lambda: TaskConfig(arm_prior="learned"), "arm_prior"),
        (lambda: TaskConfig(arm_residual_scale=-0.1), "arm_residual_scale"),
        (lambda: CommandConfig(ee_radius=(0.9, 0.3)), "ee_radius"),
        (lambda: CommandConfig(zero_twist_prob=1.5), "zero_twist_prob"),
        (lambda: CommandConfig(top_down_prob=-0.1), "top_down_prob"),
        (lambda: CommandConfig(gripper_close_prob=2.0), "gripper_close_prob"),
        (lambda: RandomizationConfig(ee_force_max=-1.0), "ee_force_max"),
        (lambda: RandomizationConfig(ee_force_prob=1.5), "ee_force_prob"),
        (lambda: CommandLimits(vx=(0.2, 0.8)), "contain 0"),
    ],
)
def test_invalid_configs_raise_clear_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_unknown_reward_term_is_a_type_error():
    with pytest.raises(TypeError):
        RewardScales(tracking_velocity=1.0)  # type: ignore[call-arg]


def test_smoke_config_is_short():
    cfg = TaskConfig().smoke()
    assert cfg.episode_length == 100
    assert dataclasses.replace(cfg, mode="decoupled").mode == "decoupled"


def test_arm_residual_gain_scales_the_residual_and_names_bad_values():
    cfg = TaskConfig()
    assert cfg.with_arm_residual_gain(1.0) is cfg
    assert cfg.with_arm_residual_gain(0.5).arm_residual_scale == pytest.approx(
        0.5 * cfg.arm_residual_scale
    )
    assert cfg.with_arm_residual_gain(0.0).arm_residual_scale == 0.0
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="arm_residual_gain must be >= 0"):
            cfg.with_arm_residual_gain(bad)
    pure_rl = dataclasses.replace(cfg, arm_prior="none")
    assert pure_rl.with_arm_residual_gain(1.0) is pure_rl
    with pytest.raises(ValueError, match="needs an IK arm prior"):
        pure_rl.with_arm_residual_gain(0.0)
