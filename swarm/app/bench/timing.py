"""Sample timing shared by the micro-benchmarks: percentiles in µs of nanosecond samples."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def percentiles_us(samples_ns: list[int]) -> dict[str, float]:
    a = np.asarray(samples_ns, dtype=np.float64) * 1e-3
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99))}


def time_calls(fn: Callable[[], object], *, samples: int, warmup: int) -> list[int]:
    """Nanoseconds of each of ``samples`` calls of ``fn``, after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(samples):
        t0 = time.perf_counter_ns()
        fn()
        out.append(time.perf_counter_ns() - t0)
    return out
