"""Report of the hole-filling stress test: metric against hole fraction, one line per fill
method, one panel per hole model; and where each fill method starts to hurt."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

from reports._io import write_atomic
from reports.figures import _png
from reports.tables import to_markdown

METRICS = {"range_rel_error": "median relative range error on holes",
           "scale_log2_error": "mean |log2 sigma - log2 sigma_true|",
           "edge_f": "edge F (dot planes)", "false_negatives": "false negatives (ordnance)",
           "false_positives": "false positives (ordnance)"}


def curves(results: pd.DataFrame, metric: str) -> bytes:
    models = [m for m in dict.fromkeys(results["model"]) if m != "matcher"]
    fig, axes = plt.subplots(1, len(models), figsize=(3.0 * len(models), 2.8), sharey=True,
                             squeeze=False)
    count = metric in ("false_negatives", "false_positives")
    for ax, model in zip(axes[0], models, strict=True):
        sub = results[results["model"] == model]
        for fill, g in sub.groupby("fill", sort=False):
            grouped = g.groupby("fraction")[metric]
            line = grouped.sum(min_count=1) if count else grouped.mean()
            if line.notna().any():
                ax.plot(line.index, line.values, marker="o", ms=3, label=fill)
        ax.set_title(model, fontsize=9)
        ax.set_xlabel("hole fraction")
    axes[0][0].set_ylabel(METRICS[metric], fontsize=8)
    axes[0][-1].legend(fontsize=7, frameon=False)
    return _png(fig)


def tolerance_table(results: pd.DataFrame) -> pd.DataFrame:
    """Per model and fill: the smallest hole fraction at which edge F has fallen by 0.05
    or the false negatives have grown by one, compared with no holes."""
    rows = []
    for (model, fill), g in results[results["model"] != "matcher"].groupby(
            ["model", "fill"], sort=False):
        row = {"model": model, "fill": fill}
        for metric, worse, label in (("edge_f", lambda a, b: a <= b - 0.05, "F -0.05 at"),
                                     ("false_negatives", lambda a, b: a >= b + 1,
                                      "FN +1 at")):
            grouped = g.groupby("fraction")[metric]
            agg = (grouped.mean() if metric == "edge_f" else grouped.sum(min_count=1)).dropna()
            if agg.empty or 0.0 not in agg.index:
                row[label] = "-"
                continue
            base = agg.loc[0.0]
            hit = [f for f, v in agg.items() if f > 0 and worse(v, base)]
            row[label] = f"{min(hit):g}" if hit else f"> {agg.index.max():g}"
        rows.append(row)
    return pd.DataFrame(rows)


def write_holes_report(run_dir: str | Path) -> Path:
    run = Path(run_dir)
    results = pd.read_csv(run / "results.csv")
    manifest = json.loads((run / "manifest.json").read_text())
    lines = [f"# {manifest['experiment']}: hole filling under stress (seed {manifest['seed']})",
             "", "Holes punched into the ground-truth range of each frame, filled, and fed "
             "to the variable-scale detector. `matcher`: the holes the stereo matcher left.",
             ""]
    tol = tolerance_table(results)
    write_atomic(run / "tolerance.md", to_markdown(tol))
    lines += ["## Hole fraction at which each fill starts to hurt", "", to_markdown(tol)]
    matcher = results[results["model"] == "matcher"]
    if not matcher.empty:
        cols = [c for c in METRICS if c in matcher]
        t = matcher.groupby("fill", sort=False)[["measured_fraction", *cols]].mean().round(4)
        lines += ["## As the matcher made them", "", to_markdown(t.reset_index())]
    for metric in METRICS:
        if metric in results and results[metric].notna().any():
            write_atomic(run / f"{metric}.png", curves(results, metric))
            lines += [f"## {METRICS[metric]}", "", f"![{metric}]({metric}.png)", ""]
    report = run / "report.md"
    write_atomic(report, "\n".join(lines))
    return report
