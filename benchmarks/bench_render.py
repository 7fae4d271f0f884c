"""Frame rendering: one 750x500 stereo frame with all ground truth (warm), per step, and
16 table1 frames from a cold cache with 2 worker processes (start-up, rendering, saving).

The peer is the GL colour+depth pass of the left view, measured inside the same frames:
the frame's ratio to it says how many such passes' worth of time a frame costs (the two
views need two, so 2x is the floor on this renderer).
"""

from __future__ import annotations

import tempfile
import time
from collections import defaultdict

import numpy as np

from benchmarks.common import row
from harness.executor import run_tasks
from harness.tasks import render_frame
from scenes.families import family_specs
from scenes.render import render

#: Frames of the cold-cache run (16: the whole benchmark stays under a minute on a
#: shared two-core machine; 48 took 40-50 s alone).
COLD_FRAMES = 16
#: The timing key of the peer pass (see scenes.render.render's ``timings``).
PEER = "pass: left colour+depth"


def _frame_steps(family: str, count: int) -> tuple[float, dict[str, float]]:
    """Median frame time and median time of each step over ``count`` warm frames."""
    specs = family_specs(family, count + 1, seed=123)
    render(specs[0])  # context, shaders, texture upload
    totals, steps = [], defaultdict(list)
    for spec in specs[1:]:
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        render(spec, timings=timings)
        totals.append(time.perf_counter() - t0)
        for name, seconds in timings.items():
            steps[name].append(seconds)
    return float(np.median(totals)), {k: float(np.median(v)) for k, v in steps.items()}


def main() -> None:
    for family in ("table1", "dotplane"):
        frame, steps = _frame_steps(family, 7)
        peer = steps[PEER]
        passes = sum(name.startswith("pass:") for name in steps)
        print(f"render: 750x500 {family} stereo frame with all ground truth "
              "(median of 7, after the first)")
        print(row("GL colour+depth pass, left view (peer)", peer))
        print(row("one frame", frame, peer, f"{passes} GL passes"))
        for name, seconds in steps.items():
            print(row(f"  {name}", seconds, peer))
    with tempfile.TemporaryDirectory() as root:
        jobs = [(s.to_dict(), root) for s in family_specs("table1", COLD_FRAMES, seed=321)]
        t0 = time.perf_counter()
        for _ in run_tasks(render_frame, jobs, workers=2, quiet=True):
            pass
        print(row(f"table1, {COLD_FRAMES} frames, cold cache, 2 workers",
                  time.perf_counter() - t0))
