"""Report of an edge or corner run on real pairs: ground-truth-free measures only.

From the run's files: ``results.csv`` (per pair and method, ``density`` holds per range
band ``[found, pixels, area m^2]``) and the figures of the first pair. Densities are
pooled over pairs (found / area summed); ``flatness_sd_log`` is the standard deviation of
the log density across bands (0: the same density at every range, the paper's Fig. 6
claim for range-adaptive scale).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from reports._io import read_manifest, write_atomic
from reports.figures import image_grid
from reports.tables import band_labels, method_order, to_markdown

_WHAT = {"edges": ("edge pixels", "edges"), "corners": ("corners", "corners")}


def density_tables(results: pd.DataFrame, bands) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per method and band, pooled over pairs: found per m^2 of surface, and found per
    1000 pixels; with ``flatness_sd_log`` of the first."""
    labels = band_labels(bands)
    per_m2, per_px = [], []
    for m in method_order(results):
        c = np.sum([np.asarray(json.loads(x), float)
                    for x in results.loc[results["method"] == m, "density"]], axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(c[:, 2] > 0, c[:, 0] / c[:, 2], np.nan)
            f = np.where(c[:, 1] > 0, 1000 * c[:, 0] / c[:, 1], np.nan)
        ok = np.isfinite(d) & (d > 0)
        flat = float(np.std(np.log(d[ok]))) if ok.sum() > 1 else float("nan")
        per_m2.append({"method": m, **dict(zip(labels, np.round(d, 3), strict=True)),
                       "flatness_sd_log": round(flat, 3)})
        per_px.append({"method": m, **dict(zip(labels, np.round(f, 2), strict=True))})
    return pd.DataFrame(per_m2), pd.DataFrame(per_px)


def _grey(run: Path, name: str, *, binary: bool = False) -> np.ndarray | None:
    path = run / "figures" / name
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if path.is_file() else None
    if img is None:
        return None
    return img > 127 if binary else img.astype(np.float32) / 255.0


def pairs_panel(run: Path, kind: str, methods: list[str]) -> bytes | None:
    """The first pair's left image, range, scale map and each method's edges or corners."""
    folder = _WHAT[kind][1]
    cells = [(_grey(run, "left.png"), "left image"), (_grey(run, "range.png"),
                                                      "range (near bright)"),
             (_grey(run, "scale.png"), "variable scale (bank low to high)")]
    cells += [(_grey(run, f"{folder}/{m}.png", binary=kind == "edges"), m) for m in methods]
    cells = [(i, t) for i, t in cells if i is not None]
    if not cells:
        return None
    per_row = 4
    rows = [cells[k:k + per_row] for k in range(0, len(cells), per_row)]
    rows[-1] += [(None, "")] * (per_row - len(rows[-1]))
    return image_grid([[i for i, _ in r] for r in rows], ["" for _ in rows],
                      ["" for _ in range(per_row)], titles=[[t for _, t in r] for r in rows])


def write_pairs_report(run_dir: str | Path) -> Path:
    """``density.md``, ``density_per_pixel.md``, ``panel.png`` and ``report.md`` of a run on
    real pairs; return the path of ``report.md``."""
    run = Path(run_dir)
    manifest = read_manifest(run)
    kind = manifest["kind"]
    if kind not in _WHAT:
        raise ValueError(f"{run}: real pairs run the edge and corner kinds, not {kind!r}")
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    bands = manifest["evaluation"]["range_bands"]
    what = _WHAT[kind][0]
    per_m2, per_px = density_tables(results, bands)
    write_atomic(run / "density.md", to_markdown(per_m2))
    write_atomic(run / "density_per_pixel.md", to_markdown(per_px))
    config = manifest.get("config") or {}
    source = (config.get("pipeline") or {}).get("range_source", "stereo")
    where = {"stereo": "the pipeline's stereo matcher on each pair",
             "truth": "the folder's own disparities",
             "disparity-files": "an outside matcher's disparity files"}.get(source, source)
    valid = results.drop_duplicates("scene_hash")
    n = len(valid)
    lines = [f"# {manifest['experiment']}: {kind} on real pairs (ground-truth-free "
             "measures)", "",
             f"{n} rectified pair{'s' if n != 1 else ''} from "
             f"`{(config.get('scenes') or {}).get('dir', '?')}`. **No ground truth**: there "
             "is no precision, recall or F here, only how many features each method finds "
             f"where. Range from {where} (a value on "
             f"{valid['range_valid_fraction'].mean():.3f} of the pixels, holes filled); bands "
             "by that range; the surface area per pixel is estimated from it too (the 3-D "
             "points' spacing), not measured.", "",
             f"## {what.capitalize()} per m² of surface, per range band (ground-truth-free)",
             "", to_markdown(per_m2),
             f"## {what.capitalize()} per 1000 pixels, per range band (ground-truth-free)", "",
             to_markdown(per_px),
             "## The scale map (ground-truth-free)", "",
             f"`K / R` below the bank on {valid['clamp_low'].mean():.3f} of the pixels and "
             f"above it on {valid['clamp_high'].mean():.3f} (mean over pairs; K = "
             f"{valid['scale_K'].median():.4g} px m).", ""]
    panel = pairs_panel(run, kind, manifest.get("methods", []))
    if panel is not None:
        write_atomic(run / "panel.png", panel)
        lines += ["## The first pair", "", "![panel](panel.png)", ""]
    report = run / "report.md"
    write_atomic(report, "\n".join(lines))
    return report
