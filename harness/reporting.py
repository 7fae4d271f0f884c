"""``harness report``: gather a run's results and example frames, hand them to reports."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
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


def _first_frame(run: Path, cache_root):
    manifest = json.loads((run / "manifest.json").read_text())
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    cache = FrameCache(cache_root or manifest.get("frame_cache"))
    h = results["scene_hash"].iloc[0]
    return load_frame(cache.root / "frames" / h[:2] / h), manifest


def edge_panel(run: Path, cache_root=None) -> dict:
    """The paper's Fig. 3 panel: the first frame and each method's edge map."""
    from harness.config import load_experiment
    from harness.pipeline import frame_range, method_edges

    frame, manifest = _first_frame(run, cache_root)
    exp = load_experiment(manifest["experiment_source"], seed=manifest["seed"])
    range_m, _ = frame_range(frame, exp.pipeline)
    images, titles = [np.clip(frame.left, 0, 1) ** (1 / 2.2)], ["left image"]
    for m in exp.methods:
        res = method_edges(frame, m, exp.pipeline, range_m)
        images.append(res if m.baseline else res.edges)
        titles.append(m.name)
    images.append(frame.edges)
    titles.append("ground truth")
    per_row = 5
    rows = [images[i:i + per_row] for i in range(0, len(images), per_row)]
    names = [titles[i:i + per_row] for i in range(0, len(titles), per_row)]
    while len(rows[-1]) < per_row:
        rows[-1].append(np.zeros_like(frame.left))
        names[-1].append("")
    return {"images": rows, "row_titles": [" / ".join(n for n in r if n) for r in names],
            "col_titles": ["" for _ in range(per_row)]}


def photograph_panel(methods=(1.0, 2.0, 4.0, "variable"), K: float = 13.8) -> dict:
    """scikit-image's photographs with the range a ground plane seen by the default rig
    would have (fx scaled to the photo's height), edges at sigma 1, 2, 4 and K / R."""
    from skimage import color, data

    from rangescale import canny, scale_from_range
    from scenes.rig import build_rig
    from scenes.spec import RigSpec

    rows, names = [], []
    for name in ("camera", "astronaut", "coffee"):
        img = getattr(data, name)()
        grey = color.rgb2gray(img) if img.ndim == 3 else img / 255.0
        h, w = grey.shape
        rig = build_rig(RigSpec(width=w, height_px=h, fx=700.0 * h / 500.0))
        cam = rig.camera
        dz = (cam.rays() @ rig.left_pose[:3, :3].T)[..., 2]
        depth = np.where(dz < 0, -rig.left_pose[2, 3] / np.minimum(dz, -1e-9), np.nan)
        range_m = depth * cam.ray_norm()
        row = [grey]
        for m in methods:
            sigma = (scale_from_range(range_m, K * h / 500.0).sigma if m == "variable"
                     else float(m))
            row.append(canny(grey, sigma))
        rows.append(row)
        names.append(name)
    return {"images": rows, "row_titles": names,
            "col_titles": ["photograph", *[f"sigma {m}" for m in methods]]}


def corner_panel(run: Path, cache_root=None) -> dict:
    """The paper's Fig. 6 panel: corners of each method marked on the first frame."""
    import cv2

    from harness.config import load_experiment
    from harness.pipeline import frame_range, method_sigma
    from rangescale import detect_corners

    frame, manifest = _first_frame(run, cache_root)
    exp = load_experiment(manifest["experiment_source"], seed=manifest["seed"])
    range_m, _ = frame_range(frame, exp.pipeline)
    base = 0.6 * np.clip(frame.left, 0, 1) ** (1 / 2.2)
    images, titles = [np.clip(frame.left, 0, 1) ** (1 / 2.2)], ["left image"]
    for m in exp.methods[:2]:
        c = detect_corners(frame.left, method_sigma(frame, m, exp.pipeline, range_m),
                           bank=exp.pipeline.bank)
        marked = base.copy()
        for r, col in c:
            cv2.circle(marked, (int(col), int(r)), 3, 1.0, 1)
        images.append(marked)
        titles.append(f"sigma {m.name}: {len(c)} corners")
    return {"images": [images], "row_titles": [""], "col_titles": titles}


def salience_panel(run: Path, cache_root=None, top: int = 15) -> dict:
    """The top chains of the first frame by image strength and by range strength."""
    from harness.config import load_experiment
    from harness.pipeline import frame_range, method_edges
    from rangescale.chains import link_edges
    from rangescale.salience import chain_salience

    frame, manifest = _first_frame(run, cache_root)
    exp = load_experiment(manifest["experiment_source"], seed=manifest["seed"])
    range_m, _ = frame_range(frame, exp.pipeline)
    res = method_edges(frame, exp.methods[0], exp.pipeline, range_m)
    chains = link_edges(res.edges)
    sal = chain_salience(chains, res.magnitude, res.orientation, range_m, frame.rig["fx"])
    base = 0.5 * np.clip(frame.left, 0, 1) ** (1 / 2.2)
    images, titles = [], []
    for col in ("strength_px", "strength_m"):
        img = base.copy()
        for k in np.argsort(-sal[col])[:top]:
            p = chains.chain(int(k))
            img[p[:, 0], p[:, 1]] = 1.0
        images.append(img)
        titles.append(f"top {top} by {col}")
    return {"images": [images], "row_titles": [""], "col_titles": titles}


def report_run(run_dir: str | Path, cache_root: str | Path | None = None) -> Path:
    """Write the report of a run, whatever its experiment kind."""
    from harness.edge_eval import benchmark
    from reports.edges import write_corners_report, write_edges_report

    run = Path(run_dir)
    if not (run / "manifest.json").exists():
        raise FileNotFoundError(f"no manifest.json in {run} (run `harness run` first)")
    kind = json.loads((run / "manifest.json").read_text()).get("kind", "recognition")
    if kind == "edges":
        return write_edges_report(run, benchmark, panel=edge_panel(run, cache_root),
                                  photos=photograph_panel())
    if kind == "corners":
        return write_corners_report(run, panel=corner_panel(run, cache_root))
    if kind == "holes":
        from reports.holes import write_holes_report

        return write_holes_report(run)
    if kind == "salience":
        from harness.tasks import SALIENCE_PAIRS
        from reports.salience import write_salience_report

        return write_salience_report(run, SALIENCE_PAIRS, panel=salience_panel(run, cache_root))
    return write_report(run_dir, panels=example_panels(run_dir, cache_root))
