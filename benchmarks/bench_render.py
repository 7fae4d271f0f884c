"""Frame rendering: one 750x500 stereo frame with all ground truth (warm), and the
48-frame table1 set from a cold cache with 2 workers."""

from __future__ import annotations

import tempfile
import time

from benchmarks.common import median_time, row
from harness.executor import run_tasks
from harness.tasks import render_frame
from scenes.families import family_specs
from scenes.render import render


def main() -> None:
    specs = family_specs("table1", 8, seed=123)
    render(specs[0])  # context, shaders, texture upload
    it = iter(specs[1:] * 3)
    t = median_time(lambda: render(next(it)), 7, warmup=0)
    print("render: 750x500 stereo frame, left+right colour, depth, segmentation, edges")
    print(row("one frame (median of 7, after the first)", t))
    with tempfile.TemporaryDirectory() as root:
        jobs = [(s.to_dict(), root) for s in family_specs("table1", 48, seed=321)]
        t0 = time.perf_counter()
        for _ in run_tasks(render_frame, jobs, workers=2, quiet=True):
            pass
        print(row("table1, 48 frames, cold cache, 2 workers", time.perf_counter() - t0))
