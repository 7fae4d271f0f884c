"""Canny edges at a constant or per-pixel (range-guided) scale (paper section 5)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rangescale._validate import as_image, as_mask, as_sigma, border_code, dtype_max
from rangescale.scale import ScaleBank, bank_responses

#: Default adaptive rule (MATLAB's ``edge(I, 'canny')``): the high threshold is this
#: quantile of the normalised gradient magnitude, the low one ``LOW_RATIO`` times it.
HIGH_QUANTILE = 0.7
LOW_RATIO = 0.4


@dataclass(frozen=True)
class EdgeResult:
    """Everything :func:`detect_edges` computed.

    Attributes
    ----------
    edges : (H, W) ndarray of bool
    magnitude : (H, W) ndarray of float32
        Normalised gradient magnitude ``sigma * |grad (G_sigma * I)|`` before suppression.
    gx, gy : (H, W) ndarrays of float32
        Normalised derivatives along columns and rows; ``orientation`` is their angle.
    sigma : float or (H, W) ndarray of float32
        The scale used (clamped to the bank for a per-pixel scale).
    low_threshold, high_threshold : float
        The hysteresis thresholds applied, in units of ``magnitude``.
    """

    edges: NDArray[np.bool_]
    magnitude: NDArray[np.float32]
    gx: NDArray[np.float32]
    gy: NDArray[np.float32]
    sigma: float | NDArray[np.float32]
    low_threshold: float
    high_threshold: float

    @property
    def orientation(self) -> NDArray[np.float32]:
        """Gradient direction ``atan2(gy, gx)`` in radians, in (-pi, pi]."""
        return np.arctan2(self.gy, self.gx).astype(np.float32)


def nonmax_suppression(gx: NDArray[np.float32], gy: NDArray[np.float32],
                       magnitude: NDArray[np.float32],
                       mask: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
    """Pixels whose magnitude is a maximum along the gradient direction.

    The magnitude one pixel step forwards and backwards along the unit gradient is
    bilinearly interpolated (``cv2.remap``) and the pixel kept when it is ``>=`` the
    forward and ``>`` the backward value (the asymmetry keeps one pixel of a plateau
    pair). The one-pixel image border is never an edge, as in scikit-image.
    """
    h, w = magnitude.shape
    norm = cv2.magnitude(gx, gy)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(norm > 0, 1.0 / norm, 0.0).astype(np.float32)
    ux, uy = gx * inv, gy * inv
    cols = np.arange(w, dtype=np.float32)[None, :]
    rows = np.arange(h, dtype=np.float32)[:, None]
    fwd = cv2.remap(magnitude, cols + ux, rows + uy, cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    bwd = cv2.remap(magnitude, cols - ux, rows - uy, cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    keep = (magnitude > 0) & (magnitude >= fwd) & (magnitude > bwd)
    keep[0, :] = keep[-1, :] = keep[:, 0] = keep[:, -1] = False
    if mask is not None:
        keep &= mask
    return keep


def hysteresis(values: NDArray[np.float32], low: float, high: float) -> NDArray[np.bool_]:
    """Pixels above ``low`` that are 8-connected to a pixel above ``high``.

    The same result as ``skimage.filters.apply_hysteresis_threshold`` (a test checks it),
    with OpenCV's connected components, which take 2 ms where scipy's labelling and
    per-label sums take 14 ms on a 750x500 map.
    """
    weak = (values > low).view(np.uint8)
    n, labels = cv2.connectedComponents(weak, connectivity=8, ltype=cv2.CV_32S)
    if n <= 1:
        return weak.view(bool)
    good = np.zeros(n, bool)
    good[labels[values > high]] = True
    good[0] = False
    return good[labels]


def _check_thresholds(low, high, use_quantiles: bool, high_quantile: float,
                      low_ratio: float) -> None:
    for name, value in (("low_threshold", low), ("high_threshold", high)):
        if value is None:
            continue
        if not np.isfinite(value):
            raise ValueError(f"`{name}` must be finite, got {value!r}")
        if use_quantiles and not 0.0 <= value <= 1.0:
            raise ValueError(f"Quantile thresholds must be between 0 and 1, got "
                             f"{name}={value!r}")
        if not use_quantiles and value < 0:
            raise ValueError(f"`{name}` must be non-negative, got {value!r}")
    if low is not None and high is not None and low > high:
        raise ValueError(f"low_threshold must not exceed high_threshold, got {low} > {high}")
    if not 0.0 <= high_quantile <= 1.0:
        raise ValueError(f"`high_quantile` must be between 0 and 1, got {high_quantile!r}")
    if not 0.0 < low_ratio <= 1.0:
        raise ValueError(f"`low_ratio` must be in (0, 1], got {low_ratio!r}")


def detect_edges(image: ArrayLike, sigma: float | ArrayLike = 1.0,
                 low_threshold: float | None = None, high_threshold: float | None = None,
                 mask: ArrayLike | None = None, use_quantiles: bool = False, *,
                 bank: ScaleBank | None = None, mode: str = "nearest",
                 high_quantile: float = HIGH_QUANTILE, low_ratio: float = LOW_RATIO,
                 ) -> EdgeResult:
    """Canny edge detection with a constant or per-pixel scale; the full result.

    Parameters
    ----------
    image : (H, W) array_like
        Grey image. Integer images are scaled to [0, 1]; absolute thresholds are given in
        the input's own units (divided by the dtype's maximum, as scikit-image does).
    sigma : float or (H, W) array_like
        Scale of the Gaussian in pixels; a per-pixel map (for example ``K / range``, see
        :func:`rangescale.scale_from_range`, or :func:`rangescale.lindeberg_scale`) is
        clamped to ``bank`` and interpolated from it.
    low_threshold, high_threshold : float, optional
        Hysteresis thresholds on the normalised magnitude, or quantiles of it when
        ``use_quantiles``. When neither is given the adaptive rule applies:
        ``high = quantile(magnitude, high_quantile)``, ``low = low_ratio * high``. When
        only ``high_threshold`` is given, ``low = low_ratio * high``; when only
        ``low_threshold``, ``high`` comes from the quantile rule.
    mask : (H, W) array_like of bool, optional
        Edges are reported only inside the mask; quantiles are taken over it.
    use_quantiles : bool
        Interpret the thresholds as quantiles of the magnitude in [0, 1].
    bank : ScaleBank, optional
        Discrete scales for a per-pixel ``sigma``; ``ScaleBank()`` (1, 2, 4) by default.
    mode : {"nearest", "reflect", "mirror", "constant"}
        Border handling of the filters.
    high_quantile, low_ratio : float
        Parameters of the adaptive threshold rule.

    Returns
    -------
    EdgeResult

    Notes
    -----
    1. Gaussian-derivative responses at ``sigma`` (interpolated from the bank in
       ``log_ratio(sigma)`` for a per-pixel scale).
    2. Normalisation: ``m = sigma(x, y) * |grad|``, so a step of height ``h`` gives
       ``h / sqrt(2 pi)`` at every scale.
    3. Non-maximum suppression along the gradient with bilinear interpolation.
    4. Hysteresis: ``skimage.filters.apply_hysteresis_threshold``.

    References
    ----------
    .. [1] C. F. Olson, "Adaptive-Scale Filtering and Feature Detection Using Range Data",
           IEEE TPAMI 22(9), 2000. :DOI:`10.1109/34.877521`
    .. [2] J. Canny, "A Computational Approach to Edge Detection", IEEE TPAMI 8(6), 1986.
           :DOI:`10.1109/TPAMI.1986.4767851`
    """
    img = as_image(image)
    sig = as_sigma(sigma, img.shape)
    m = as_mask(mask, img.shape)
    _check_thresholds(low_threshold, high_threshold, use_quantiles, high_quantile, low_ratio)
    if not use_quantiles:
        scale = dtype_max(image)
        low_threshold = None if low_threshold is None else low_threshold / scale
        high_threshold = None if high_threshold is None else high_threshold / scale

    (gx, gy), used = bank_responses(img, sig, ("dx", "dy"), bank or ScaleBank(),
                                    border_code(mode), normalized=True)
    magnitude = cv2.magnitude(gx, gy)
    region = magnitude if m is None else magnitude[m]

    def quantile(q: float) -> float:
        return float(np.quantile(region, q)) if region.size else 0.0

    if use_quantiles:
        low = quantile(low_threshold if low_threshold is not None else 0.1)
        high = quantile(high_threshold if high_threshold is not None else 0.2)
    else:
        high = high_threshold if high_threshold is not None else quantile(high_quantile)
        low = low_threshold if low_threshold is not None else low_ratio * high
        if low > high:  # only possible when low was given and high came from the rule
            raise ValueError(f"low_threshold must not exceed high_threshold, got {low} > "
                             f"{high} (the adaptive high threshold)")
    candidates = nonmax_suppression(gx, gy, magnitude, m)
    suppressed = np.where(candidates, magnitude, 0.0).astype(np.float32)
    edges = hysteresis(suppressed, low, high)
    return EdgeResult(edges, magnitude, gx, gy, used, float(low), float(high))


def canny(image: ArrayLike, sigma: float | ArrayLike = 1.0,
          low_threshold: float | None = None, high_threshold: float | None = None,
          mask: ArrayLike | None = None, use_quantiles: bool = False, *,
          bank: ScaleBank | None = None, mode: str = "nearest",
          high_quantile: float = HIGH_QUANTILE, low_ratio: float = LOW_RATIO,
          ) -> NDArray[np.bool_]:
    """Canny edges at a constant or per-pixel scale; the edge map of :func:`detect_edges`.

    Parameters and threshold semantics are those of :func:`detect_edges`, which follow
    ``skimage.feature.canny`` except for the defaults: with no thresholds the adaptive
    quantile rule applies (high = 0.7 quantile of the normalised magnitude, low = 0.4 x
    high), and quantiles are taken over the mask rather than the whole image.

    Returns
    -------
    edges : (H, W) ndarray of bool

    Examples
    --------
    >>> img = np.zeros((20, 20)); img[:, 10:] = 1
    >>> cols = np.flatnonzero(canny(img, 1.0).any(axis=0))
    >>> cols.tolist()
    [9]
    """
    return detect_edges(image, sigma, low_threshold, high_threshold, mask, use_quantiles,
                        bank=bank, mode=mode, high_quantile=high_quantile,
                        low_ratio=low_ratio).edges
