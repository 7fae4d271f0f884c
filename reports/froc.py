"""Free-response curves of a recognition run: misses against false positives per frame as
the candidates' score cut-off rises, and each method's misses at matched false positives.

The tuned operating point keeps every candidate; raising a cut-off on the candidates'
scores drops the weakest first, which trades false positives for misses along one curve
per method (the free-response ROC of detection studies, here with misses on the y axis).
Comparing methods at the same number of false positives per frame removes the choice of
each one's operating point from the comparison: a method better at every budget is better
whatever a false positive is worth against a miss.

Only ``outcomes.csv`` (``hit_score``: the best score among the candidates on the object)
and ``false_positives.csv`` (``score``) are read.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from reports.figures import _figure, _png, method_styles

#: False positives per frame at which :func:`matched_misses` reads each curve: the paper's
#: range, 0.3-0.9 (its Table 1 has 14-45 false positives over 48 frames).
BUDGETS = (0.3, 0.6, 0.9)


def froc_curves(outcomes: pd.DataFrame, fps: pd.DataFrame, frames: int) -> pd.DataFrame:
    """Each method's free-response curve.

    Parameters
    ----------
    outcomes : DataFrame
        ``outcomes.csv``: ``method``, ``hit_score`` (NaN for an object no candidate hit).
    fps : DataFrame
        ``false_positives.csv``: ``method``, ``score``.
    frames : int
        Frames of the run (false positives are per frame).

    Returns
    -------
    DataFrame
        ``method``, ``cutoff`` (candidates with a score below it dropped; 0 keeps all),
        ``misses``, ``objects``, ``false_positives``, ``fp_per_frame``, one row per
        distinct cut-off, from all candidates kept to none.

    Examples
    --------
    >>> o = pd.DataFrame({"method": ["a", "a", "a"], "hit_score": [3.0, 1.0, np.nan]})
    >>> f = pd.DataFrame({"method": ["a", "a"], "score": [2.0, 0.5]})
    >>> c = froc_curves(o, f, 2)
    >>> c["cutoff"].tolist(), c["misses"].tolist(), c["false_positives"].tolist()
    ([0.0, 0.5, 1.0, 2.0, 3.0, inf], [1.0, 1.0, 1.0, 2.0, 2.0, 3.0], [2.0, 2.0, 1.0, 1.0, 0.0, 0.0])
    """
    rows = []
    for method, o in outcomes.groupby("method", sort=False):
        hit = o["hit_score"].to_numpy(dtype=np.float64)
        fp = fps.loc[fps["method"] == method, "score"].to_numpy(dtype=np.float64)
        cuts = np.unique(np.concatenate([[0.0], hit[np.isfinite(hit)], fp, [np.inf]]))
        hit_sorted = np.sort(np.where(np.isfinite(hit), hit, -np.inf))
        fp_sorted = np.sort(fp)
        # A candidate is kept when its score is at least the cut-off.
        misses = np.searchsorted(hit_sorted, cuts, side="left")
        false = fp.size - np.searchsorted(fp_sorted, cuts, side="left")
        rows.append(pd.DataFrame({"method": method, "cutoff": cuts,
                                  "misses": misses.astype(float), "objects": len(o),
                                  "false_positives": false.astype(float),
                                  "fp_per_frame": false / max(frames, 1)}))
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(
        columns=["method", "cutoff", "misses", "objects", "false_positives", "fp_per_frame"])


def matched_misses(curves: pd.DataFrame, budgets=BUDGETS) -> pd.DataFrame:
    """Each method's fewest misses with at most ``b`` false positives per frame, for each
    budget ``b``: the curve read at that budget (columns ``misses@b``). Every curve ends
    with no candidate kept, so every budget is reached."""
    out = {}
    for method, c in curves.groupby("method", sort=False):
        out[method] = {f"misses@{b:g}": float(c.loc[c["fp_per_frame"] <= b + 1e-12,
                                                    "misses"].min()) for b in budgets}
    return pd.DataFrame.from_dict(out, orient="index").rename_axis("method").reset_index()


def froc_png(curves: pd.DataFrame, *, budgets=BUDGETS) -> bytes:
    """The curves as one chart: misses (share of objects) against false positives per
    frame, one line per method, the budgets as dotted verticals."""
    fig = _figure(6.4, 4.2)
    ax = fig.add_subplot()
    methods = list(dict.fromkeys(curves["method"]))
    for m, style in zip(methods, method_styles(methods), strict=True):
        c = curves[curves["method"] == m].sort_values("fp_per_frame")
        line = {k: v for k, v in style.items() if k not in ("marker", "ms")}
        ax.step(c["fp_per_frame"], c["misses"] / c["objects"], where="post", **line)
    for b in budgets:
        ax.axvline(b, color="0.6", linestyle=":", linewidth=1)
    top = float(curves["fp_per_frame"].max()) if len(curves) else 1.0
    ax.set_xlim(0, max(min(top, 3.0), max(budgets) * 1.2))
    ax.set_ylim(0, 1)
    ax.set_xlabel("false positives per frame")
    ax.set_ylabel("share of items missed")
    ax.set_title("Free-response curves (score cut-off from all candidates to none)")
    ax.legend(fontsize=7, ncol=2, frameon=False)
    return _png(fig)
