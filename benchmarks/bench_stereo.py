"""stereo_match against cv2.StereoBM and cv2.StereoSGBM on a 750x500 pair, 128
disparities: median time, bad-2 and coverage on the same pair."""

from __future__ import annotations

import cv2
import numpy as np

from benchmarks.common import median_time, row
from rangescale import stereo_match, stereo_metrics
from scenes.cache import FrameCache
from scenes.families import family_specs


def main() -> None:
    frame = FrameCache().get(family_specs("table1", 1, seed=99)[0])
    left, right = frame.left, frame.right
    gt, gv = frame.disparity, frame.valid
    u8l = (np.clip(left, 0, 1) ** (1 / 2.2) * 255).astype(np.uint8)
    u8r = (np.clip(right, 0, 1) ** (1 / 2.2) * 255).astype(np.uint8)
    bm = cv2.StereoBM_create(numDisparities=128, blockSize=7)
    sgbm = cv2.StereoSGBM_create(0, 128, 5, P1=8 * 25, P2=32 * 25, disp12MaxDiff=1,
                                 uniquenessRatio=10, speckleWindowSize=100, speckleRange=2)

    def cv_disp(matcher):
        d = matcher.compute(u8l, u8r).astype(np.float32) / 16.0
        return np.where(d > 0, d, np.nan)

    print("stereo: rendered 750x500 table1 pair, disparities 0-128, medians of 5 runs")
    t_sg = median_time(lambda: sgbm.compute(u8l, u8r), 5)
    for name, fn in (("cv2.StereoSGBM [reference]", lambda: cv_disp(sgbm)),
                     ("cv2.StereoBM (7x7)", lambda: cv_disp(bm)),
                     ("rangescale.stereo_match (7x7 LoG SSD)",
                      lambda: stereo_match(left, right, 128).values)):
        t = median_time(fn, 5)
        m = stereo_metrics(fn(), gt, gv)
        print(row(name, t, t_sg, f"bad-2 {m['bad2']:.4f}  coverage {m['coverage']:.3f}  "
                                f"mae {m['mae']:.3f} px"))
