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
# The deadlock parks every thread (0 % CPU): a child whose CPU time stops growing for this long
# is reported at once instead of at TIMEOUT_S (the compile keeps a core busy all along).
IDLE_S = 60.0


# Reproduced on 2026-12-18 (2-core machine, jax 0.10.2, idle at the time): the child sat at 0 % CPU
# in `block_until_ready` (absl futex wait in jax::AwaitBuffersReady) after its compile, so the
# defect is real and unfixed (docs/notes/cpu-deadlock.md); the test records it without failing
# the suite until the fix lands, and passes (XPASS) where the step finishes.
def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU time [s] of a process (all its threads), or None off Linux."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait(child: subprocess.Popen) -> str:
    """Wait for `child`; "" when it exited, else why it was given up on."""
    import time

    start = last_busy = time.monotonic()
    last_cpu = -1.0
    while child.poll() is None:
        now = time.monotonic()
        if now - start > TIMEOUT_S:
            return f"did not finish in {TIMEOUT_S} s"
        cpu = _cpu_seconds(child.pid)
        if cpu is not None and cpu > last_cpu + 0.5:
            last_cpu, last_busy = cpu, now
        elif cpu is not None and now - last_busy > IDLE_S:
            return f"used no CPU for {IDLE_S:.0f} s after {now - start:.0f} s (all threads parked)"
        time.sleep(2.0)
    return ""


@pytest.mark.xfail(
    reason="issue 27: the >= 128-env CPU env step can deadlock on jax 0.10.2", strict=False
)
def test_full_env_step_runs_at_128_envs_on_cpu(tmp_path):
    out = tmp_path / "bench.jsonl"
    cmd = [sys.executable, str(ROOT / "experiments" / "bench_env.py"), "--num-envs", "128",
           "--steps", "1", "--repeats", "1", "--out", str(out)]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu")
    log = tmp_path / "child.log"  # a file, not a pipe: a full pipe would stall the child
    with log.open("w") as sink, subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=sink,
                                                 stderr=subprocess.STDOUT) as child:  # fmt: skip
        why = _wait(child)
        if why:
            child.kill()
            raise AssertionError(f"128-env CPU env step {why} (the CPU deadlock?)")
    assert child.returncode == 0, log.read_text()[-2000:]
    (row,) = [json.loads(line) for line in out.read_text().splitlines()]
    assert row["num_envs"] == 128 and row["backend"] == "cpu" and row["finite"]
    assert row["env_steps_per_s"] > 0
