"""Classical single-scale edge operators, for comparison (thin wrappers where scikit-image
or OpenCV already have them)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage as ndi
from skimage import filters

from rangescale._validate import as_image, check_choice
from rangescale.edges import nonmax_suppression
from rangescale.scale import filter_at


def gradient_magnitude(image: ArrayLike, operator: str = "sobel") -> NDArray[np.float64]:
    """Gradient magnitude by a classical mask: ``sobel``, ``prewitt``, ``scharr`` or
    ``roberts`` (``skimage.filters``; each returns ``sqrt(gx**2 + gy**2)`` up to the
    operator's own scaling)."""
    ops = {"sobel": filters.sobel, "prewitt": filters.prewitt, "scharr": filters.scharr,
           "roberts": filters.roberts}
    check_choice(operator, ops, "operator")
    return ops[operator](as_image(image).astype(np.float64))


def marr_hildreth(image: ArrayLike, sigma: float = 2.0, *,
                  threshold: float | None = None) -> NDArray[np.bool_]:
    """Marr-Hildreth edges: zero crossings of the Laplacian of Gaussian.

    A pixel is an edge when the LoG changes sign to its right or lower neighbour and the
    jump across the crossing exceeds ``threshold`` (default: 0.75 quantile of the absolute
    jumps of all crossings; the jump is normalised by ``sigma**2``).
    """
    if not (np.isfinite(sigma) and sigma > 0):
        raise ValueError(f"`sigma` must be positive, got {sigma!r}")
    log = (sigma**2) * ndi.gaussian_laplace(as_image(image).astype(np.float64), sigma)
    return zero_crossings(log, threshold)


def difference_of_gaussians(image: ArrayLike, sigma: float = 1.0, *,
                            ratio: float = 1.6) -> NDArray[np.float32]:
    """``G_sigma * I - G_{ratio sigma} * I``, the DoG approximation of the LoG."""
    if not (np.isfinite(sigma) and sigma > 0) or not ratio > 1:
        raise ValueError(f"need sigma > 0 and ratio > 1, got sigma={sigma!r}, ratio={ratio!r}")
    img = as_image(image)
    return filter_at(img, sigma, "smooth") - filter_at(img, ratio * sigma, "smooth")


def baseline_edges(image: ArrayLike, operator: str = "sobel", *,
                   quantile: float = 0.9) -> NDArray[np.bool_]:
    """Binary edges from a classical operator: gradient operators are thinned by
    non-maximum suppression and thresholded at ``quantile`` of their magnitude; ``"log"``
    is :func:`marr_hildreth` at sigma 2; ``"dog"`` takes zero crossings of the DoG."""
    known = ("sobel", "prewitt", "scharr", "roberts", "log", "dog")
    check_choice(operator, known, "operator")
    if not 0.0 <= quantile <= 1.0:
        raise ValueError(f"`quantile` must be between 0 and 1, got {quantile!r}")
    img = as_image(image)
    if operator == "log":
        return marr_hildreth(img)
    if operator == "dog":
        return zero_crossings(difference_of_gaussians(img, 1.0))
    mag = gradient_magnitude(img, operator).astype(np.float32)
    gx = filter_at(img, 1.0, "dx")
    gy = filter_at(img, 1.0, "dy")
    thin = nonmax_suppression(gx, gy, mag)
    return thin & (mag > np.quantile(mag, quantile))


def zero_crossings(response: ArrayLike, threshold: float | None = None) -> NDArray[np.bool_]:
    """Pixels where a band-pass ``response`` changes sign to the right or downwards, with a
    jump above ``threshold`` (default: the 0.75 quantile of all crossings' jumps)."""
    r = np.asarray(response, dtype=np.float64)
    down = np.zeros(r.shape)
    down[:-1] = np.where(r[:-1] * r[1:] < 0, np.abs(r[:-1] - r[1:]), 0.0)
    right = np.zeros(r.shape)
    right[:, :-1] = np.where(r[:, :-1] * r[:, 1:] < 0, np.abs(r[:, :-1] - r[:, 1:]), 0.0)
    strength = np.maximum(down, right)
    crossing = strength > 0
    if not crossing.any():
        return crossing
    if threshold is None:
        threshold = float(np.quantile(strength[crossing], 0.75))
    return crossing & (strength > threshold)
