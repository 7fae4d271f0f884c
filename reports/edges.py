"""Reports of edge and corner experiments: F per method and range band, ODS / OIS over a
threshold sweep, corner density over range, and figure panels."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from reports._io import write_atomic
from reports.figures import _figure, _png, fit_xticklabels, image_grid, method_styles
from reports.tables import band_labels, method_order, to_markdown


def _f(r, p):
    s = r + p
    return np.where(s > 0, 2 * r * p / np.where(s > 0, s, 1), 0.0)


def summarise_edges(results: pd.DataFrame, bands: list[float],
                    sweep: dict[str, dict]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Summary and per-band tables. ``sweep`` holds each method's ODS/OIS/AP, computed
    when the run was made (``edge_summary.json``)."""
    rows, band_rows = [], []
    for m in method_order(results):
        sub = results[results["method"] == m]
        b = np.sum([np.asarray(json.loads(x), float) for x in sub["bands"]], axis=0)
        r_b = b[:, 0] / np.maximum(b[:, 1], 1)
        p_b = b[:, 2] / np.maximum(b[:, 3], 1)
        band_rows.append({"method": m, **dict(zip(band_labels(bands), _f(r_b, p_b).round(3),
                                                  strict=True))})
        bench = sweep.get(m, {"ods": np.nan, "ois": np.nan, "ap": np.nan})
        rows.append({"method": m, "precision": sub["precision"].mean(),
                     "recall": sub["recall"].mean(), "f": sub["f"].mean(),
                     "pratt": sub["pratt"].mean(), "ods": bench["ods"], "ois": bench["ois"],
                     "ap": bench["ap"]})
    summary = pd.DataFrame(rows).round(3)
    return summary, pd.DataFrame(band_rows)


def f_versus_range(band_table: pd.DataFrame) -> bytes:
    """F per range band, one line per method (``variable`` bold, black), as PNG bytes.

    ``band_table``: a ``method`` column and one column of F per band. The key sits right
    of the axes, so it covers no line however many methods there are.
    """
    labels = [c for c in band_table.columns if c != "method"]
    x = np.arange(len(labels))
    methods = [str(m) for m in band_table["method"]]
    fig = _figure(max(5.0, 1.2 * len(labels) + 2.4), 3.6)
    ax = fig.subplots()
    for (_, row), style in zip(band_table.iterrows(), method_styles(methods), strict=True):
        ax.plot(x, [row[c] for c in labels], **style)
    ax.set_xticks(x, labels)
    ax.set_xlabel("range band")
    ax.set_ylabel("F (2 px, one-to-one)")
    ax.set_ylim(0, 1.02)
    ax.grid(axis="y", color="0.9", lw=0.6)
    ax.legend(fontsize=8, frameon=False, loc="upper left", bbox_to_anchor=(1.01, 1),
              borderaxespad=0, ncol=2 if len(methods) > 14 else 1)
    ax.spines[["top", "right"]].set_visible(False)
    fit_xticklabels(fig, ax)
    return _png(fig)


def density_versus_range(results: pd.DataFrame, bands) -> tuple[pd.DataFrame, bytes]:
    labels = band_labels(bands)
    rows = []
    for m in method_order(results):
        d = np.nanmean([json.loads(x) for x in results[results["method"] == m]["density"]],
                       axis=0)
        ok = np.isfinite(d) & (d > 0)
        cv = float(np.std(np.log(d[ok]))) if ok.sum() > 1 else float("nan")
        rows.append({"method": m, **dict(zip(labels, np.round(d, 3), strict=True)),
                     "flatness_sd_log": round(cv, 3)})
    table = pd.DataFrame(rows)
    methods = table["method"].astype(str).tolist()
    fig = _figure(max(5.0, 1.1 * len(labels) + 2.4), 3.6)
    ax = fig.subplots()
    ax.set_yscale("log")
    x = np.arange(len(labels))
    values = table[labels].to_numpy(float)
    n = len(methods)
    for i, (v, style) in enumerate(zip(values, method_styles(methods), strict=True)):
        # A band without corners has no place on a log axis: the line breaks there and a
        # hollow triangle on the bottom edge marks it (rather than a drop to -infinity).
        ax.plot(x, np.where(v > 0, v, np.nan), **style)
        zero = np.flatnonzero(v == 0)
        if zero.size:
            # Side by side when several methods have no corners in the same band.
            ax.plot(x[zero] + 0.06 * (i - (n - 1) / 2), np.zeros(zero.size), ls="none",
                    marker="v", ms=6, mfc="none", mec=style["color"], clip_on=False,
                    transform=ax.get_xaxis_transform())
    if (values == 0).any():
        ax.plot([], [], ls="none", marker="v", mfc="none", mec="0.3", label="no corners")
    ax.set_xticks(x, labels)
    ax.set_xlabel("range band")
    ax.set_ylabel("corners per m$^2$ of ground")
    ax.grid(axis="y", color="0.9", lw=0.6)
    ax.legend(fontsize=8, frameon=False, loc="upper left", bbox_to_anchor=(1.01, 1),
              borderaxespad=0)
    ax.spines[["top", "right"]].set_visible(False)
    fit_xticklabels(fig, ax)
    return table, _png(fig)


def write_edges_report(run_dir: str | Path, *, panel: dict | None = None,
                       photos: dict | None = None) -> Path:
    """``edges.md``, ``bands.md``, ``f_vs_range.png``, optional panels, ``report.md``."""
    run = Path(run_dir)
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    manifest = json.loads((run / "manifest.json").read_text())
    metrics = manifest["evaluation"]
    bands = metrics["range_bands"]
    sweep_path = run / "edge_summary.json"
    sweep = json.loads(sweep_path.read_text()) if sweep_path.exists() else {}
    summary, band_table = summarise_edges(results, bands, sweep)
    write_atomic(run / "edges.md", to_markdown(summary))
    write_atomic(run / "edges.csv", summary.to_csv(index=False))
    write_atomic(run / "bands.md", to_markdown(band_table))
    write_atomic(run / "f_vs_range.png", f_versus_range(band_table))
    lines = [f"# {manifest['experiment']}: edges against exact ground truth "
             f"(seed {manifest['seed']})", "",
             f"{results['scene_hash'].nunique()} frames; one-to-one matching within "
             f"{metrics['tolerance_px']} px; P, R, F per image averaged; ODS / OIS / "
             f"AP over {metrics['thresholds']} thresholds of the thinned magnitude "
             "(BSDS protocol).", "", to_markdown(summary), "## F per range band", "",
             to_markdown(band_table), "![F versus range](f_vs_range.png)", ""]
    if panel:
        write_atomic(run / "panel.png", image_grid(**panel))
        lines += ["## Edge maps (the paper's Fig. 3)", "", "![panel](panel.png)", ""]
    if photos:
        write_atomic(run / "photographs.png", image_grid(**photos))
        lines += ["## Photographs with the range of a ground plane", "",
                  "![photographs](photographs.png)", ""]
    report = run / "report.md"
    write_atomic(report, "\n".join(lines))
    return report


def write_corners_report(run_dir: str | Path, *, panel: dict | None = None) -> Path:
    run = Path(run_dir)
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    manifest = json.loads((run / "manifest.json").read_text())
    bands = manifest["evaluation"]["range_bands"]
    table, png = density_versus_range(results, bands)
    write_atomic(run / "density.md", to_markdown(table))
    write_atomic(run / "density.png", png)
    lines = [f"# {manifest['experiment']}: corner density over range (seed {manifest['seed']})",
             "", "Foerstner corners per square metre of visible ground (mean over frames). "
             "`flatness_sd_log`: standard deviation of log density across bands (0 = the "
             "same density at every range).", "", to_markdown(table),
             "![density](density.png)", ""]
    if panel:
        write_atomic(run / "panel.png", image_grid(**panel))
        lines += ["## Corners (the paper's Fig. 6)", "", "![panel](panel.png)", ""]
    report = run / "report.md"
    write_atomic(report, "\n".join(lines))
    return report
