"""The full whole-body env step vmapped over 128 envs runs on CPU (issue 27; issue 2's deadlock).

jax 0.10.2 was reported to park every thread on a futex executing this step at >= 128 envs
(docs/notes/cpu-deadlock.md). The check runs the reported path (`experiments/bench_env.py`,
domain-randomised models, the jitted scan) in a child process under a timeout, so a deadlock
fails the test instead of hanging the suite. One control step keeps the run short; the compile
is most of it.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# A healthy run compiles and steps in minutes on the 2-core machines even when shared; a deadlock
# never finishes.
TIMEOUT_S = 480


# Reproduced on 2026-12-18 (2-core machine, jax 0.10.2, idle at the time): the child sat at 0 % CPU
# in `block_until_ready` (absl futex wait in jax::AwaitBuffersReady) after its compile, so the
# defect is real and unfixed (docs/notes/cpu-deadlock.md); the test records it without failing
# the suite until the fix lands, and passes (XPASS) where the step finishes.
@pytest.mark.xfail(
    reason="issue 27: the >= 128-env CPU env step can deadlock on jax 0.10.2", strict=False
)
def test_full_env_step_runs_at_128_envs_on_cpu(tmp_path):
    out = tmp_path / "bench.jsonl"
    cmd = [sys.executable, str(ROOT / "experiments" / "bench_env.py"), "--num-envs", "128",
           "--steps", "1", "--repeats", "1", "--out", str(out)]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu")
    try:
        proc = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True,
                              timeout=TIMEOUT_S)  # fmt: skip
    except subprocess.TimeoutExpired:
        raise AssertionError(
            f"128-env CPU env step did not finish in {TIMEOUT_S} s (the CPU deadlock?)"
        ) from None
    assert proc.returncode == 0, proc.stderr[-2000:]
    (row,) = [json.loads(line) for line in out.read_text().splitlines()]
    assert row["num_envs"] == 128 and row["backend"] == "cpu" and row["finite"]
    assert row["env_steps_per_s"] > 0
