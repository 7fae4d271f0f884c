"""``make bench``: every benchmark, or those named on the command line.

``python -m benchmarks [name ...] [--json PATH]`` prints each row as a ratio against the
peer measured in the same run, with absolute times, and writes all rows, with the machine
and library versions, to ``benchmarks/results.json`` (or PATH).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

from benchmarks import common

BENCHES = {
    "canny": "benchmarks.bench_canny",
    "eval": "benchmarks.bench_eval",
    "stereo": "benchmarks.bench_stereo",
    "render": "benchmarks.bench_render",
    "table1": "benchmarks.bench_table1",
}
DEFAULT_JSON = Path(__file__).with_name("results.json")


def _git_revision() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, check=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("numpy", "scipy", "opencv-python-headless", "opencv-python",
                 "scikit-image"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("names", nargs="*", metavar="name",
                        help=f"benchmarks to run (default: all of {', '.join(BENCHES)})")
    parser.add_argument("--json", type=Path, default=DEFAULT_JSON, metavar="PATH",
                        help=f"where to write the rows (default: {DEFAULT_JSON})")
    args = parser.parse_args(argv)
    names = args.names or list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        parser.error(f"unknown benchmark(s) {unknown}; known: {sorted(BENCHES)}")
    started = time.time()
    for name in names:
        common.CURRENT["bench"] = name
        importlib.import_module(BENCHES[name]).main()
        print()
    record = {"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
              "seconds": time.time() - started, "benches": names,
              "git_revision": _git_revision(), "machine": platform.machine(),
              "cpus": os.cpu_count(), "versions": _versions(), "rows": common.RESULTS}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.json.with_name(args.json.name + ".tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(args.json)  # atomic: a killed run leaves the previous file whole
    print(f"{len(common.RESULTS)} rows written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
