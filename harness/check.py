"""``harness check``: compare a run's metrics with a committed baseline.

A baseline is JSON::

    {"experiment": "table1-ci",
     "tolerance": {"false_negatives": 1, "false_positives": 2},
     "metrics": {"variable": {"false_negatives": 1, "false_positives": 0}, ...}}

Every metric named in ``[metrics]`` of the experiment says whether lower or higher is
better; a run regresses when a metric is worse than the baseline by more than its
tolerance. Improvements are reported, never failures.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from reports.tables import recognition_table


def run_metrics(run_dir: str | Path) -> tuple[str, dict, dict]:
    """(experiment name, per-method metrics, metric directions) of a run."""
    run = Path(run_dir)
    if not (run / "results.csv").exists():
        raise FileNotFoundError(f"no results.csv in {run}")
    manifest = json.loads((run / "manifest.json").read_text())
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    table = recognition_table(results, with_paper=False).set_index("method")
    directions = manifest["config"].get("metrics", {})
    metrics = {m: {k: int(table.loc[m, k]) for k in directions} for m in table.index}
    return manifest["experiment"], metrics, directions


def make_baseline(run_dir: str | Path, tolerance: dict) -> dict:
    name, metrics, _ = run_metrics(run_dir)
    return {"experiment": name, "tolerance": tolerance, "metrics": metrics}


def check(run_dir: str | Path, baseline_path: str | Path) -> tuple[bool, list[str]]:
    """Return (passed, report lines)."""
    baseline = json.loads(Path(baseline_path).read_text())
    name, metrics, directions = run_metrics(run_dir)
    lines = []
    if baseline.get("experiment") != name:
        return False, [f"baseline is for {baseline.get('experiment')!r}, run is {name!r}"]
    ok = True
    tol = baseline.get("tolerance", {})
    for method, expected in baseline["metrics"].items():
        if method not in metrics:
            ok = False
            lines.append(f"  {method}: missing from the run")
            continue
        for metric, base in expected.items():
            got = metrics[method][metric]
            sense = directions.get(metric, "lower")
            worse = got - base if sense == "lower" else base - got
            t = tol.get(metric, 0)
            if worse > t:
                ok = False
                mark = "REGRESSED"
            elif worse < 0:
                mark = "improved"
            else:
                mark = "ok"
            lines.append(f"  {method:<10} {metric:<16} baseline {base:>4}  run {got:>4}  "
                         f"(tolerance {t}, {sense} is better)  {mark}")
    head = "check passed" if ok else "check FAILED: quality regressed"
    return ok, [f"{head}: {name} against {baseline_path}", *lines]
