"""Frame rendering: one 750x500 stereo frame with all ground truth (warm), per step, and
16 table1 frames from a cold cache with 2 worker processes (start-up, rendering, saving).

The peer is the left view's multisampled colour pass, measured inside the same frames:
the frame's ratio to it says how many such passes' worth of time a frame costs (the two
views need two, so 2x is the floor on this renderer). The table1 frames at the default
clutter (thousands of rocks and the distractors, merged into two meshes) are also timed
against bare ground (``clutter=0``: terrain and the object only), interleaved frame by
frame so that both see the same load.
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
#: The issue's bound on one default table1 frame with all ground truth, seconds.
FRAME_TARGET_S = 0.6
#: The timing key of the peer pass (see scenes.render.render's ``timings``).
PEER = "pass: left colour, multisampled"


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


def _clutter_cost(count: int) -> tuple[float, float, list[int]]:
    """Median table1 frame times at the default clutter and on bare ground, interleaved,
    and the mean number of rocks per frame in the size classes ``ROCK_CLASSES_M``."""
    dense = family_specs("table1", count, seed=123)
    bare = family_specs("table1", count, seed=123, clutter=0.0)
    times: dict[str, list[float]] = {"dense": [], "bare": []}
    rocks = np.zeros(len(ROCK_CLASSES_M) - 1)
    for d, b in zip(dense, bare, strict=True):
        for key, spec in (("dense", d), ("bare", b)):
            t0 = time.perf_counter()
            frame = render(spec)
            times[key].append(time.perf_counter() - t0)
            if key == "dense":
                rec = next(r for r in frame.records if r["kind"] == "clutter")
                rocks += np.histogram(rec["diameters_m"], ROCK_CLASSES_M)[0] / count
    return float(np.median(times["dense"])), float(np.median(times["bare"])), rocks.tolist()


#: Rock size classes (footprint diameter, metres) of the clutter count.
ROCK_CLASSES_M = (0.04, 0.08, 0.16, 0.23, 0.5, 1.0)


def main() -> None:
    for family in ("table1", "dotplane"):
        frame, steps = _frame_steps(family, 7)
        peer = steps.get(PEER, steps.get("pass: left colour+depth"))  # not multisampled
        passes = sum(name.startswith("pass:") for name in steps)
        print(f"render: 750x500 {family} stereo frame with all ground truth "
              "(median of 7, after the first)")
        print(row("GL multisampled colour pass, left view (peer)", peer))
        print(row("one frame", frame, peer, f"{passes} GL passes"))
        for name, seconds in steps.items():
            print(row(f"  {name}", seconds, peer))
    dense, bare, rocks = _clutter_cost(7)
    print(row("target: one default table1 frame", dense, FRAME_TARGET_S,
              f"against {FRAME_TARGET_S:g} s (median of 7)", target=1.0))
    print("render: table1 frame at the default clutter against bare ground (median of 7, "
          "interleaved)")
    print(row("table1 frame, clutter=0 (peer)", bare))
    classes = ", ".join(f"{lo:g}-{hi:g} m: {n:.0f}" for lo, hi, n in
                        zip(ROCK_CLASSES_M[:-1], ROCK_CLASSES_M[1:], rocks, strict=True))
    print(row("table1 frame, default clutter", dense, bare, f"rocks per frame {classes}"))
    with tempfile.TemporaryDirectory() as root:
        jobs = [(s.to_dict(), root) for s in family_specs("table1", COLD_FRAMES, seed=321)]
        t0 = time.perf_counter()
        for _ in run_tasks(render_frame, jobs, workers=2, quiet=True):
            pass
        print(row(f"table1, {COLD_FRAMES} frames, cold cache, 2 workers",
                  time.perf_counter() - t0))
