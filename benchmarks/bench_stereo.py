"""stereo_match against cv2.StereoBM and cv2.StereoSGBM on the same pairs: median time
(ratio against SGBM measured in the same run), bad-2, coverage and MAE.

Two kinds of pair: a rendered 750x500 table1 frame searched over 128 disparities, and
photographs from ``skimage.data`` warped by a known disparity field (a slanted plane and a
raised patch that occludes; exact ground truth, Gaussian sensor noise), searched over 64.
Each pair also shows the full-resolution window alone (``coarse_windows=()``) and the
coarse guard that keeps more near depth steps (``coarse_guard='texture'``), and ends
with a line that checks the targets: on the rendered pair time <= 1.5x SGBM and bad-2 /
coverage at least those of the full-resolution window alone; on a photo pair coverage
>= SGBM's with bad-2 <= StereoBM's, and how that coverage margin spreads over ten draws
of the noise.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from benchmarks.common import median_time, row
from rangescale import stereo_match, stereo_metrics

#: Photo pairs (background, patch, seed); seeds outside the 1000-1999 tuning set.
PHOTO_PAIRS = (("camera", "astronaut", 0), ("coffee", "chelsea", 1),
               ("astronaut", "rocket", 2))
#: Noise draws over which each photo pair's coverage margin over SGBM is summarised.
NOISE_SEEDS = tuple(range(10))
#: Interleaved repeats on the rendered pair, the target's (the machine is shared).
RENDERED_REPEAT = 11
#: stereo_match's quality on the rendered pair when this round of speed work began
#: (commit 66e95fe); the target holds the time with these or better.
TODAY_BAD2 = 0.001288421486626185
TODAY_COVERAGE = 0.9401633153296945


def _photo_pair(background: str, foreground: str, seed: int):
    # The pair builder lives with the tests, which check its ground truth.
    tests = Path(__file__).resolve().parents[1] / "tests" / "rangescale"
    if str(tests) not in sys.path:
        sys.path.insert(0, str(tests))
    from stereo_pairs import photo_pair

    return photo_pair(background, foreground, seed=seed)


def _sgbm(n_disp: int):
    return cv2.StereoSGBM_create(0, n_disp, 5, P1=8 * 25, P2=32 * 25, disp12MaxDiff=1,
                                 uniquenessRatio=10, speckleWindowSize=100, speckleRange=2)


def _cv_disp(matcher, u8l, u8r):
    """An OpenCV matcher's disparity in px, NaN where it gave none."""
    d = matcher.compute(u8l, u8r).astype(np.float32) / 16.0
    return np.where(d > 0, d, np.nan)


def _compare(title: str, left, right, gt, gv, n_disp: int, *, gamma: float = 1.0,
             repeat: int = 5) -> dict:
    u8l = (np.clip(left, 0, 1) ** (1 / gamma) * 255).astype(np.uint8)
    u8r = (np.clip(right, 0, 1) ** (1 / gamma) * 255).astype(np.uint8)
    bm = cv2.StereoBM_create(numDisparities=n_disp, blockSize=7)
    sgbm = _sgbm(n_disp)
    print(title)
    ours, fine = "rangescale.stereo_match (7x7 + coarse 15/23)", "  full-resolution 7x7 only"
    texture = "  coarse_guard='texture'"
    methods = (("cv2.StereoSGBM [reference]", lambda: _cv_disp(sgbm, u8l, u8r)),
               ("cv2.StereoBM (7x7)", lambda: _cv_disp(bm, u8l, u8r)),
               (ours, lambda: stereo_match(left, right, n_disp).values),
               (fine, lambda: stereo_match(left, right, n_disp, coarse_windows=()).values),
               (texture, lambda: stereo_match(left, right, n_disp,
                                              coarse_guard="texture").values))
    # Interleaved repeats, so that a busy machine slows every method alike.
    times: dict[str, list[float]] = {name: [] for name, _ in methods}
    for _ in range(repeat):
        for name, fn in methods:
            times[name].append(median_time(fn, 1, warmup=0))
    t_ref = float(np.median(times[methods[0][0]]))
    scores = {}
    for name, fn in methods:
        m = scores[name] = stereo_metrics(fn(), gt, gv)
        print(row(name, float(np.median(times[name])), t_ref,
                  f"bad-2 {m.bad2:.4f}  coverage {m.coverage:.3f}  mae {m.mae:.3f} px"))
    return {"ratio": float(np.median(times[ours])) / t_ref, "ours": scores[ours],
            "seconds": float(np.median(times[ours])), "sgbm_seconds": t_ref,
            "fine": scores[fine], "sgbm": scores[methods[0][0]],
            "bm": scores[methods[1][0]]}


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT MET"


def main() -> None:
    from scenes import frame_cache
    from scenes.families import family_specs

    frame = frame_cache().get(family_specs("table1", 1, seed=99)[0])
    r = _compare(f"stereo: rendered 750x500 table1 pair, disparities 0-128, medians of "
                 f"{RENDERED_REPEAT} runs", frame.left, frame.right, frame.disparity,
                 frame.valid, 128, gamma=2.2, repeat=RENDERED_REPEAT)
    o, f = r["ours"], r["fine"]
    quality = o.bad2 <= TODAY_BAD2 and o.coverage >= TODAY_COVERAGE
    print(row("target: stereo_match against cv2.StereoSGBM", r["seconds"], r["sgbm_seconds"],
              f"bad-2 {o.bad2:.5f} (<= {TODAY_BAD2:.5f}) and coverage {o.coverage:.4f} (>= "
              f"{TODAY_COVERAGE:.4f}): {_verdict(quality)}", target=1.0, holds=quality))
    print(f"  bad-2 {o.bad2:.5f} <= {f.bad2:.5f} and coverage {o.coverage:.4f} >= "
          f"{f.coverage:.4f} (7x7 alone): "
          f"{_verdict(o.bad2 <= f.bad2 and o.coverage >= f.coverage)}")
    for background, foreground, seed in PHOTO_PAIRS:
        left, right, gt, visible = _photo_pair(background, foreground, seed)
        h, w = left.shape
        r = _compare(f"stereo: photo pair {background}+{foreground} (seed {seed}), {w}x{h}, "
                     f"disparities 0-64, noise sd 0.01, medians of 5 runs",
                     left, right, gt, visible, 64)
        o, sg, bm = r["ours"], r["sgbm"], r["bm"]
        print(f"  target: coverage {o.coverage:.3f} >= SGBM {sg.coverage:.3f} and bad-2 "
              f"{o.bad2:.4f} <= BM {bm.bad2:.4f}: "
              f"{_verdict(o.coverage >= sg.coverage and o.bad2 <= bm.bad2)}")
        # One noise draw decides little when the margin is a fraction of a percent.
        for guard in ("span", "texture"):
            margins = np.array([_coverage_margin(background, foreground, s, guard)
                                for s in NOISE_SEEDS])
            print(f"  coverage - SGBM's over noise seeds {NOISE_SEEDS[0]}-{NOISE_SEEDS[-1]}"
                  f", coarse_guard={guard!r}: min {margins.min():+.4f}, median "
                  f"{np.median(margins):+.4f}, max {margins.max():+.4f}; at least SGBM's "
                  f"on {int((margins >= 0).sum())} of {margins.size}")


def _coverage_margin(background: str, foreground: str, seed: int, guard: str) -> float:
    left, right, gt, visible = _photo_pair(background, foreground, seed)
    u8l, u8r = ((np.clip(a, 0, 1) * 255).astype(np.uint8) for a in (left, right))
    sgbm = stereo_metrics(_cv_disp(_sgbm(64), u8l, u8r), gt, visible).coverage
    ours = stereo_match(left, right, 64, coarse_guard=guard).values
    return stereo_metrics(ours, gt, visible).coverage - sgbm
