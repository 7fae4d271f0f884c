"""Paper-style tables from a results table (pandas): Markdown, CSV and LaTeX."""

from __future__ import annotations

import itertools
from importlib import resources

import numpy as np
import pandas as pd

#: Range bands (metres) for the per-band table.
RANGE_BANDS = (4.0, 10.0, 15.0, 20.0, 25.0, 30.0)


def paper_table1() -> pd.DataFrame:
    """Olson (2000), Table 1: the published false negatives and false positives (48 images,
    one ordnance item each)."""
    with resources.files("reports").joinpath("data/olson2000_table1.csv").open() as fh:
        return pd.read_csv(fh, dtype={"method": str})


def method_order(results: pd.DataFrame) -> list[str]:
    """Methods in the order the experiment declared them (first appearance)."""
    return list(dict.fromkeys(results["method"]))


def recognition_table(results: pd.DataFrame, *, with_paper: bool = True) -> pd.DataFrame:
    """One row per method: frames, objects, false negatives, false positives, and the
    smallest range at which the method missed; with the paper's numbers alongside."""
    g = results.groupby("method", sort=False)
    table = pd.DataFrame({
        "frames": g["scene_hash"].nunique(),
        "objects": g["objects"].sum(),
        "false_negatives": g["false_negatives"].sum(),
        "false_positives": g["false_positives"].sum(),
        "first_miss_m": results[results["false_negatives"] > 0].groupby(
            "method", sort=False)["range_m"].min(),
    }).reindex(method_order(results))
    table.index.name = "method"
    table = table.reset_index()
    if with_paper:
        paper = paper_table1().rename(columns={"false_negatives": "paper_fn",
                                               "false_positives": "paper_fp"})
        table = table.merge(paper, on="method", how="left")
    return table


def stats_table(table: pd.DataFrame, stats: pd.DataFrame,
                reference: str = "variable") -> pd.DataFrame:
    """Table 1 with its statistics (``table1_stats.csv``, made when the run was): each
    method's misses with the Wilson 95 % interval of the miss rate, false positives per
    frame with their bootstrap interval, the exact McNemar p-value against ``reference``
    and, over several seeds, the range of misses across seeds."""
    s = stats.set_index("method")
    out = table.set_index("method")
    out["miss_rate_95"] = [f"{s.loc[m, 'miss_rate']:.3f} [{s.loc[m, 'miss_low']:.3f}, "
                           f"{s.loc[m, 'miss_high']:.3f}]" if m in s.index else "-"
                           for m in out.index]
    out["fp_per_frame_95"] = [f"{s.loc[m, 'fp_per_frame']:.3f} [{s.loc[m, 'fp_low']:.3f}, "
                              f"{s.loc[m, 'fp_high']:.3f}]" if m in s.index else "-"
                              for m in out.index]
    col = f"p_vs_{reference}"
    if col in s:
        out[f"p_mcnemar_vs_{reference}"] = [
            "-" if m not in s.index or pd.isna(s.loc[m, col]) else f"{s.loc[m, col]:.3g}"
            for m in out.index]
    if int(s["seeds"].max()) > 1:
        out["misses_per_seed"] = [f"{int(s.loc[m, 'misses_min'])}-{int(s.loc[m, 'misses_max'])}"
                                  if m in s.index else "-" for m in out.index]
    return out.reset_index()


def band_labels(bands) -> list[str]:
    """``["4-10 m", ...]`` for band edges ``[4, 10, ...]``."""
    return [f"{lo:g}-{hi:g} m" for lo, hi in itertools.pairwise(bands)]


def band_table(results: pd.DataFrame, bands=RANGE_BANDS) -> pd.DataFrame:
    """False negatives per range band (rows: methods; columns: bands), and per band the
    number of objects."""
    labels = band_labels(bands)
    band = pd.cut(results["range_m"], list(bands), labels=labels, include_lowest=True)
    fn = results.assign(band=band).pivot_table(index="method", columns="band",
                                               values="false_negatives", aggfunc="sum",
                                               observed=False).reindex(method_order(results))
    objects = results.assign(band=band).drop_duplicates("scene_hash").groupby(
        "band", observed=False)["objects"].sum()
    fn.loc["objects"] = objects
    fn.columns = [str(c) for c in fn.columns]
    return fn.reset_index().rename(columns={"index": "method"})


def _fmt(v) -> str:
    if isinstance(v, float):
        if np.isnan(v):
            return "-"
        return f"{int(v)}" if v.is_integer() else f"{v:.3g}"
    return str(v)


def to_markdown(table: pd.DataFrame) -> str:
    cols = list(table.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in table.iterrows():
        lines.append("| " + " | ".join(_fmt(row[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"


def to_latex(table: pd.DataFrame, caption: str = "") -> str:
    cols = list(table.columns)
    esc = [c.replace("_", r"\_") for c in cols]
    lines = [r"\begin{table}[t]", r"\centering", r"\begin{tabular}{l" + "r" * (len(cols) - 1)
             + "}", r"\hline", " & ".join(esc) + r" \\", r"\hline"]
    for _, row in table.iterrows():
        lines.append(" & ".join(_fmt(row[c]).replace("_", r"\_") for c in cols) + r" \\")
    lines += [r"\hline", r"\end{tabular}"]
    if caption:
        lines.append(rf"\caption{{{caption}}}")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"
