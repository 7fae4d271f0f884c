"""Adaptive Canny (bank 1, 2, 4; sigma = K / R for a 4-25 m range ramp) against
scikit-image's single-scale Canny (sigma 2), the peer every row is a ratio to, and OpenCV's
Canny on the blurred image; then the adaptive run's stages and its scaling with size."""

from __future__ import annotations

import cv2
import numpy as np
from skimage import data, feature

from benchmarks.common import interleaved_times, row
from rangescale import detect_edges, scale_from_range
from rangescale.edges import _link, _quantile, _suppress
from rangescale.scale import ScaleBank, _block_scratch, _filter_into, bank_responses

REPEAT = 11


def _image(height: int, width: int) -> np.ndarray:
    img = data.camera().astype(np.float32) / 255
    return cv2.resize(img, (width, height), interpolation=cv2.INTER_LINEAR)


def _sigma(height: int, width: int) -> np.ndarray:
    r = np.tile(np.linspace(25.0, 4.0, height, dtype=np.float32)[:, None], (1, width))
    return scale_from_range(r, 16.0).sigma


def _weights(bank: ScaleBank, sig: np.ndarray) -> None:
    """The bank's per-pixel weights alone, as bank_responses computes them."""
    clamped = np.clip(sig, np.float32(bank.sigma_min), np.float32(bank.sigma_max))
    zf = bank._log_index(clamped)
    w = np.empty(sig.shape, np.float32)
    for n in range(bank.levels):
        for r0, r1, scratch, near in _block_scratch(sig.shape):
            bank._weights_into(n, zf[r0:r1], w[r0:r1], scratch, near)


def main() -> None:
    print(f"canny: 750x500, adaptive sigma = K / R (bank 1, 2, 4), medians of {REPEAT} "
          "round-robin runs; ratios to skimage.feature.canny(sigma=2)")
    img, sig = _image(500, 750), _sigma(500, 750)
    u8 = (img * 255).astype(np.uint8)
    bank = ScaleBank()
    border = cv2.BORDER_REPLICATE
    (gx, gy), _ = bank_responses(img, sig, ("dx", "dy"), bank, border, normalized=True)
    mag = cv2.magnitude(gx, gy)
    high = _quantile(mag, 0.7)
    low = 0.4 * high
    weak, strong = _suppress(gx, gy, mag, None, low, high, is_hypot=True)
    t = interleaved_times({
        "skimage": lambda: feature.canny(img, 2.0),
        "adaptive": lambda: detect_edges(img, sig),
        "constant": lambda: detect_edges(img, 2.0),
        "opencv": lambda: cv2.Canny(cv2.GaussianBlur(u8, (0, 0), 2.0), 40, 100),
        "weights": lambda: _weights(bank, sig),
        "filters": lambda: [_filter_into(img, s, k, border, None)
                            for s in bank.sigmas for k in ("dx", "dy")],
        "responses": lambda: bank_responses(img, sig, ("dx", "dy"), bank, border,
                                            normalized=True),
        "magnitude": lambda: cv2.magnitude(gx, gy),
        "quantile": lambda: _quantile(mag, 0.7),
        "nms": lambda: _suppress(gx, gy, mag, None, low, high, is_hypot=True),
        "hysteresis": lambda: _link(weak, strong),
    }, REPEAT)
    sk = t["skimage"]
    print(row("skimage.feature.canny(sigma=2) [peer]", sk, sk))
    print(row("rangescale canny(sigma=K/R), 3 scales", t["adaptive"], sk))
    print(row("rangescale canny(sigma=2.0)", t["constant"], sk))
    print(row("cv2.Canny on cv2.GaussianBlur(sigma=2)", t["opencv"], sk))
    print("  stages of the adaptive run (ratios to skimage):")
    interp = t["responses"] - t["filters"]
    for name, key in (("level weights (log index + parabola)", "weights"),
                      ("6 filters (sepFilter2D, float32)", "filters"),
                      ("interpolation incl. weights (responses - filters)", None),
                      ("gradient magnitude", "magnitude"),
                      ("quantile threshold (one partition)", "quantile"),
                      ("non-maximum suppression + thresholds", "nms"),
                      ("hysteresis (8-connected components)", "hysteresis")):
        seconds = interp if key is None else t[key]
        print(row(f"  {name}", seconds, sk))
    print("  scaling (adaptive / skimage at the same size):")
    for mp, (h, w) in (("0.25 MP", (408, 612)), ("1 MP", (816, 1224)), ("4 MP", (1632, 2448))):
        im, sg = _image(h, w), _sigma(h, w)
        ts = interleaved_times({"ours": lambda im=im, sg=sg: detect_edges(im, sg),
                                "skimage": lambda im=im: feature.canny(im, 2.0)}, 5)
        print(row(f"  {mp} ({w}x{h})", ts["ours"], ts["skimage"],
                  f"skimage {ts['skimage'] * 1e3:.0f} ms"))
