"""Why items were missed: the share of each method's misses that each stage lost, per
range band (the detection-analysis tables of Hoiem et al. 2012 and the COCO analysis tool).

Read from ``outcomes.csv``, whose ``miss_cause`` the run wrote (:mod:`harness.misses`):
``edges`` (the detector left less than half the outline), a recognizer cue (``sides``,
``side_length``, ``parallel``, ``antiparallel``, ``polarity``, ``width``, ``short``,
``long``, ``range``, ``interior``), ``merged`` or ``localisation``; and ``end_on``,
``truth_range_hit``.
"""

from __future__ import annotations

import pandas as pd

from reports.tables import band_labels

#: Cause columns in pipeline order (a cause no miss has is left out of the table).
CAUSES = ("edges", "sides", "side_length", "parallel", "antiparallel", "polarity", "width",
          "short", "long", "range", "interior", "merged", "localisation")


def miss_cause_table(outcomes: pd.DataFrame, bands) -> pd.DataFrame:
    """Per method and range band: ``objects``, ``misses`` and the share of the misses
    lost to each cause (columns named by the cause, in :data:`CAUSES` order), the share
    seen end-on, and the share that the true range would have found.

    Examples
    --------
    >>> o = pd.DataFrame({"method": ["v"] * 4, "range_m": [5.0, 6.0, 7.0, 20.0],
    ...                   "hit": [True, False, False, False],
    ...                   "miss_cause": ["", "edges", "width", "edges"],
    ...                   "end_on": [False, True, False, False],
    ...                   "truth_range_hit": [None, False, True, False]})
    >>> t = miss_cause_table(o, (4, 10, 30))
    >>> t[["band", "misses", "edges", "width"]].values.tolist()
    [['4-10 m', 2, 0.5, 0.5], ['10-30 m', 1, 1.0, 0.0], ['all', 3, 0.667, 0.333]]
    >>> t[["end_on", "true_range_finds"]].values.tolist()
    [[0.5, 0.5], [0.0, 0.0], [0.333, 0.333]]
    """
    o = outcomes.copy()
    o["miss_cause"] = o["miss_cause"].fillna("").astype(str)
    labels = band_labels(bands)
    o["band"] = pd.cut(o["range_m"], list(bands), right=False, labels=labels)
    present = [c for c in CAUSES if (o["miss_cause"] == c).any()]
    rows = []
    for method, g in o.groupby("method", sort=False):
        for band, b in [*((lab, g[g["band"] == lab]) for lab in labels), ("all", g)]:
            missed = b[~b["hit"].astype(bool)]
            n = len(missed)
            row = {"method": method, "band": band, "objects": len(b), "misses": n}
            for c in present:
                row[c] = round((missed["miss_cause"] == c).mean(), 3) if n else float("nan")
            row["end_on"] = round(missed["end_on"].astype(bool).mean(), 3) if n else float("nan")
            th = missed["truth_range_hit"]
            row["true_range_finds"] = (round(th.fillna(False).astype(bool).mean(), 3) if n
                                       else float("nan"))
            rows.append(row)
    return pd.DataFrame(rows)
