"""The report of a recognition run (Table 1): tables, figures and ``report.md``."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from reports._io import write_atomic
from reports.figures import detection_panels, fn_fp_bars
from reports.froc import froc_curves, froc_png, matched_misses
from reports.misses import miss_cause_table
from reports.tables import (
    RANGE_BANDS,
    angle_table,
    band_table,
    csv_safe,
    recognition_table,
    scale_coverage_section,
    sigma_labels_note,
    stats_table,
    to_latex,
    to_markdown,
)


def write_report(run_dir: str | Path, *, panels: list[dict] | None = None) -> Path:
    """Write ``table1.{md,csv,tex}``, ``bands.md``, ``fn_fp.png``, ``detections.png`` (when
    ``panels`` are given), ``scale_coverage.md`` (when the rows carry the clamp columns),
    the regime tables and ``regime.png`` (when ``regime_cells.csv`` holds several clutter
    levels) and ``report.md`` into ``run_dir``; return the report's path.

    Everything comes from ``results.csv``, ``manifest.json`` and the statistics files the
    harness computed (``table1_stats.csv``, ``regime_*.csv``) in the run directory.
    """
    run = Path(run_dir)
    results_path = run / "results.csv"
    if not results_path.exists():
        raise FileNotFoundError(f"no results.csv in {run} (run `harness run` first)")
    results = pd.read_csv(results_path, dtype={"method": str})
    if results.empty:
        raise ValueError(f"{results_path} has no rows")
    manifest = json.loads((run / "manifest.json").read_text())
    table = recognition_table(results)
    stats_path = run / "table1_stats.csv"
    if stats_path.exists():
        table = stats_table(table, pd.read_csv(stats_path, dtype={"method": str}))
    bands = band_table(results)
    seeds = manifest.get("seeds", [manifest["seed"]])
    seed_text = (f"seed {seeds[0]}" if len(seeds) == 1
                 else f"seeds {', '.join(map(str, seeds))}")
    write_atomic(run / "table1.md", to_markdown(table))
    write_atomic(run / "table1.csv", csv_safe(table).to_csv(index=False))
    latex_cols = [c for c in ("method", "false_negatives", "miss_rate_95", "false_positives",
                              "fp_per_frame_95", "p_mcnemar_vs_variable") if c in table]
    write_atomic(run / "table1.tex", to_latex(
        table[latex_cols], caption=f"Ordnance recognition, {manifest['experiment']} "
        f"({seed_text}); 95 \\% intervals: Wilson for the miss rate, bootstrap over frames "
        "for false positives per frame; p: exact McNemar against variable"))
    write_atomic(run / "bands.md", to_markdown(bands))
    write_atomic(run / "fn_fp.png", fn_fp_bars(table))
    if panels:
        write_atomic(run / "detections.png", detection_panels(panels))
    stereo_cols = [c for c in results.columns if c.startswith("stereo_")]
    stereo = results.drop_duplicates("scene_hash")[stereo_cols].median() if stereo_cols else None
    frames = results["scene_hash"].nunique()
    lines = [
        f"# {manifest['experiment']}: ordnance recognition ({seed_text})",
        "",
        f"{frames} frames, {int(table['objects'].iloc[0])} ordnance items; range from "
        f"{manifest['config'].get('pipeline', {}).get('range_source', 'stereo')}, holes "
        f"filled by `{manifest['config'].get('pipeline', {}).get('fill', 'nearest')}`. "
        f"Git {manifest['git_revision'][:10]}; run took {manifest['timings']['wall_s']:.1f} s "
        f"({manifest['timings']['tasks_run']} tasks run, "
        f"{manifest['timings']['tasks_reused']} reused).",
        "",
        "## Table 1",
        "",
        "`paper_fn` / `paper_fp`: Olson (2000), Table 1, on 48 real images (not these).",
        "`first_miss_m`: the smallest range at which the method missed the object.",
        "`miss_rate_95`: misses / objects with its Wilson 95 % interval; `fp_per_frame_95`: "
        "false positives per frame with a bootstrap 95 % interval over frames (10,000 "
        "resamples, seed 0); `p_mcnemar_vs_variable`: exact McNemar test of the method's "
        "per-object hits against `variable`'s (a difference is a finding only when p < 0.05).",
        "",
        *sigma_labels_note(manifest),
        to_markdown(table),
        "![false negatives and false positives per method](fn_fp.png)",
        "",
        "## False negatives per range band",
        "",
        to_markdown(bands),
    ]
    outcomes_path = run / "outcomes.csv"
    outcomes = (pd.read_csv(outcomes_path, dtype={"method": str})
                if outcomes_path.exists() else pd.DataFrame())
    bands_cfg = (manifest.get("evaluation") or {}).get("range_bands") or RANGE_BANDS
    if not outcomes.empty and "miss_cause" in outcomes:
        causes = miss_cause_table(outcomes, bands_cfg)
        write_atomic(run / "misses.md", to_markdown(causes))
        write_atomic(run / "misses.csv", csv_safe(causes).to_csv(index=False))
        lines += ["## Why items were missed", "",
                  "Per method and range band, the share of the misses each stage lost "
                  "(harness/misses.py): `edges`, the detector left less than half the "
                  "item's outline; `sides` / `side_length`, no two straight sides (or too "
                  "short) on it; a pair test (`parallel`, `antiparallel`, `polarity`, "
                  "`width`, `short`, `long`, `range`); `interior`; `merged` or "
                  "`localisation`, a candidate was there. `end_on`: share of the misses "
                  "within 20 degrees of the line of sight; `true_range_finds`: share the "
                  "same method finds with the true range.", "", to_markdown(causes)]
    fps_path = run / "false_positives.csv"
    if not outcomes.empty and "hit_score" in outcomes and fps_path.is_file():
        fps = pd.read_csv(fps_path, dtype={"method": str})
        if "score" in fps:
            curves = froc_curves(outcomes, fps, frames)
            matched = matched_misses(curves)
            write_atomic(run / "froc.csv", csv_safe(curves).to_csv(index=False))
            write_atomic(run / "matched.md", to_markdown(matched))
            write_atomic(run / "froc.png", froc_png(curves))
            lines += ["## Misses at matched false positives", "",
                      "Each method's candidates cut at a rising score until it has at most "
                      "0.3, 0.6 or 0.9 false positives per frame (the paper's range): the "
                      "misses left. The curve, from every candidate kept (the table above) "
                      "to none, is the free-response curve below.", "",
                      to_markdown(matched), "![free-response curves](froc.png)", ""]
    if not outcomes.empty and "los_angle_deg" in outcomes:
        angles = angle_table(outcomes)
        write_atomic(run / "angles.md", to_markdown(angles))
        lines += ["## Misses per line-of-sight angle", "",
                  "Angle between the item's axis and the line of sight to it: near 0 it "
                  "points away from the camera and its two long sides fall together in the "
                  "image, which no scale can undo (the paper's worst case).", "",
                  to_markdown(angles)]
    coverage, coverage_table = scale_coverage_section(results, manifest)
    if coverage:
        write_atomic(run / "scale_coverage.md", coverage_table)
        lines += coverage
    lines += _regime_lines(run)
    if panels:
        lines += ["## Detections (green: correct, red: false; dotted: true axis)", "",
                  "![detections](detections.png)", ""]
    if stereo is not None:
        lines += ["## Stereo (median over frames)", "",
                  to_markdown(pd.DataFrame({"metric": stereo.index, "value": stereo.values})),
                  ""]
    if manifest.get("failures"):
        lines += ["## Failures", ""] + [
            f"- {f['scene'] or f['scene_hash']}{' / ' + f['method'] if f.get('method') else ''}"
            f": {f['type']}: {f['message']}".splitlines()[0] for f in manifest["failures"]] + [""]
    lines += ["Files: [table1.md](table1.md), [table1.csv](table1.csv), "
              "[table1.tex](table1.tex), [bands.md](bands.md), results.csv, manifest.json.", ""]
    report = run / "report.md"
    write_atomic(report, "\n".join(lines))
    return report


def _regime_lines(run: Path) -> list[str]:
    """The regime section, when ``regime_cells.csv`` holds two clutter levels or more;
    writes its Markdown tables and ``regime.png``."""
    from reports.regime import regime_png, regime_section

    cells_path, diff_path = run / "regime_cells.csv", run / "regime_difference.csv"
    if not cells_path.is_file():
        return []
    cells = pd.read_csv(cells_path, dtype={"method": str, "band": str})
    if cells.empty or cells["clutter"].nunique() < 2:
        return []
    diffs = (pd.read_csv(diff_path, dtype={"best_constant": str, "band": str})
             if diff_path.is_file() else pd.DataFrame())
    lines, files = regime_section(cells, diffs)
    for name, text in files.items():
        write_atomic(run / name, text)
    write_atomic(run / "regime.png", regime_png(cells, diffs))
    return lines
