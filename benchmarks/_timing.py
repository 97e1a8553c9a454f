"""The benchmarks' timing helper."""

from __future__ import annotations

import time

import numpy as np

__all__ = ["median_time_us"]


def median_time_us(fn, repeats: int, warmup: int = 20) -> float:
    """Median wall time of ``fn()`` in microseconds, over ``repeats`` calls after ``warmup``."""
    for _ in range(warmup):
        fn()
    times = np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter()
        fn()
        times[k] = time.perf_counter() - t0
    return float(np.median(times) * 1e6)
