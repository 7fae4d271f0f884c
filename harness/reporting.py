"""``harness report``: hand a run folder's files to :mod:`reports`.

A report describes the run it reports: everything comes from the run folder (tables,
manifest, the figure data saved in ``RUN/figures/`` when the run was made). Nothing is
rendered, matched or detected again, and neither today's experiment file nor the frame
cache is read.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from reports._io import read_manifest
from reports.recognition import write_report
from scenes.store import atomic_write_text


def _image(run: Path, name: str) -> np.ndarray | None:
    """A saved figure as floats in [0, 1] (edge maps as bool), or None when absent."""
    path = run / "figures" / name
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if path.is_file() else None
    if img is None:
        return None
    return img > 127 if name.startswith(("edges/", "photographs/")) and not name.endswith(
        "photograph.png") else img.astype(np.float32) / 255.0


def _manifest(run: Path) -> dict:
    manifest = read_manifest(run)
    if "kind" not in manifest:
        raise ValueError(f"{run / 'manifest.json'} is not a run manifest (it has no kind)")
    return manifest


def _tasks(run: Path, manifest: dict) -> dict[str, dict]:
    """Task files of the finished frames that saved figure data, by scene hash."""
    from harness.runfolder import read_task_file

    out = {}
    for key in manifest.get("tasks", {}).get("finished", []):
        try:  # a task file edited or damaged since the run is not shown
            data = read_task_file(run / "tasks" / f"{key}.json")
        except ValueError:
            continue
        if f"frames/{key}.png" in data.get("figures", []):
            out[key] = data
    return out


def example_panels(run: Path, manifest: dict, method: str = "variable") -> list[dict]:
    """The frames of the paper's Fig. 7 kept by the run: the nearest object, and the one
    nearest 15 m, with ``method``'s candidates."""
    panels = []
    for data in sorted(_tasks(run, manifest).values(),
                       key=lambda d: min((o["range_m"] for o in d["spec"]["objects"]
                                          if o["kind"] == "ordnance"), default=0)):
        m = method if method in data.get("candidates", {}) else next(iter(data["candidates"]),
                                                                      None)
        image = _image(run, f"frames/{data['scene_hash']}.png")
        if m is None or image is None:
            continue
        cands = [{"ends": c["ends"], "correct": ok}
                 for c, ok in zip(data["candidates"][m], data["correct"][m], strict=True)]
        rows = [r for r in data["rows"] if r["method"] == m]
        r = rows[0] if rows else {}
        title = (f"{m}: {r.get('range_m', float('nan')):.1f} m, "
                 f"{r.get('true_positives', 0)} correct, {r.get('false_positives', 0)} false")
        panels.append({"image": image ** 2.2, "candidates": cands,
                       "truth": data.get("truth", []), "title": title})
    return panels


def _edge_panel(run: Path, manifest: dict) -> dict | None:
    left = _image(run, "left.png")
    if left is None:
        return None
    methods = [*manifest.get("methods", []), "ground truth"]
    images = [left] + [_image(run, f"edges/{m}.png") for m in methods]
    titles = ["left image", *methods]
    keep = [(i, t) for i, t in zip(images, titles, strict=True) if i is not None]
    per_row = 5
    rows = [[i for i, _ in keep[k:k + per_row]] for k in range(0, len(keep), per_row)]
    names = [[t for _, t in keep[k:k + per_row]] for k in range(0, len(keep), per_row)]
    while len(rows[-1]) < per_row:
        rows[-1].append(None)
        names[-1].append("")
    return {"images": rows, "row_titles": ["" for _ in rows],
            "col_titles": ["" for _ in range(per_row)], "titles": names}


def _photo_panel(run: Path) -> dict | None:
    root = run / "figures" / "photographs"
    if not root.is_dir():
        return None
    rows, names, cols = [], [], None
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        files = ["photograph.png", *sorted(f.name for f in folder.glob("sigma *.png"))]
        cols = cols or [f.removesuffix(".png") for f in files]
        rows.append([_image(run, f"photographs/{folder.name}/{f}") for f in files])
        names.append(folder.name)
    return {"images": rows, "row_titles": names, "col_titles": cols} if rows else None


def _named_panel(run: Path, prefix: str, labels: list[str]) -> dict | None:
    images, titles = [], []
    left = _image(run, "left.png")
    if left is not None and prefix == "corners":
        images.append(left)
        titles.append("left image")
    for label in labels:
        img = _image(run, f"{prefix}/{label}.png")
        if img is not None:
            images.append(img)
            titles.append(label)
    return {"images": [images], "row_titles": [""], "col_titles": titles} if images else None


def _constants(results: pd.DataFrame) -> list[str]:
    """Methods of a recognition run that smooth at one constant scale (their ``sigma``
    column is a number), in declared order."""
    if "sigma" not in results:
        return []
    sigma = pd.to_numeric(results["sigma"], errors="coerce")
    return list(dict.fromkeys(results.loc[sigma.notna(), "method"].astype(str)))


def write_summaries(run_dir: str | Path, manifest: dict | None = None, *,
                    resamples: int = 10_000) -> list[str]:
    """Compute the statistics a report shows from a run's tables and write them beside
    them; return the names written.

    - edges: ``edge_bands_stats.csv``, pooled P / R / F per method and range band with
      bootstrap 95 % intervals over frames (:func:`harness.summary.edge_band_stats`);
    - recognition with two clutter levels or more: ``regime_cells.csv`` and
      ``regime_difference.csv`` (:func:`harness.summary.regime_stats`);
    - holes with an outside matcher's files: ``holes_compare.csv``, its holes against the
      pipeline matcher's, paired (:func:`harness.holes_compare.holes_comparison`).

    Seeded (seed 0, ``resamples`` per bootstrap), so that the same run gives the same
    files; stale files of a run that no longer qualifies are removed.
    """
    from harness.summary import edge_band_stats, regime_stats

    run = Path(run_dir)
    manifest = manifest if manifest is not None else _manifest(run)
    kind = manifest.get("kind")
    bands = list((manifest.get("evaluation") or {}).get("range_bands") or [])
    written: list[str] = []
    results = pd.read_csv(run / "results.csv", dtype={"method": str, "sigma": str})
    if kind == "edges" and "bands" in results and bands and not results.empty:
        table = edge_band_stats(results, bands, resamples=resamples)
        atomic_write_text(run / "edge_bands_stats.csv", table.to_csv(index=False), inside=run)
        written.append("edge_bands_stats.csv")
    if kind == "recognition":
        names = ("regime_cells.csv", "regime_difference.csv")
        cells = diffs = pd.DataFrame()
        outcomes_path, fps_path = run / "outcomes.csv", run / "false_positives.csv"
        if outcomes_path.is_file() and fps_path.is_file():
            outcomes = pd.read_csv(outcomes_path, dtype={"method": str})
            fps = pd.read_csv(fps_path, dtype={"method": str})
            levels = (pd.to_numeric(outcomes["clutter"], errors="coerce").dropna().unique()
                      if "clutter" in outcomes else [])
            if len(levels) >= 2:
                from harness.config import RANGE_BANDS

                cells, diffs = regime_stats(outcomes, fps,
                                            bands=bands or list(RANGE_BANDS["recognition"]),
                                            constants=_constants(results),
                                            resamples=resamples)
        for name, table in zip(names, (cells, diffs), strict=True):
            if table.empty:
                (run / name).unlink(missing_ok=True)
            else:
                atomic_write_text(run / name, table.to_csv(index=False), inside=run)
                written.append(name)
    if kind == "holes":
        from harness.holes_compare import holes_comparison

        items = [run / "outcomes.csv", run / "false_positives.csv"]
        table = pd.DataFrame()
        if all(p.is_file() for p in items):
            outcomes, fps = (pd.read_csv(p, dtype={"method": str, "scene_hash": str})
                             for p in items)
            table = holes_comparison(results, outcomes, fps, resamples=resamples)
        if table.empty:
            (run / "holes_compare.csv").unlink(missing_ok=True)
        else:
            atomic_write_text(run / "holes_compare.csv", table.to_csv(index=False))
            written.append("holes_compare.csv")
    return written


def report_run(run_dir: str | Path) -> Path:
    """Write the report of a run, whatever its experiment kind, and its self-contained
    ``report.html``; return the path of ``report.md``.

    A recognition run's tables are validated first (:mod:`harness.runfolder`, as check
    and compare read them). A partial run (interrupted, tasks or methods failed) is
    reported, and every text written says so (:func:`reports._io.partial_notice`).
    """
    from reports._io import partial_note, partial_notice
    from reports.html import write_run_html

    run = Path(run_dir)
    manifest = _manifest(run)
    if manifest.get("kind") == "recognition":
        from harness.runfolder import load_recognition_run

        load_recognition_run(run)  # a damaged table: one line, before anything is written
    with partial_notice(partial_note(run, manifest)):
        path = _report(run)
        write_run_html(run_dir)
    return path


def _report(run: Path) -> Path:
    from reports.edges import write_corners_report, write_edges_report

    manifest = _manifest(run)
    if not (run / "results.csv").exists():
        raise FileNotFoundError(f"no results.csv in {run} (run `harness run` first)")
    try:
        pd.read_csv(run / "results.csv", nrows=1)
    except (ValueError, pd.errors.ParserError) as exc:
        raise ValueError(f"{run / 'results.csv'} is unreadable: {exc}".splitlines()[0]) from None
    kind = manifest["kind"]
    methods = manifest.get("methods", [])
    if "summaries" not in manifest:  # a run made before runs wrote their own
        write_summaries(run, manifest)
    if ((manifest.get("config") or {}).get("scenes") or {}).get("source") == "files":
        from reports.pairs import write_pairs_report

        return write_pairs_report(run)
    if kind == "edges":
        return write_edges_report(run, panel=_edge_panel(run, manifest),
                                  photos=_photo_panel(run))
    if kind == "corners":
        return write_corners_report(run, panel=_named_panel(run, "corners", methods[:2]))
    if kind == "holes":
        from reports.holes import write_holes_report

        return write_holes_report(run)
    if kind == "salience":
        from harness.tasks import SALIENCE_PAIRS
        from reports.salience import write_salience_report

        return write_salience_report(run, SALIENCE_PAIRS, panel=_named_panel(
            run, "salience", ["top 15 by strength_px", "top 15 by strength_m"]))
    return write_report(run, panels=example_panels(run, manifest))
