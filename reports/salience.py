"""Report of the salience experiment: how well each measure ranks object-boundary chains
above terrain-texture chains (average precision), overall and per range band."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from reports._io import write_atomic
from reports.figures import image_grid
from reports.tables import band_labels, csv_safe, to_markdown


def average_precision(score, positive) -> float:
    """Mean of the precision at each positive when ranking by ``score`` (descending,
    NaN last, ties in input order); NaN when there is no positive."""
    score = np.asarray(score, float)
    positive = np.asarray(positive, bool)
    if not positive.any():
        return float("nan")
    order = np.argsort(np.where(np.isnan(score), -np.inf, -score), kind="stable")
    hits = positive[order]
    precision = np.cumsum(hits) / np.arange(1, hits.size + 1)
    return float(precision[hits].mean())


def salience_table(results: pd.DataFrame, pairs: dict, bands) -> pd.DataFrame:
    """Rows: measure x version; columns: AP overall and per range band; plus the share of
    positives (the AP of a random ranking)."""
    labels = band_labels(bands)
    band = pd.cut(results["range_m"], list(bands), labels=labels)
    rows = []
    for measure, (image_col, range_col) in pairs.items():
        for version, col in (("image", image_col), ("range", range_col)):
            sign = -1.0 if col.startswith("curvature") else 1.0
            s = sign * results[col].to_numpy(float)
            row = {"measure": measure, "version": version, "column": col,
                   "all": average_precision(s, results["object"])}
            for lab in labels:
                sel = (band == lab).to_numpy()
                row[lab] = average_precision(s[sel], results["object"].to_numpy()[sel])
            rows.append(row)
    chance = {"measure": "(chance)", "version": "", "column": "",
              "all": float(results["object"].mean())}
    for lab in labels:
        sel = band == lab
        chance[lab] = float(results.loc[sel, "object"].mean()) if sel.any() else float("nan")
    rows.append(chance)
    return pd.DataFrame(rows).round(3)


def write_salience_report(run_dir: str | Path, pairs: dict, *, panel: dict | None = None
                          ) -> Path:
    run = Path(run_dir)
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    manifest = json.loads((run / "manifest.json").read_text())
    bands = manifest["evaluation"]["range_bands"]
    table = salience_table(results, pairs, bands)
    write_atomic(run / "salience.md", to_markdown(table))
    write_atomic(run / "salience.csv", csv_safe(table).to_csv(index=False))
    lines = [f"# {manifest['experiment']}: edge salience with range (seed {manifest['seed']})",
             "", f"{len(results)} chains of at least "
             f"{manifest['evaluation']['min_chain']} pixels on "
             f"{results['scene_hash'].nunique()} frames; {int(results['object'].sum())} on object "
             "boundaries, the rest on terrain texture. Average precision of ranking object "
             "chains first (higher is better; `(chance)` is a random ranking).", "",
             to_markdown(table)]
    if panel:
        write_atomic(run / "panel.png", image_grid(**panel))
        lines += ["## Most salient chains by image measure and by range measure", "",
                  "![top chains](panel.png)", ""]
    report = run / "report.md"
    write_atomic(report, "\n".join(lines))
    return report
