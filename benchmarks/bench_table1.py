"""The full table1 experiment: from a cold frame cache and from a warm one."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from benchmarks.common import row
from harness.runner import run_experiment


def main() -> None:
    print("table1: 48 frames x 9 methods, 2 workers")
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        t0 = time.perf_counter()
        run_experiment("table1", out=Path(tmp) / "cold", workers=2, cache_root=cache,
                       quiet=True)
        print(row("cold frame cache (render + pipeline)", time.perf_counter() - t0))
        t0 = time.perf_counter()
        run_experiment("table1", out=Path(tmp) / "warm", workers=2, cache_root=cache,
                       quiet=True)
        print(row("warm frame cache (pipeline only)", time.perf_counter() - t0))
