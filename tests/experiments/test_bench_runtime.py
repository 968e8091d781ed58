"""`experiments/bench_runtime.py` on the shipped artifact, in miniature: every section runs and
reports the numbers its JSON promises (the real numbers come from the script's defaults)."""

import json

import numpy as np

from experiments import bench_runtime as bench


def test_percentiles():
    p = bench.percentiles([0.001] * 99 + [0.010])
    assert p["p50_ms"] == 1.0 and p["max_ms"] == 10.0 and p["n"] == 100
    assert 1.0 < p["p99_ms"] <= 10.0


def test_presets_pick_the_targets():
    cpu, full = bench.PRESETS["cpu"](), bench.PRESETS["full"]()
    assert cpu.targets == bench.CPU_TARGETS and full.targets == ()


def test_small_run_writes_every_section(tmp_path, monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "")  # pin_one_core appends to it
    out = tmp_path / "bench.json"
    argv = ["--steps", "50", "--parity-steps", "40", "--targets", "13", "--episode-seconds",
            "1.0", "--measure-seconds", "0.5", "--core", "-1", "--out", str(out)]  # fmt: skip
    assert bench.main(argv) == 0
    res = json.loads(out.read_text())
    for part in ("step", "artifact_policy"):
        lat = res["latency"][part]
        assert lat["n"] == 50 and 0 < lat["p50_ms"] <= lat["p99_ms"]
    assert res["parity"]["steps"] == 40 and res["parity"]["pass"]
    s = res["sim2sim"]
    assert [r["target"] for r in s["targets"]] == [13]
    assert np.isfinite(s["mujoco_err_cm"] if "mujoco_err_cm" in s else s["mujoco_median_err_cm"])
    assert s["mjx_median_err_cm"] > 0 and s["falls"] == 0
