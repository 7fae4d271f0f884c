"""Classical single-scale edge operators, for comparison (thin wrappers where scikit-image
or OpenCV already have them)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage as ndi
from skimage import filters

from rangescale._validate import as_image, check_choice, check_sigma, positive, sigma_bound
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
    jumps of all crossings; the jump is normalised by ``sigma**2``). ``sigma`` must lie in
    ``[0.3, max(H, W)]``, as for :func:`rangescale.canny`.

    Examples
    --------
    >>> img = np.zeros((20, 20)); img[5:15, 5:15] = 1
    >>> e = marr_hildreth(img, 1.5)
    >>> bool(e[4:16, 4:16].any()), bool(e[:3].any())
    (True, False)
    """
    img = as_image(image)
    sigma = check_sigma(sigma, "sigma", img.shape)
    if threshold is not None:
        threshold = positive(threshold, "threshold", allow_zero=True)
    log = (sigma**2) * ndi.gaussian_laplace(img.astype(np.float64), sigma)
    return zero_crossings(log, threshold)


def difference_of_gaussians(image: ArrayLike, sigma: float = 1.0, *,
                            ratio: float = 1.6) -> NDArray[np.float32]:
    """``G_sigma * I - G_{ratio sigma} * I``, the DoG approximation of the LoG.

    ``sigma`` and ``ratio * sigma`` must lie in ``[0.3, max(H, W)]`` and ``ratio`` must
    exceed 1.

    Examples
    --------
    >>> bool(np.allclose(difference_of_gaussians(np.full((9, 9), 0.5)), 0))
    True
    """
    img = as_image(image)
    sigma = check_sigma(sigma, "sigma", img.shape)
    ratio = positive(ratio, "ratio")
    if not ratio > 1:
        raise ValueError(f"`ratio` must be greater than 1, got {ratio!r}")
    if ratio * sigma > sigma_bound(img.shape):
        raise ValueError(f"`ratio * sigma` = {ratio * sigma:g} exceeds the largest scale "
                         f"{sigma_bound(img.shape):g} for an image of shape {img.shape} "
                         f"(sigma={sigma!r}, ratio={ratio!r})")
    return filter_at(img, sigma, "smooth") - filter_at(img, ratio * sigma, "smooth")


GRADIENT_OPERATORS = ("sobel", "prewitt", "scharr", "roberts")
BASELINES = (*GRADIENT_OPERATORS, "log", "dog")


def baseline_response(image: ArrayLike, operator: str = "sobel") -> NDArray[np.float64]:
    """A classical operator's edge strength, already thin: for gradient operators their
    magnitude after non-maximum suppression; for ``"log"`` (sigma 2) and ``"dog"`` (sigma
    1, ratio 1.6) the jump across each zero crossing. Zero off the edges."""
    check_choice(operator, BASELINES, "operator")
    img = as_image(image)
    if operator in ("log", "dog"):
        if operator == "log":
            band = 4.0 * ndi.gaussian_laplace(img.astype(np.float64), 2.0)
        else:
            band = difference_of_gaussians(img, 1.0).astype(np.float64)
        return _crossing_strength(band)
    mag = gradient_magnitude(img, operator).astype(np.float32)
    thin = nonmax_suppression(filter_at(img, 1.0, "dx"), filter_at(img, 1.0, "dy"), mag)
    return np.where(thin, mag, 0.0).astype(np.float64)


def baseline_edges(image: ArrayLike, operator: str = "sobel", *,
                   quantile: float = 0.9) -> NDArray[np.bool_]:
    """Binary edges from a classical operator: gradient operators thinned by non-maximum
    suppression and thresholded at ``quantile`` of their magnitude over the image; ``"log"``
    and ``"dog"`` keep the zero crossings whose jump exceeds the 0.75 quantile of all
    crossings' jumps."""
    try:
        quantile = positive(quantile, "quantile", allow_zero=True, maximum=1.0)
    except ValueError:
        raise ValueError(f"`quantile` must be between 0 and 1, got {quantile!r}") from None
    check_choice(operator, BASELINES, "operator")
    response = baseline_response(image, operator)
    if operator in ("log", "dog"):
        on = response > 0
        return on & (response > np.quantile(response[on], 0.75)) if on.any() else on
    mag = gradient_magnitude(image, operator)
    return (response > 0) & (response > np.quantile(mag, quantile))


def _crossing_strength(r: NDArray[np.float64]) -> NDArray[np.float64]:
    down = np.zeros(r.shape)
    down[:-1] = np.where(r[:-1] * r[1:] < 0, np.abs(r[:-1] - r[1:]), 0.0)
    right = np.zeros(r.shape)
    right[:, :-1] = np.where(r[:, :-1] * r[:, 1:] < 0, np.abs(r[:, :-1] - r[:, 1:]), 0.0)
    return np.maximum(down, right)


def zero_crossings(response: ArrayLike, threshold: float | None = None) -> NDArray[np.bool_]:
    """Pixels where a band-pass ``response`` changes sign to the right or downwards, with a
    jump above ``threshold`` (default: the 0.75 quantile of all crossings' jumps)."""
    r = np.asarray(response)
    if r.dtype.kind not in "buif" or r.ndim != 2:
        raise ValueError(f"`response` must be a real 2-D array, got dtype {r.dtype} and "
                         f"shape {r.shape}")
    if threshold is not None:
        threshold = positive(threshold, "threshold", allow_zero=True)
    strength = _crossing_strength(r.astype(np.float64))
    crossing = strength > 0
    if not crossing.any():
        return crossing
    if threshold is None:
        threshold = float(np.quantile(strength[crossing], 0.75))
    return crossing & (strength > threshold)
