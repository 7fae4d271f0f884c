"""The holes experiment's outside matcher against ours, paired on the same frames.

With ``[pipeline] range_source = "disparity-files"`` the holes experiment adds the hole
model ``outside``: the pixels where the outside matcher's files give no disparity,
punched into the true range like every other model, beside ``matcher``, the holes of the
pipeline's own matcher. For both, every object's outcome and every false positive of the
variable-scale method is kept per fill (methods ``matcher/FILL`` and ``outside/FILL`` in
``outcomes.csv`` and ``false_positives.csv``), so that :func:`holes_comparison` can pair
them object by object with :func:`harness.compare.compare_methods` (the exact McNemar
test, paired bootstrap intervals over frames, the verdict), and frame by frame for edge F
on the frames with albedo edges.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from harness.compare import compare_methods
from harness.stats import RESAMPLES, paired_bootstrap

#: The hole models measured from matchers rather than punched (ours, the outside one's).
OURS, OUTSIDE = "matcher", "outside"


def object_outcomes(base: dict, method: str, records: list[dict], candidates, score,
                    truth_range: np.ndarray, *,
                    los_angle: Callable[[float], float]) -> tuple[list[dict], list[dict]]:
    """One outcome row per sought object and one row per false positive of a method on a
    frame, in the columns of a recognition run's ``outcomes.csv`` and
    ``false_positives.csv`` (``base``: the frame's columns; ``los_angle``: an object's
    angle to the line of sight from its yaw, :func:`harness.tasks.los_angle`)."""
    targets = [r for r in records if r.get("kind") == "ordnance"]
    outcomes = []
    for rec, hits in zip(targets, score.matches, strict=True):
        idx = np.flatnonzero(hits)
        outcomes.append({**base, "method": method, "object_id": rec["id"],
                         "range_m": rec["range_m"], "yaw_deg": rec["yaw_deg"],
                         "los_angle_deg": los_angle(rec["yaw_deg"]),
                         "object_pixels": rec["pixels"], "hit": bool(idx.size),
                         "candidate": int(idx[0]) if idx.size else -1})
    h, w = truth_range.shape
    fps = []
    for i in np.flatnonzero(~score.correct):
        x, y = (float(v) for v in candidates.centre[i])
        r = truth_range[min(max(round(y), 0), h - 1), min(max(round(x), 0), w - 1)]
        fps.append({**base, "method": method, "candidate": int(i), "x": round(x, 2),
                    "y": round(y, 2), "range_m": float(r) if np.isfinite(r) else None})
    return outcomes, fps


def holes_comparison(results: pd.DataFrame, outcomes: pd.DataFrame,
                     false_positives: pd.DataFrame, *, resamples: int = RESAMPLES,
                     seed: int = 0) -> pd.DataFrame:
    """``outside`` against ``matcher``, one row per fill method (B = outside, A = ours).

    Returns
    -------
    DataFrame
        ``fill``, the holes' mean share of the ground-truth pixels (``holes_ours``,
        ``holes_outside``); with sought objects, ``frames``, ``objects``, the misses and
        false positives of each, ``newly_missed`` / ``newly_found``, ``mcnemar_p``, the
        paired bootstrap interval of the change in false positives per frame and the
        verdict of :func:`harness.compare.compare_methods`; with albedo edges,
        ``edge_frames``, the mean edge F of each and the paired bootstrap interval of the
        change per frame. Empty when the run has no ``outside`` model.
    """
    if "model" not in results or not (results["model"] == OUTSIDE).any():
        return pd.DataFrame()
    rows = []
    for fill in dict.fromkeys(results.loc[results["model"] == OUTSIDE, "fill"]):
        row: dict = {"fill": fill}
        for label, model in (("ours", OURS), ("outside", OUTSIDE)):
            sub = results[(results["model"] == model) & (results["fill"] == fill)]
            row[f"holes_{label}"] = float(sub["measured_fraction"].mean())
        a, b = f"{OURS}/{fill}", f"{OUTSIDE}/{fill}"
        methods = set(outcomes["method"]) if "method" in outcomes else set()
        if {a, b} <= methods:
            c = compare_methods(outcomes, false_positives, outcomes, false_positives,
                                method_a=a, method_b=b, label_a=a, label_b=b,
                                resamples=resamples, seed=seed)
            d = c.false_positives_per_frame
            row.update({"frames": c.frames, "objects": c.objects, "misses_ours": c.misses_a,
                        "misses_outside": c.misses_b, "newly_missed": c.mcnemar.b,
                        "newly_found": c.mcnemar.c, "mcnemar_p": c.mcnemar.pvalue,
                        "fp_ours": c.false_positives_a, "fp_outside": c.false_positives_b,
                        "fp_change_per_frame": d.estimate, "fp_change_low": d.low,
                        "fp_change_high": d.high, "verdict": c.verdict})
        if "edge_f" in results:
            f = results[results["fill"] == fill].pivot_table(
                index=["seed", "scene_hash"], columns="model", values="edge_f")
            if {OURS, OUTSIDE} <= set(f.columns):
                f = f[[OURS, OUTSIDE]].dropna()
                if len(f):
                    ci = paired_bootstrap(f[OURS].to_numpy(), f[OUTSIDE].to_numpy(),
                                          resamples=resamples, seed=seed)
                    row.update({"edge_frames": len(f), "edge_f_ours": float(f[OURS].mean()),
                                "edge_f_outside": float(f[OUTSIDE].mean()),
                                "edge_f_change": ci.estimate, "edge_f_low": ci.low,
                                "edge_f_high": ci.high})
        rows.append(row)
    return pd.DataFrame(rows)
