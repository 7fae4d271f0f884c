"""``harness report``: gather a run's results and example frames, hand them to reports."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from reports.recognition import write_report
from scenes.cache import FrameCache
from scenes.frame import load_frame


def _panel(run: Path, cache: FrameCache, row: pd.Series, method: str, title: str) -> dict | None:
    task = run / "tasks" / f"{row['scene_hash']}.json"
    path = cache.root / "frames" / row["scene_hash"][:2] / row["scene_hash"]
    if not task.exists() or not path.with_suffix(".json").exists():
        return None
    data = json.loads(task.read_text())
    frame = load_frame(path)
    cands = [{"ends": c["ends"], "correct": ok}
             for c, ok in zip(data["candidates"][method], data["correct"][method], strict=True)]
    truth = [r["axis_px"] for r in frame.records if r["kind"] == "ordnance"]
    return {"image": frame.left, "candidates": cands, "truth": truth, "title": title}


def example_panels(run_dir: str | Path, cache_root: str | Path | None = None,
                   method: str = "variable") -> list[dict]:
    """Two frames like the paper's Fig. 7: a correct detection at close range, and one at
    medium range, preferring one with a false positive."""
    run = Path(run_dir)
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    manifest = json.loads((run / "manifest.json").read_text())
    cache = FrameCache(cache_root or manifest.get("frame_cache"))
    rows = results[results["method"] == method]
    if rows.empty:
        method = results["method"].iloc[0]
        rows = results[results["method"] == method]
    found = rows[rows["true_positives"] > 0].sort_values("range_m")
    picks = []
    if not found.empty:
        picks.append((found.iloc[0], f"{method}: correct detection at "
                                     f"{found.iloc[0]['range_m']:.1f} m"))
    medium = rows[(rows["range_m"] > 10) & (rows["range_m"] < 20)]
    with_fp = medium[medium["false_positives"] > 0]
    pool = with_fp if not with_fp.empty else medium
    if not pool.empty:
        r = pool.iloc[0]
        picks.append((r, f"{method}: {r['range_m']:.1f} m, {int(r['true_positives'])} correct,"
                         f" {int(r['false_positives'])} false"))
    panels = [_panel(run, cache, r, method, t) for r, t in picks]
    return [p for p in panels if p is not None]


def report_run(run_dir: str | Path, cache_root: str | Path | None = None) -> Path:
    return write_report(run_dir, panels=example_panels(run_dir, cache_root))
