"""Timing helpers: medians of repeated runs."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def median_time(fn: Callable[[], object], repeat: int = 7, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeat`` runs after ``warmup``."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def row(name: str, seconds: float, ref: float | None = None, extra: str = "") -> str:
    ratio = f"{seconds / ref:6.2f}x" if ref else "       "
    return f"  {name:<44} {seconds * 1e3:9.1f} ms  {ratio}  {extra}"
