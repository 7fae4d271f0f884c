"""BSDS-protocol evaluation of one 750x500 edge map against one annotation at 2 px:
the Hopcroft-Karp count of ``edge_counts`` against the per-component assignment of
``match_edges`` (the previous implementation, the peer every row is a ratio to) and a
distance-transform match (many-to-one, what cheap evaluators do)."""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage as ndi
from skimage import data

from benchmarks.common import interleaved_times, row
from harness.edge_eval import edge_counts, fmeasure, match_edges
from rangescale import canny

MAX_DIST = 2.0


def _maps() -> tuple[np.ndarray, np.ndarray]:
    img = cv2.resize(data.camera().astype(np.float32) / 255, (750, 500),
                     interpolation=cv2.INTER_AREA)
    # A prediction and a stand-in annotation that disagree as real ones do: another
    # scale, so edges move, merge and vanish.
    return canny(img, 2.0), canny(img, 3.0)


def _assignment_counts(pred, gt) -> tuple[int, int]:
    mp, mg = match_edges(pred, gt, MAX_DIST)
    return int(mg.sum()), int(mp.sum())


def _distance_transform_f(pred, gt) -> float:
    d_gt = ndi.distance_transform_edt(~gt)
    d_pred = ndi.distance_transform_edt(~pred)
    return float(fmeasure(np.mean(d_pred[gt] <= MAX_DIST), np.mean(d_gt[pred] <= MAX_DIST)))


def main() -> None:
    pred, gt = _maps()
    print(f"eval: one 750x500 map ({pred.sum()} edge pixels) against one annotation "
          f"({gt.sum()}), {MAX_DIST:g} px, medians of 7 round-robin runs")
    t = interleaved_times({
        "assignment": lambda: _assignment_counts(pred, gt),
        "hk": lambda: edge_counts(pred, gt, MAX_DIST),
        "dt": lambda: _distance_transform_f(pred, gt),
    }, 7)
    c = edge_counts(pred, gt, MAX_DIST)
    n_r, n_p = _assignment_counts(pred, gt)
    ref = t["assignment"]
    print(row("match_edges, assignment per component [peer]", ref, ref,
              f"F {fmeasure(n_r / gt.sum(), n_p / pred.sum()):.4f}"))
    print(row("edge_counts (Hopcroft-Karp count)", t["hk"], ref,
              f"F {c.f:.4f}, counts {'equal' if (c.cntR, c.cntP) == (n_r, n_p) else 'DIFFER'}"))
    print(row("distance transform (many-to-one)", t["dt"], ref,
              f"F {_distance_transform_f(pred, gt):.4f}"))
