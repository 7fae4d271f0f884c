"""``make bench``: every benchmark, or those named on the command line."""

from __future__ import annotations

import sys

from benchmarks import bench_canny, bench_render, bench_stereo, bench_table1

BENCHES = {"canny": bench_canny.main, "stereo": bench_stereo.main,
           "render": bench_render.main, "table1": bench_table1.main}

if __name__ == "__main__":
    names = sys.argv[1:] or list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        sys.exit(f"unknown benchmark(s) {unknown}; known: {sorted(BENCHES)}")
    for name in names:
        BENCHES[name]()
        print()
