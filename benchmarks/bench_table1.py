"""The full table1 experiment, 2 workers: its 48 frames of seed 0 from a cold frame cache
and from a warm one, then the issue's targets on the ten evaluation seeds 0-9 (480
frames, every method): cold <= 6 min, warm <= 2 min, peak worker memory <= 500 MB.

Cold means an empty frame cache (every frame rendered, every stereo range computed);
warm, the same cache again into a new run folder (frames and ranges reused, every method
run). The compiled loops are cached by numba either way. The 480-frame runs take 10-20
minutes on a shared two-core machine.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from benchmarks.common import row
from harness.runner import run_experiment

#: The issue's bounds on ``harness run table1 --seeds 0-9`` with 2 workers.
COLD_TARGET_S = 360.0
WARM_TARGET_S = 120.0
MEMORY_TARGET_MB = 500.0


def _run(out: Path, cache: Path, seeds: list[int] | None = None) -> tuple[float, float]:
    """Seconds of one run and its peak worker memory (MB, from the manifest)."""
    t0 = time.perf_counter()
    run_experiment("table1", seeds=seeds, out=out, workers=2, cache_root=cache, quiet=True)
    seconds = time.perf_counter() - t0
    manifest = json.loads((out / "manifest.json").read_text())
    return seconds, float(manifest["timings"]["peak_worker_memory_mb"] or 0.0)


def main() -> None:
    print("table1: 48 frames x 9 methods, 2 workers")
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        cold, _ = _run(Path(tmp) / "cold", cache)
        print(row("cold frame cache (render + pipeline)", cold))
        warm, _ = _run(Path(tmp) / "warm", cache)
        print(row("warm frame cache (pipeline only)", warm))
    print("table1 --seeds 0-9: 480 frames x 9 methods, 2 workers (the issue's targets)")
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        seeds = list(range(10))
        cold, cold_mb = _run(Path(tmp) / "cold", cache, seeds)
        print(row("target: cold frame cache", cold, COLD_TARGET_S,
                  f"against {COLD_TARGET_S:g} s", target=1.0))
        warm, warm_mb = _run(Path(tmp) / "warm", cache, seeds)
        print(row("target: warm frame cache", warm, WARM_TARGET_S,
                  f"against {WARM_TARGET_S:g} s", target=1.0))
        peak = max(cold_mb, warm_mb)
        print(row("target: peak worker memory", peak, MEMORY_TARGET_MB,
                  f"cold {cold_mb:.0f} MB, warm {warm_mb:.0f} MB", target=1.0, unit="MB"))
