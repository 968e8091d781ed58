"""Fixtures of the evaluation tests: a tiny grid config, one arm_only env and one jitted rollout
of its grid, shared by the grid, rollout and statistics checks."""

import dataclasses

import pytest

from wbc.eval.grid import EvalConfig, make_grid
from wbc.eval.rollout import eval_task, run_grid
from wbc.task.config import TaskConfig
from wbc.task.env import WholeBodyEnv


@pytest.fixture(scope="package")
def cfg():
    return dataclasses.replace(
        EvalConfig().smoke(), episode_seconds=0.6, measure_seconds=0.2, push_at_seconds=0.2
    )


@pytest.fixture(scope="package")
def env(cfg):
    return WholeBodyEnv(eval_task(TaskConfig().smoke(), cfg, "arm_only"))


@pytest.fixture(scope="package")
def rollout(cfg, env):
    grid = make_grid(cfg, env, walk=False)
    return grid, run_grid(env, None, grid, cfg)
