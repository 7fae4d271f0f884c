"""Report of the hole-filling stress test: metric against hole fraction, one line per fill
method, one panel per hole model; and where each fill method starts to hurt."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
from matplotlib.ticker import MaxNLocator

from reports._io import write_atomic
from reports.figures import _figure, _png
from reports.tables import to_markdown

#: Hole models measured from matchers, not punched at a fraction: the pipeline's matcher
#: and an outside matcher's files (``range_source = "disparity-files"``).
MEASURED = ("matcher", "outside")
METRICS = {"range_rel_error": "median relative range error on holes",
           "scale_log2_error": "mean |log2 sigma - log2 sigma_true|",
           "edge_f": "edge F (dot planes)", "false_negatives": "false negatives (ordnance)",
           "false_positives": "false positives (ordnance)"}


def curves(results: pd.DataFrame, metric: str) -> bytes:
    """``metric`` against hole fraction, one panel per hole model, one line per fill
    method (mean over frames; counts summed), as PNG bytes.

    Fills often give the same numbers; each later line is drawn thinner, with a smaller
    marker of its own shape, over the earlier ones, so coinciding lines stay visible.
    The key sits right of the panels.
    """
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {sorted(METRICS)}; got {metric!r}")
    models = [m for m in dict.fromkeys(results["model"]) if m not in MEASURED]
    if not models:
        raise ValueError(f"results has no hole model other than {list(MEASURED)}")
    fills = list(dict.fromkeys(results["fill"]))
    punched = results[~results["model"].isin(MEASURED)]
    fractions = sorted(float(f) for f in punched["fraction"].dropna().unique())
    style = {f: {"lw": max(0.9, 3.0 - 0.6 * i), "ms": max(3.0, 8.0 - 1.4 * i),
                 "marker": "osD^vP*X"[i % 8], "color": f"C{i % 10}", "label": str(f),
                 "ls": "-" if i < 10 else "--", "alpha": 0.9}
             for i, f in enumerate(fills)}
    fig = _figure(2.6 * len(models) + 1.3, 2.9)
    axes = fig.subplots(1, len(models), sharey=True, squeeze=False)[0]
    count = metric in ("false_negatives", "false_positives")
    for ax, model in zip(axes, models, strict=True):
        sub = results[results["model"] == model]
        for fill, g in sub.groupby("fill", sort=False):
            grouped = g.groupby("fraction")[metric]
            line = grouped.sum(min_count=1) if count else grouped.mean()
            if line.notna().any():
                ax.plot(line.index, line.values, **style[fill])
        ax.set_title(str(model), fontsize=9)
        ax.set_xlabel("hole fraction", fontsize=9)
        ax.tick_params(labelsize=8)
        if len(fractions) <= 6:
            # The fractions the run tried (also 0, where some metrics have no value).
            ax.set_xticks(fractions, [f"{f:g}" for f in fractions])
            span = fractions[-1] - fractions[0] or 1.0
            ax.set_xlim(fractions[0] - 0.05 * span, fractions[-1] + 0.05 * span)
        else:
            ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
        ax.grid(axis="y", color="0.9", lw=0.6)
        ax.spines[["top", "right"]].set_visible(False)
    axes[0].set_ylabel(METRICS[metric], fontsize=8)
    if count:
        # Counts: whole numbers from zero, not a +-4 % band around one value.
        axes[0].yaxis.set_major_locator(MaxNLocator(integer=True))
        axes[0].set_ylim(bottom=0)
    drawn = {t: h for ax in axes for h, t in zip(*ax.get_legend_handles_labels(),
                                                  strict=True)}
    fig.legend(list(drawn.values()), list(drawn), loc="outside right upper", fontsize=8,
               frameon=False, title="fill", title_fontsize=8)
    return _png(fig)


def tolerance_table(results: pd.DataFrame) -> pd.DataFrame:
    """Per model and fill: the smallest hole fraction at which edge F has fallen by 0.05
    or the false negatives have grown by one, compared with no holes."""
    rows = []
    for (model, fill), g in results[~results["model"].isin(MEASURED)].groupby(
            ["model", "fill"], sort=False):
        row = {"model": model, "fill": fill}
        for metric, worse, label in (("edge_f", lambda a, b: a <= b - 0.05, "F -0.05 at"),
                                     ("false_negatives", lambda a, b: a >= b + 1,
                                      "FN +1 at")):
            if metric not in g:  # no dot planes (edge F) or no ordnance in the run
                row[label] = "-"
                continue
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


def comparison_section(table: pd.DataFrame) -> list[str]:
    """Markdown of ``holes_compare.csv``: the outside matcher's holes against ours."""
    lines = ["## The outside matcher's holes against ours, paired", "",
             "The same frames with each matcher's holes punched into the true range and "
             "filled; B = `outside`, A = `matcher` (ours). Misses: exact McNemar test on the "
             "objects one finds and the other misses; false positives and edge F: 95 % "
             "paired bootstrap intervals over frames of the change per frame (10,000 "
             "resamples, seed 0), as `harness compare` reports them.", ""]
    rows = []
    for r in table.to_dict("records"):
        row = {"fill": r["fill"], "holes ours / outside":
               f"{r['holes_ours']:.3f} / {r['holes_outside']:.3f}"}
        if pd.notna(r.get("objects")):
            row.update({"objects": f"{int(r['objects'])}",
                        "misses ours -> outside": f"{int(r['misses_ours'])} -> "
                                                  f"{int(r['misses_outside'])}",
                        "newly missed / found": f"{int(r['newly_missed'])} / "
                                                f"{int(r['newly_found'])}",
                        "McNemar p": f"{r['mcnemar_p']:.3g}",
                        "FPs ours -> outside": f"{int(r['fp_ours'])} -> {int(r['fp_outside'])}",
                        "change in FPs per frame [95 %]":
                            f"{r['fp_change_per_frame']:+.3f} [{r['fp_change_low']:+.3f}, "
                            f"{r['fp_change_high']:+.3f}]",
                        "verdict": r["verdict"]})
        if pd.notna(r.get("edge_frames")):
            row["edge F ours -> outside [95 % of the change]"] = (
                f"{r['edge_f_ours']:.3f} -> {r['edge_f_outside']:.3f} "
                f"[{r['edge_f_low']:+.3f}, {r['edge_f_high']:+.3f}]")
        rows.append(row)
    return [*lines, to_markdown(pd.DataFrame(rows).fillna("-"))]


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
    matcher = results[results["model"].isin(MEASURED)]
    if not matcher.empty:
        cols = [c for c in METRICS if c in matcher]
        t = matcher.groupby(["model", "fill"], sort=False)[
            ["measured_fraction", *cols]].mean().round(4)
        lines += ["## As the matcher made them", "", "`outside`: the holes of the outside "
                  "matcher's disparity files, where it gave none.", "",
                  to_markdown(t.reset_index())]
    paired = run / "holes_compare.csv"
    if paired.is_file():
        lines += comparison_section(pd.read_csv(paired))
    for metric in METRICS:
        if metric in results and results[metric].notna().any():
            write_atomic(run / f"{metric}.png", curves(results, metric))
            lines += [f"## {METRICS[metric]}", "", f"![{metric}]({metric}.png)", ""]
    report = run / "report.md"
    write_atomic(report, "\n".join(lines))
    return report
