"""Timing helpers shared by the benchmark scripts and their anchors."""

from __future__ import annotations

import statistics
import sys
import time
import traceback
from collections.abc import Callable
from typing import Any

_T0 = time.perf_counter()


def log(*parts) -> None:
    """Progress with elapsed seconds on stderr, so a log cut by a time limit shows where the time
    went (stdout stays the JSON result)."""
    print(f"[{time.perf_counter() - _T0:6.1f} s]", *parts, file=sys.stderr, flush=True)


def latency_stats(times_s: list[float]) -> dict[str, float]:
    """Median, p90 and min of call times [s], in ms, and the count."""
    ms = sorted(t * 1e3 for t in times_s)
    return {
        "median_ms": statistics.median(ms),
        "p90_ms": ms[min(len(ms) - 1, int(0.9 * len(ms)))],
        "min_ms": ms[0],
        "n": len(ms),
    }


def time_calls(fn: Callable[[], Any], iters: int, warmup: int) -> dict[str, float]:
    """`latency_stats` of `iters` calls of `fn` (a jax computation, waited for each time) after
    `warmup` untimed ones (compilation)."""
    import jax

    for _ in range(warmup):
        jax.block_until_ready(fn())
    times = []
    for _ in range(iters):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return latency_stats(times)


def error_record(e: Exception) -> dict[str, str]:
    """A failed measurement as JSON: the error and the tail of its traceback."""
    return {"error": f"{type(e).__name__}: {e}"[:2000], "traceback": traceback.format_exc()[-3000:]}


def guarded(fn: Callable[..., dict], *args) -> dict[str, Any]:
    """`fn(*args)`, or its `error_record` (logged), so one failing measurement does not end a
    benchmark run."""
    try:
        return fn(*args)
    except Exception as e:
        err = error_record(e)
        log(f"failed: {err['error'][:300]}")
        return err
