"""A plug-in detector: OpenCV's Canny, with Sobel gradients for orientation and magnitude.

It follows the protocol of :mod:`rangescale.detectors`, so the harness measures it exactly
as it measures the paper's methods::

    [[methods]]
    name = "cv-canny"
    detector = "opencv_canny:detect"     # with examples/ on PYTHONPATH
    params = { low = 40, high = 120 }

It ignores the range: a constant-scale detector, as a user's existing one might be.
"""

from __future__ import annotations

import cv2
import numpy as np

from rangescale import EdgeResult


def detect(image: np.ndarray, range_m: np.ndarray, *, fx: float, low: float = 40.0,
           high: float = 120.0, blur: float = 1.5) -> EdgeResult:
    """Canny on the 8-bit, Gaussian-blurred image; thresholds in 8-bit gradient units."""
    if not 0 <= low <= high:
        raise ValueError(f"need 0 <= low <= high, got low={low!r}, high={high!r}")
    u8 = (np.clip(image, 0, 1) ** (1 / 2.2) * 255).astype(np.uint8)
    smooth = cv2.GaussianBlur(u8, (0, 0), blur) if blur > 0 else u8
    edges = cv2.Canny(smooth, low, high, L2gradient=True) > 0
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3) / 255.0
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3) / 255.0
    return EdgeResult(edges=edges, magnitude=np.hypot(gx, gy), gx=gx, gy=gy, sigma=blur,
                      low_threshold=low / 255.0, high_threshold=high / 255.0)
