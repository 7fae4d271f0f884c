"""The statistics of a recognition run, computed once when the run is made.

From the per-object and per-false-positive tables only (never from the aggregates), one
row per method (``table1_stats.csv``):

- ``misses`` of ``objects``, the miss rate and its Wilson 95 % interval;
- false positives, per frame, with a seeded bootstrap 95 % interval over frames;
- the spread across seeds (misses and false positives of each seed: min, max, sd);
- against the reference method (``variable``): the exact McNemar p-value on the objects
  the two disagree on, the paired bootstrap interval of the change in false positives per
  frame, and the verdict of :func:`harness.compare.compare_methods`.

``reports`` only formats this file.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from harness.compare import compare_methods
from harness.stats import bootstrap_mean, wilson_interval

#: The method every other is tested against (the paper's claim is about it).
REFERENCE = "variable"
RESAMPLES = 10_000


def _frame_fp_counts(outcomes: pd.DataFrame, fps: pd.DataFrame, method: str) -> np.ndarray:
    frames = outcomes[["seed", "scene_hash"]].drop_duplicates()
    counts = fps[fps["method"] == method].groupby(["seed", "scene_hash"]).size()
    keys = list(frames.itertuples(index=False, name=None))
    return np.array([counts.get(k, 0) for k in keys], float)


def recognition_stats(outcomes: pd.DataFrame, false_positives: pd.DataFrame, *,
                      reference: str = REFERENCE, resamples: int = RESAMPLES,
                      seed: int = 0) -> pd.DataFrame:
    """One row per method of ``outcomes`` (in order of appearance); see the module doc."""
    methods = list(dict.fromkeys(outcomes["method"]))
    seeds = sorted(outcomes["seed"].unique())
    rows = []
    for m in methods:
        o = outcomes[outcomes["method"] == m]
        n, k = len(o), int((~o["hit"].astype(bool)).sum())
        lo, hi = wilson_interval(k, n) if n else (np.nan, np.nan)
        per_frame = _frame_fp_counts(outcomes, false_positives, m)
        fp = bootstrap_mean(per_frame, resamples=resamples, seed=seed)
        f = false_positives[false_positives["method"] == m]
        miss_by_seed = [int((~o.loc[o["seed"] == s, "hit"].astype(bool)).sum()) for s in seeds]
        fp_by_seed = [int((f["seed"] == s).sum()) for s in seeds]
        row = {"method": m, "frames": len(per_frame), "objects": n, "misses": k,
               "miss_rate": k / n if n else np.nan, "miss_low": lo, "miss_high": hi,
               "false_positives": int(per_frame.sum()), "fp_per_frame": fp.estimate,
               "fp_low": fp.low, "fp_high": fp.high, "seeds": len(seeds),
               "misses_min": min(miss_by_seed), "misses_max": max(miss_by_seed),
               "misses_sd": float(np.std(miss_by_seed, ddof=1)) if len(seeds) > 1 else 0.0,
               "fp_min": min(fp_by_seed), "fp_max": max(fp_by_seed),
               "fp_sd": float(np.std(fp_by_seed, ddof=1)) if len(seeds) > 1 else 0.0}
        if reference in methods and m != reference:
            c = compare_methods(outcomes, false_positives, outcomes, false_positives,
                                method_a=m, method_b=reference, label_a=m,
                                label_b=reference, resamples=resamples, seed=seed)
            row.update({"p_vs_" + reference: c.mcnemar.pvalue,
                        reference + "_fewer_misses": c.mcnemar.c - c.mcnemar.b,
                        "fp_change_" + reference: c.false_positives_per_frame.estimate,
                        "fp_change_low": c.false_positives_per_frame.low,
                        "fp_change_high": c.false_positives_per_frame.high,
                        "verdict_" + reference: c.verdict})
        rows.append(row)
    return pd.DataFrame(rows)
