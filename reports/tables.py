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


#: Bins of the angle between an object's axis and the line of sight, degrees: 0 points
#: straight away from the camera (the paper's worst case: the two long sides fall together).
ANGLE_BINS = (0.0, 20.0, 45.0, 90.0)


def angle_table(outcomes: pd.DataFrame, bins=ANGLE_BINS) -> pd.DataFrame:
    """Misses per bin of line-of-sight angle (rows: methods; columns: bins, as
    ``misses / objects``), from the per-object ``outcomes`` table."""
    labels = [f"{a:g}-{b:g} deg" for a, b in itertools.pairwise(bins)]
    binned = outcomes.assign(angle=pd.cut(outcomes["los_angle_deg"], list(bins),
                                          labels=labels, include_lowest=True),
                             miss=~outcomes["hit"].astype(bool))
    misses = binned.pivot_table(index="method", columns="angle", values="miss",
                                aggfunc="sum", observed=False)
    objects = binned.pivot_table(index="method", columns="angle", values="miss",
                                 aggfunc="size", observed=False)
    order = [m for m in method_order(outcomes) if m in misses.index]
    table = pd.DataFrame({str(c): [f"{int(misses.at[m, c])} / {int(objects.at[m, c])}"
                                   for m in order] for c in misses.columns})
    table.insert(0, "method", order)
    return table


def _fmt(v) -> str:
    if isinstance(v, float):
        if np.isnan(v):
            return "-"
        return f"{int(v)}" if v.is_integer() else f"{v:.3g}"
    return str(v)


def markdown_cell(text: object) -> str:
    """A table cell's text made safe for a Markdown pipe table: one line, ``|`` escaped,
    and ``&`` and ``<`` as entities (Markdown passes raw HTML through; no tag or entity
    starts without them)."""
    out = " ".join(str(text).split())
    for raw, safe in (("&", "&amp;"), ("<", "&lt;"), ("|", "\\|")):
        out = out.replace(raw, safe)
    return out


_LATEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
          "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}",
          "^": r"\textasciicircum{}"}


def latex_cell(text: object) -> str:
    """A table cell's text for LaTeX: one line, every special character escaped."""
    return "".join(_LATEX.get(c, c) for c in " ".join(str(text).split()))


def csv_safe(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with every text cell that a spreadsheet would run as a formula (starting
    with ``=``, ``+``, ``-``, ``@``, a tab or a carriage return) prefixed with ``'``
    (OWASP's advice against CSV injection); numbers are left as they are."""
    def safe(v: object) -> object:
        if isinstance(v, str) and v[:1] in ("=", "+", "-", "@", "\t", "\r"):
            try:
                float(v)
                return v
            except ValueError:
                return "'" + v
        return v

    out = table.copy()
    for c in out.columns:
        if pd.api.types.is_object_dtype(out[c]) or pd.api.types.is_string_dtype(out[c]):
            out[c] = out[c].map(safe)
    return out.rename(columns={c: safe(c) for c in out.columns})


def to_markdown(table: pd.DataFrame) -> str:
    """A Markdown pipe table; cells are escaped (:func:`markdown_cell`), so a name that
    holds ``|``, a newline or markup cannot break it."""
    cols = list(table.columns)
    lines = ["| " + " | ".join(markdown_cell(c) for c in cols) + " |",
             "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in table.iterrows():
        lines.append("| " + " | ".join(markdown_cell(_fmt(row[c])) for c in cols) + " |")
    return "\n".join(lines) + "\n"


def to_latex(table: pd.DataFrame, caption: str = "") -> str:
    """A LaTeX ``table``; cells and headers are escaped (:func:`latex_cell`), the caption
    is LaTeX as given."""
    cols = list(table.columns)
    esc = [latex_cell(c) for c in cols]
    lines = [r"\begin{table}[t]", r"\centering", r"\begin{tabular}{l" + "r" * (len(cols) - 1)
             + "}", r"\hline", " & ".join(esc) + r" \\", r"\hline"]
    for _, row in table.iterrows():
        lines.append(" & ".join(latex_cell(_fmt(row[c])) for c in cols) + r" \\")
    lines += [r"\hline", r"\end{tabular}"]
    if caption:
        lines.append(rf"\caption{{{caption}}}")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"


def _band_suffixes(bands) -> list[tuple[str, str]]:
    """(label, column suffix) per band and for every range: ``("4-10 m", "_4-10m")``."""
    return [*((f"{lo:g}-{hi:g} m", f"_{lo:g}-{hi:g}m") for lo, hi in itertools.pairwise(bands)),
            ("all ranges", "")]


def has_scale_coverage(results: pd.DataFrame) -> bool:
    """Whether the rows carry the clamp fractions of the scale map (``clamp_low``, ...)."""
    return {"clamp_low", "clamp_high", "scale_pixels"} <= set(results.columns)


def scale_coverage_table(results: pd.DataFrame, bands) -> pd.DataFrame:
    """Share of pixels whose wanted scale ``K / R`` falls below or above the bank, per
    range band of the true range, over all pixels and over object pixels (percent).

    Parameters
    ----------
    results : DataFrame
        A run's ``results.csv``; the clamp columns repeat for every method of a frame, so
        one row per frame (``seed``, ``scene_hash``) is used.
    bands : sequence of float
        The band edges the run recorded (``[evaluation] range_bands``).

    Returns
    -------
    DataFrame
        One row per band and one for every range: ``band``, ``pixels %`` (the band's
        share of the pixels that see a surface), ``low %`` / ``high %`` of all its pixels,
        ``object pixels`` (count over the frames), ``object low %`` / ``object high %``.
        Pooled over frames (each pixel one vote); NaN where a band holds no pixel.
    """
    key = [c for c in ("seed", "scene_hash") if c in results]
    frames = results.drop_duplicates(key) if key else results.iloc[:1]
    total = frames["scale_pixels"].sum()
    rows = []

    def pooled(frac: str, px: str) -> float:
        if frac not in frames or px not in frames:
            return float("nan")
        n = frames[px].to_numpy(float)
        f = frames[frac].to_numpy(float)
        ok = n > 0
        return float(100 * (f[ok] * n[ok]).sum() / n[ok].sum()) if ok.any() else float("nan")

    for label, s in _band_suffixes(bands):
        px = f"scale_pixels{s}"
        if px not in frames:
            continue
        rows.append({"band": label,
                     "pixels %": 100 * frames[px].sum() / total if total else float("nan"),
                     "low %": pooled(f"clamp_low{s}", px),
                     "high %": pooled(f"clamp_high{s}", px),
                     "object pixels": int(frames[f"scale_object_pixels{s}"].sum()),
                     "object low %": pooled(f"clamp_object_low{s}", f"scale_object_pixels{s}"),
                     "object high %": pooled(f"clamp_object_high{s}",
                                             f"scale_object_pixels{s}")})
    return pd.DataFrame(rows).round(2)


def bank_sigmas(config: dict, resolved=None) -> tuple[float, ...]:
    """The scales of a run's bank: ``resolved`` (the manifest's ``bank_sigmas``, which
    runs record) when given, else from its config (``[pipeline] bank``; 1, 2, 4 when the
    file names none, the default of :class:`rangescale.ScaleBank`)."""
    if resolved:
        return tuple(float(s) for s in resolved)
    bank = (config.get("pipeline") or {}).get("bank") or {}
    if not isinstance(bank, dict) or "cover" in bank:
        raise ValueError("the run's bank is derived (bank = \"cover\") and its manifest "
                         "records no `bank_sigmas`; run it again to record them")
    s0, levels, ratio = (float(bank.get("sigma0", 1.0)), int(bank.get("levels", 3)),
                         float(bank.get("ratio", 2.0)))
    return tuple(s0 * ratio**n for n in range(levels))


def scale_caption(results: pd.DataFrame, config: dict, resolved=None) -> str:
    """The caption of the scale-coverage table: the bank (``resolved``: its scales, as
    the run recorded them), K and how K was made."""
    sigmas = ", ".join(f"{s:g}" for s in bank_sigmas(config, resolved))
    pipeline = config.get("pipeline") or {}
    fraction = float(pipeline.get("size_fraction", 0.25))
    diameter = (config.get("cues") or {}).get("diameter")
    K = float(results["scale_K"].median()) if "scale_K" in results else float("nan")
    how = ""
    if diameter:
        fx = K / (fraction * float(diameter))
        how = (f" = fx * size_fraction * D = {fx:g} * {fraction:g} * {float(diameter):g}")
    return (f"Bank sigma = {sigmas} px; K = {K:.4g} px m{how} (the wanted scale is K / R, "
            "R the range the methods used: "
            f"{pipeline.get('range_source', 'stereo')}, holes filled). Bands by the true "
            "range. `low`: K / R below the smallest scale (far pixels, smoothed more than "
            "asked); `high`: above the largest (near pixels, smoothed less than asked). "
            "Object pixels: the ground-truth masks of the ordnance. `pixels %`: the band's "
            "share of the pixels that see a surface; `all ranges` also holds those nearer "
            "or farther than every band.")


def has_variable(manifest: dict) -> bool:
    """Whether the run has a method with ``sigma = "variable"``."""
    methods = (manifest.get("config") or {}).get("methods") or []
    return any(isinstance(m, dict) and m.get("sigma") == "variable" for m in methods) or (
        "variable" in (manifest.get("methods") or []))


def scale_coverage_section(results: pd.DataFrame, manifest: dict) -> tuple[list[str], str]:
    """The "Scale coverage" section of a report (Markdown lines) and its table's text
    (for ``scale_coverage.md``); nothing when the run has no ``variable`` method or its
    rows predate the clamp columns."""
    if not has_variable(manifest) or not has_scale_coverage(results):
        return [], ""
    bands = (manifest.get("evaluation") or {}).get("range_bands") or []
    table = to_markdown(scale_coverage_table(results, bands))
    caption = scale_caption(results, manifest.get("config") or {},
                            manifest.get("bank_sigmas"))
    return ["## Scale coverage", "", caption, "", table], table


def sigma_labels_note(manifest: dict) -> list[str]:
    """The note on the paper's two sets of scale labels, when the run has both."""
    names = set(manifest.get("methods") or [])
    labels, text = {"1.0", "2.0", "4.0"}, {"0.8", "1.6", "3.2"}
    if not (labels <= names and text <= names):
        return []
    unions = [m for m in (manifest.get("config") or {}).get("methods") or []
              if isinstance(m, dict) and m.get("union")]
    pooled = "".join(f" `{u['name']}` pools {', '.join(f'`{x}`' for x in u['union'])}."
                     for u in unions)
    return ["**Which scales are which.** Olson (2000), Section 8, says the constant scales "
            "were sigma = 0.8, 1.6 and 3.2 and that `variable` interpolated from the same "
            "three; its Table 1 labels the rows 1.0, 2.0 and 4.0, and the text then calls "
            "the largest 'sigma = 4.0 pixels'. The paper is inconsistent, so this run has "
            "both sets: rows `1.0`, `2.0`, `4.0` are Table 1's labels taken as scales (the "
            "paper's numbers `paper_fn` / `paper_fp` sit beside them), rows `0.8`, `1.6`, "
            "`3.2` are the scales Section 8's text names. `variable` interpolates from the "
            "run's bank (see Scale coverage)." + pooled, ""]
