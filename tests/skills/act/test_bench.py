"""bench_skill.py runs at tiny size on CPU and reports every measurement (slow: many compiles)."""

from __future__ import annotations

import importlib
import json

import pytest


@pytest.mark.slow
def test_bench_tiny(tmp_path, monkeypatch):
    bench = importlib.import_module("experiments.bench_skill")
    monkeypatch.setenv("OUT", str(tmp_path))
    cfg = bench.parse_args(["--tiny", "--iters", "2", "--batch-sizes", "4", "--dtypes", "float32"])
    assert cfg == bench.BenchConfig(
        tiny=True, iters=2, warmup=1, batch_sizes=(4,), dtypes=("float32",)
    )
    result = bench.main(cfg)
    ours = result["ours"]["float32"]
    assert ours["inference_device"]["median_ms"] > 0
    assert ours["train_cached"]["4"]["samples_per_s"] > 0
    assert ours["train_end_to_end"]["4"]["samples_per_s"] > 0
    assert "skipped" in result["lerobot"] or "inference" in result["lerobot"]
    partial = json.loads((tmp_path / "bench_skill.partial.json").read_text())
    assert partial["ours"]["float32"]["train_end_to_end"]["4"] == ours["train_end_to_end"]["4"]
    json.dumps(result)
