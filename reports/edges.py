"""Reports of edge and corner experiments: F per method and range band, ODS / OIS over a
threshold sweep, corner density over range, and figure panels."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from reports._io import write_atomic
from reports.figures import _figure, _png, fit_xticklabels, image_grid, method_styles
from reports.tables import (
    band_labels,
    csv_safe,
    method_order,
    scale_coverage_section,
    to_markdown,
)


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
    return _band_axes(fig, ax, x, labels, methods, xlabel="range band",
                      ylabel="F (2 px, one-to-one)")


def _band_axes(fig, ax, x, labels: list[str], methods: list[str], *, xlabel: str,
               ylabel: str) -> bytes:
    """Finish an F-per-band plot (band ticks, F axis, legend right of the axes) as PNG."""
    ax.set_xticks(x, labels)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1.02)
    ax.grid(axis="y", color="0.9", lw=0.6)
    ax.legend(fontsize=8, frameon=False, loc="upper left", bbox_to_anchor=(1.01, 1),
              borderaxespad=0, ncol=2 if len(methods) > 14 else 1)
    ax.spines[["top", "right"]].set_visible(False)
    fit_xticklabels(fig, ax)
    return _png(fig)


def band_interval_tables(stats: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Wide tables (rows: methods; columns: bands) of ``"F [low, high]"``, and the same
    for precision and recall, from ``edge_bands_stats.csv``."""
    out = {}
    bands = list(dict.fromkeys(stats["band"].astype(str)))
    for key in ("f", "precision", "recall"):
        rows = []
        for m, g in stats.groupby(stats["method"].astype(str), sort=False):
            g = g.set_index(g["band"].astype(str))
            cells = {}
            for b in bands:
                est, lo, hi = (g.loc[b, key], g.loc[b, f"{key}_low"], g.loc[b, f"{key}_high"])
                cells[b] = ("-" if not np.isfinite(est) else f"{est:.3f}" if not np.isfinite(lo)
                            else f"{est:.3f} [{lo:.3f}, {hi:.3f}]")
            rows.append({"method": m, **cells})
        out[key] = pd.DataFrame(rows)
    return out


def f_versus_range_intervals(stats: pd.DataFrame) -> bytes:
    """F per range band, one line per method with its 95 % interval over frames as
    error bars (methods spread a little along x so that the bars stay apart), as PNG.

    ``stats``: ``edge_bands_stats.csv`` (``method``, ``band``, ``f``, ``f_low``,
    ``f_high``).
    """
    labels = list(dict.fromkeys(stats["band"].astype(str)))
    methods = list(dict.fromkeys(stats["method"].astype(str)))
    x = np.arange(len(labels), dtype=float)
    fig = _figure(max(5.5, 1.3 * len(labels) + 2.6), 3.8)
    ax = fig.subplots()
    spread = 0.45 / max(len(methods), 1)
    for k, (m, style) in enumerate(zip(methods, method_styles(methods), strict=True)):
        g = stats[stats["method"].astype(str) == m].set_index("band").reindex(labels)
        y = g["f"].to_numpy(float)
        err = np.vstack([y - g["f_low"].to_numpy(float), g["f_high"].to_numpy(float) - y])
        ax.errorbar(x + (k - (len(methods) - 1) / 2) * spread, y,
                    yerr=np.where(np.isfinite(err), err, 0), capsize=2, elinewidth=0.8,
                    **style)
    return _band_axes(fig, ax, x, labels, methods, xlabel="range band (true range)",
                      ylabel="F (2 px, one-to-one), 95 % interval")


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
    write_atomic(run / "edges.csv", csv_safe(summary).to_csv(index=False))
    write_atomic(run / "bands.md", to_markdown(band_table))
    stats_path = run / "edge_bands_stats.csv"
    stats = pd.read_csv(stats_path, dtype={"method": str, "band": str}) if (
        stats_path.is_file()) else None
    write_atomic(run / "f_vs_range.png", f_versus_range_intervals(stats) if stats is not None
                 else f_versus_range(band_table))
    config = manifest.get("config") or {}
    diameter = (config.get("cues") or {}).get("diameter")
    fraction = float((config.get("pipeline") or {}).get("size_fraction", 0.25))
    K = float(results["scale_K"].median()) if "scale_K" in results else float("nan")
    k_text = ""
    if diameter and np.isfinite(K):
        k_text = (f" `variable` smooths at K / R with K = fx * size_fraction * D = "
                  f"{K / (fraction * float(diameter)):g} * {fraction:g} * "
                  f"{float(diameter):g} = {K:.4g} px m, D = `[cues] diameter` = "
                  f"{float(diameter):g} m, the size of the features sought (on the dot "
                  "plane, a dot's diameter).")
    lines = [f"# {manifest['experiment']}: edges against exact ground truth "
             f"(seed {manifest['seed']})", "",
             f"{results['scene_hash'].nunique()} frames; one-to-one matching within "
             f"{metrics['tolerance_px']} px; P, R, F per image averaged; ODS / OIS / "
             f"AP over {metrics['thresholds']} thresholds of the thinned magnitude "
             f"(BSDS protocol).{k_text}", "", to_markdown(summary), "## F per range band", "",
             "Pooled over frames (each ground-truth pixel one vote), bands by the true "
             "range.", "", to_markdown(band_table)]
    if stats is not None:
        tables = band_interval_tables(stats)
        frames = int(stats["frames"].max()) if len(stats) else 0
        for key, table in tables.items():
            write_atomic(run / f"bands_{key}_95.md", to_markdown(table))
        lines += ["### With 95 % intervals over frames", "",
                  f"Seeded percentile bootstrap over the {frames} frames (10,000 resamples, "
                  "seed 0) of the pooled counts: F is a ratio of pixel counts summed over "
                  "frames, not a mean of per-frame values, so a t interval does not apply "
                  "to it (and per-frame F is undefined in a band a frame does not reach); "
                  "frames, not pixels, are the independent units. With fewer than two frames "
                  "there is no interval. Few frames give intervals somewhat too narrow.", "",
                  "F:", "", to_markdown(tables["f"]), "Precision:", "",
                  to_markdown(tables["precision"]), "Recall:", "",
                  to_markdown(tables["recall"])]
    lines += ["![F versus range](f_vs_range.png)", ""]
    coverage, coverage_table = scale_coverage_section(results, manifest)
    if coverage:
        write_atomic(run / "scale_coverage.md", coverage_table)
        lines += coverage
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
    coverage, coverage_table = scale_coverage_section(results, manifest)
    if coverage:
        write_atomic(run / "scale_coverage.md", coverage_table)
        lines += coverage
    if panel:
        write_atomic(run / "panel.png", image_grid(**panel))
        lines += ["## Corners (the paper's Fig. 6)", "", "![panel](panel.png)", ""]
    report = run / "report.md"
    write_atomic(report, "\n".join(lines))
    return report
