"""Adaptive Canny (bank 1, 2, 4; sigma = K / R for a 4-25 m range ramp) against
scikit-image's single-scale Canny and OpenCV's Canny on the blurred image."""

from __future__ import annotations

import cv2
import numpy as np
from skimage import data, feature

from benchmarks.common import median_time, row
from rangescale import detect_edges, scale_from_range
from rangescale.edges import hysteresis, nonmax_suppression
from rangescale.scale import ScaleBank, bank_responses


def _image(height: int, width: int) -> np.ndarray:
    img = data.camera().astype(np.float32) / 255
    return cv2.resize(img, (width, height), interpolation=cv2.INTER_LINEAR)


def _sigma(height: int, width: int) -> np.ndarray:
    r = np.tile(np.linspace(25.0, 4.0, height, dtype=np.float32)[:, None], (1, width))
    return scale_from_range(r, 16.0).sigma


def main() -> None:
    print("canny: 750x500, adaptive sigma = K / R (bank 1, 2, 4), medians of 9 runs")
    img, sig = _image(500, 750), _sigma(500, 750)
    u8 = (img * 255).astype(np.uint8)
    t_sk = median_time(lambda: feature.canny(img, 2.0), 9)
    t_ours = median_time(lambda: detect_edges(img, sig), 9)
    t_const = median_time(lambda: detect_edges(img, 2.0), 9)
    t_cv = median_time(lambda: cv2.Canny(cv2.GaussianBlur(u8, (0, 0), 2.0), 40, 100), 9)
    print(row("skimage.feature.canny(sigma=2) [reference]", t_sk, t_sk))
    print(row("rangescale canny(sigma=K/R), 3 scales", t_ours, t_sk))
    print(row("rangescale canny(sigma=2.0)", t_const, t_sk))
    print(row("cv2.Canny on cv2.GaussianBlur(sigma=2)", t_cv, t_sk))
    bank = ScaleBank()
    (gx, gy), _ = bank_responses(img, sig, ("dx", "dy"), bank, cv2.BORDER_REPLICATE,
                                 normalized=True)
    mag = cv2.magnitude(gx, gy)
    thin = nonmax_suppression(gx, gy, mag)
    sup = np.where(thin, mag, 0).astype(np.float32)
    print("  stages of the adaptive run:")
    print(row("  level weights", median_time(lambda: bank.level_weights(sig), 9), t_ours))
    print(row("  6 filters + interpolation", median_time(lambda: bank_responses(
        img, sig, ("dx", "dy"), bank, cv2.BORDER_REPLICATE, normalized=True), 9), t_ours))
    print(row("  non-maximum suppression", median_time(
        lambda: nonmax_suppression(gx, gy, mag), 9), t_ours))
    print(row("  quantile thresholds", median_time(lambda: np.quantile(mag, 0.7), 9), t_ours))
    print(row("  hysteresis", median_time(lambda: hysteresis(sup, 0.01, 0.03), 9), t_ours))
    print("  scaling (adaptive / skimage at the same size):")
    for mp, (h, w) in (("0.25 MP", (408, 612)), ("1 MP", (816, 1224)), ("4 MP", (1632, 2448))):
        im, sg = _image(h, w), _sigma(h, w)
        a = median_time(lambda im=im, sg=sg: detect_edges(im, sg), 5)
        b = median_time(lambda im=im: feature.canny(im, 2.0), 5)
        print(row(f"  {mp} ({w}x{h})", a, b, f"skimage {b * 1e3:.0f} ms"))
