"""One smoke training run shared by the train, checkpoint and policy tests (compiles once)."""

from __future__ import annotations

import dataclasses
import importlib

import pytest


def _train_skill():
    return importlib.import_module("experiments.train_skill")


@pytest.fixture(scope="session")
def train_skill():
    """The `experiments/train_skill.py` module."""
    return _train_skill()


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory, train_skill):
    """`train_skill.py --preset smoke --synthetic` into a temp folder: (cfg, summary)."""
    root = tmp_path_factory.mktemp("skill_smoke")
    cfg = dataclasses.replace(
        train_skill.get_config("smoke"),
        runs_dir=root / "runs",
        cache_dir=root / "cache",
        data=root / "data",
        quiet=True,
    )
    summary = train_skill.main(cfg)
    return cfg, summary
