"""Timing helpers: medians of repeated runs, rows printed as ratios against a peer measured
in the same run, and every row recorded for the JSON file ``python -m benchmarks`` writes."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

#: Every row printed by :func:`row` in this process, in order (dumped by ``__main__``).
RESULTS: list[dict] = []
#: The benchmark now running; ``__main__`` sets it so that rows know where they belong.
CURRENT = {"bench": ""}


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


def interleaved_times(fns: dict[str, Callable[[], object]], repeat: int = 9,
                      warmup: int = 1) -> dict[str, float]:
    """Median wall times of several functions run round-robin (``a b c a b c ...``).

    On a shared machine the load drifts during a run; taking turns exposes every function
    to the same drift, so the ratio of two medians is steadier than with one function
    timed after the other.
    """
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():
            t = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t)
    return {k: float(np.median(v)) for k, v in times.items()}


def row(name: str, seconds: float, ref: float | None = None, extra: str = "", *,
        target: float | None = None, unit: str = "s", holds: bool = True) -> str:
    """One result line: absolute time, ratio to the peer ``ref`` (seconds, measured in
    the same run) when given, and free text. With ``target`` the row is one of the
    issue's targets, ``seconds / ref <= target`` (and ``holds``, the target's other
    conditions), and says whether it is met. A row of
    another quantity gives its ``unit`` (``"MB"``: ``seconds`` and ``ref`` are then
    megabytes). The row is also appended to :data:`RESULTS`."""
    ratio = f"{seconds / ref:6.2f}x" if ref else "       "
    record = {"bench": CURRENT["bench"], "name": name.strip(), "seconds": seconds,
              "ref_seconds": ref, "ratio": seconds / ref if ref else None,
              "extra": extra.strip()}
    if unit != "s":
        record["unit"] = unit
    if target is not None:
        met = bool(ref) and seconds / ref <= target and holds
        record.update(target=target, met=met)
        extra = f"target <= {target:g}x: {'met' if met else 'NOT MET'}  {extra}"
    RESULTS.append(record)
    value = f"{seconds * 1e3:9.1f} ms" if unit == "s" else f"{seconds:9.1f} {unit}"
    return f"  {name:<44} {value}  {ratio}  {extra}"
