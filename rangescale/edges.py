"""Canny edges at a constant or per-pixel (range-guided) scale (paper section 5)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rangescale import _kernels as _compiled
from rangescale._validate import (
    as_image,
    as_mask,
    as_sigma,
    at_unit,
    border_code,
    check_bool,
    dtype_max,
    positive,
)
from rangescale.scale import ScaleBank, ScaleMap, as_bank, bank_responses, hypot, workspace

#: Maps of at least this many values take their quantile by a sampled bracket
#: (:func:`rangescale._kernels.order_stats_bracket`); smaller ones by the radix select.
_BRACKET_MIN = 1 << 16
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

    Parameters
    ----------
    gx, gy : (H, W) ndarrays of float32
        Derivatives along columns and rows; only their direction is used.
    magnitude : (H, W) ndarray of float32
        The values compared (for Canny ``hypot(gx, gy)``; any strength map will do).
    mask : (H, W) ndarray of bool, optional
        Pixels outside it are never kept.

    Returns
    -------
    keep : (H, W) ndarray of bool

    Notes
    -----
    The magnitude one pixel step forwards and backwards along the unit gradient
    ``(gx, gy) * (1 / hypot(gx, gy))`` (the reciprocal, then two products: that rounding
    is part of the result) is bilinearly interpolated, exactly as
    ``cv2.remap(magnitude, ..., INTER_LINEAR, borderMode=BORDER_REPLICATE)`` would (exact
    fractional weights, OpenCV's FMA order), and the pixel kept when it is ``>=`` the
    forward and ``>`` the backward value (the asymmetry keeps one pixel of a plateau
    pair). The one-pixel image border is never an edge, as in scikit-image. One compiled
    pass (:func:`rangescale._kernels.suppress`) does it, reading only the four neighbours
    of the two points instead of remapping the whole map twice.

    Examples
    --------
    >>> m = np.zeros((5, 7), np.float32); m[:, 2:5] = [1, 2, 1]
    >>> keep = nonmax_suppression(np.ones_like(m), np.zeros_like(m), m)
    >>> np.flatnonzero(keep.any(axis=0)).tolist()
    [3]
    """
    gx, gy, magnitude = (np.ascontiguousarray(a, dtype=np.float32)
                         for a in (gx, gy, magnitude))
    if not gx.shape == gy.shape == magnitude.shape or magnitude.ndim != 2:
        raise ValueError(f"`gx`, `gy` and `magnitude` must be 2-D of one shape, got "
                         f"{gx.shape}, {gy.shape}, {magnitude.shape}")
    return _suppress(gx, gy, magnitude, mask)


def _state(gx: NDArray[np.float32], gy: NDArray[np.float32],
           magnitude: NDArray[np.float32], mask: NDArray[np.bool_] | None,
           low: float | None, high: float | None, *, is_hypot: bool,
           out: NDArray[np.uint8]) -> tuple[NDArray[np.uint8], NDArray[np.int64], int]:
    """Suppression and thresholds in one pass: ``out`` gets 0 (not kept), 1 (kept, above
    ``low``) or 2 (kept, above ``high`` too); also the flat indices of the 1s (a
    workspace array) and their number. Thresholds compare in float32, as numpy compares
    a float32 map with a Python float."""
    norm = magnitude if is_hypot else hypot(gx, gy)
    with np.errstate(over="ignore"):  # a threshold past float32 is +inf: nothing above
        lo32 = np.float32(0.0 if low is None else low)
        hi32 = np.float32(np.inf if high is None else high)
    use_mask = mask is not None
    m = np.ascontiguousarray(mask) if use_mask else np.ones((1, 1), bool)
    weak = workspace("suppress_weak", (magnitude.size,), np.int64)
    n_weak = _compiled.suppress(gx, gy, norm, magnitude, m, use_mask, lo32, hi32, out, weak)
    return out, weak, n_weak


def _suppress(gx: NDArray[np.float32], gy: NDArray[np.float32],
              magnitude: NDArray[np.float32], mask: NDArray[np.bool_] | None,
              low: float | None = None, high: float | None = None, *,
              is_hypot: bool = False,
              ) -> NDArray[np.bool_] | tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """:func:`nonmax_suppression` on checked float32 input. With ``low`` and ``high``
    (``low <= high``) it returns hysteresis' ``weak`` (kept and above ``low``) and
    ``strong`` (kept and above ``high``) maps instead, in the same pass. ``is_hypot``
    says that ``magnitude`` is ``hypot(gx, gy)``, which is then not recomputed."""
    if high is None:
        state, _, _ = _state(gx, gy, magnitude, mask, low, None, is_hypot=is_hypot,
                             out=np.empty(magnitude.shape, np.uint8))
        return state.view(bool)  # 0 or 1 only
    state, _, _ = _state(gx, gy, magnitude, mask, low, high, is_hypot=is_hypot,
                         out=workspace("suppress_state", magnitude.shape, np.uint8))
    return state != 0, state == 2


def _flood(state: NDArray[np.uint8], weak: NDArray[np.int64], n_weak: int,
           ) -> NDArray[np.bool_]:
    """Pixels of ``state == 2`` and those of ``state == 1`` 8-connected to one through 1s
    (fresh); ``weak[:n_weak]`` are the flat indices of the 1s. ``state`` must have a zero
    one-pixel border and is consumed."""
    stack = workspace("hysteresis_stack", (max(n_weak, 1),), np.int64)
    _compiled.link(state, weak, n_weak, stack)
    state -= np.uint8(2)  # 2, 3 (edges) -> 0, 1; 0, 1, 4 -> 254, 255, 2
    return state < 2


def _link(weak: NDArray[np.bool_], strong: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The 8-connected components of ``weak`` that hold a pixel of ``strong``."""
    h, w = weak.shape
    # A zero ring around the map, so that the growth needs no bounds tests.
    state = np.zeros((h + 2, w + 2), np.uint8)
    np.add(weak, weak & strong, out=state[1:-1, 1:-1], dtype=np.uint8)
    ones = np.flatnonzero(state == 1)
    return np.ascontiguousarray(_flood(state, ones, ones.size)[1:-1, 1:-1])


def hysteresis(values: NDArray[np.float32], low: float, high: float) -> NDArray[np.bool_]:
    """Pixels above ``low`` that are 8-connected to a pixel above ``high``.

    Canny's linking, as ``skimage.feature.canny`` does it: the 8-connected components of
    the pixels above ``low`` that hold one above ``high``, grown from the weak pixels
    (:func:`rangescale._kernels.link`). scikit-image's own
    ``skimage.filters.apply_hysteresis_threshold`` links 4-connected pixels, and agrees
    only where the two connectivities do; a test checks both, and the 8-connected rule
    against scipy's labelling.

    Examples
    --------
    >>> v = np.array([[0.9, 0.5, 0.0, 0.5]], np.float32)
    >>> hysteresis(v, 0.4, 0.8).tolist()
    [[True, True, False, False]]
    """
    values = np.asarray(values)
    weak = values > low
    return _link(weak, values > high)


def _quantile(values: NDArray, q: float, mask: NDArray[np.bool_] | None = None) -> float:
    """``float(np.quantile(values[mask], q))`` (method "linear"), bit for bit.

    For float32 the two order statistics around the rank come from a radix select
    (:func:`rangescale._kernels.order_stats`: no copy, no sort); other dtypes
    take them from one partition. They are interpolated as numpy's ``_lerp`` does (in the
    values' dtype, from the upper end when the fraction is at least 1/2). A test holds
    the equality.
    """
    values = np.ascontiguousarray(values)
    m = None if mask is None else np.ascontiguousarray(mask, dtype=bool).reshape(-1)
    n = values.size if m is None else int(np.count_nonzero(m))
    if n == 0:
        return 0.0
    virtual = (n - 1) * q  # numpy's virtual index for "linear"
    lo = min(int(np.floor(virtual)), n - 1)
    if values.dtype == np.float32:
        hist = workspace("quantile_hist", (65536,), np.int32)
        bits = values.reshape(-1).view(np.uint32)
        # A large unmasked map: one pass after a sample (falls back when it misses).
        found = False
        if m is None and n >= _BRACKET_MIN and lo + 1 < n:
            buf = workspace("quantile_bracket", (n // 8 + 1,), np.int64)
            found, k_lo, k_hi = _compiled.order_stats_bracket(bits, lo, hist, buf)
        if not found:
            k_lo, k_hi = _compiled.order_stats(bits, np.ones(1, bool) if m is None else m,
                                               m is not None, lo, hist)
        v_lo, v_hi = _compiled.key_to_float(k_lo), _compiled.key_to_float(k_hi)
    else:
        region = values.reshape(-1) if m is None else values.reshape(-1)[m]
        part = region.copy()
        part.partition(lo)
        v_lo = part[lo]
        v_hi = part[lo + 1:].min() if lo + 1 < n else v_lo
    t = virtual - lo
    diff = v_hi - v_lo
    return float(v_hi - diff * (1 - t) if t >= 0.5 else v_lo + diff * t)


def _threshold(value, name: str, use_quantiles: bool) -> float | None:
    if value is None:
        return None
    v = positive(value, name, allow_zero=True)
    if use_quantiles and v > 1.0:
        raise ValueError(f"Quantile thresholds must be between 0 and 1, got {name}={value!r}")
    return v


def _check_thresholds(low, high, use_quantiles, high_quantile, low_ratio,
                      ) -> tuple[float | None, float | None, bool, float, float]:
    """Validate the threshold arguments once; return them as plain numbers."""
    use_quantiles = check_bool(use_quantiles, "use_quantiles")
    low = _threshold(low, "low_threshold", use_quantiles)
    high = _threshold(high, "high_threshold", use_quantiles)
    if low is not None and high is not None and low > high:
        raise ValueError(f"low_threshold must not exceed high_threshold, got {low} > {high}")
    try:
        high_quantile = positive(high_quantile, "high_quantile", allow_zero=True,
                                 maximum=1.0)
    except ValueError:
        raise ValueError(f"`high_quantile` must be between 0 and 1, got "
                         f"{high_quantile!r}") from None
    try:
        low_ratio = positive(low_ratio, "low_ratio", maximum=1.0)
    except ValueError:
        raise ValueError(f"`low_ratio` must be in (0, 1], got {low_ratio!r}") from None
    return low, high, use_quantiles, high_quantile, low_ratio


def detect_edges(image: ArrayLike, sigma: float | ArrayLike | ScaleMap = 1.0,
                 low_threshold: float | None = None, high_threshold: float | None = None,
                 mask: ArrayLike | None = None, use_quantiles: bool = False, *,
                 bank: ScaleBank | None = None, mode: str = "nearest",
                 high_quantile: float = HIGH_QUANTILE, low_ratio: float = LOW_RATIO,
                 ) -> EdgeResult:
    """Canny edge detection with a constant or per-pixel scale; the full result.

    Parameters
    ----------
    image : (H, W) array_like
        Grey image, real and finite. Integer images are scaled to [0, 1]; absolute
        thresholds are given in the input's own units (divided by the dtype's maximum, as
        scikit-image does).
    sigma : float, (H, W) array_like or ScaleMap
        Scale of the Gaussian in pixels. A float must lie in ``[0.3, max(H, W)]``
        (``rangescale._validate.SIGMA_MIN`` and ``sigma_bound``: below 0.3 px a sampled
        Gaussian is a delta, and a kernel much wider than the image only smears its
        border). A per-pixel map (the :class:`~rangescale.ScaleMap` of
        :func:`~rangescale.scale_from_range`, its ``sigma``, or
        :func:`~rangescale.lindeberg_scale`) must be finite and positive; it is clamped to
        ``bank`` and interpolated from it.
    low_threshold, high_threshold : float, optional
        Hysteresis thresholds on the normalised magnitude, or quantiles of it when
        ``use_quantiles``. With ``use_quantiles=False`` (the default) and neither given,
        the adaptive rule applies: ``high = quantile(magnitude, high_quantile)``,
        ``low = low_ratio * high``; when only ``high_threshold`` is given,
        ``low = low_ratio * high``; when only ``low_threshold``, ``high`` comes from the
        quantile rule. With ``use_quantiles=True`` missing ones default to the 0.1 (low)
        and 0.2 (high) quantiles, as in ``skimage.feature.canny``.
    mask : (H, W) array_like of bool, optional
        Edges are reported only inside the mask; quantiles are taken over it.
    use_quantiles : bool, default False
        Interpret the thresholds as quantiles of the magnitude in [0, 1].
    bank : ScaleBank, optional
        Discrete scales for a per-pixel ``sigma``; ``ScaleBank()`` (1, 2, 4) by default.
    mode : {"nearest", "reflect", "mirror", "constant"}
        Border handling of the filters.
    high_quantile : float in [0, 1], default 0.7
    low_ratio : float in (0, 1], default 0.4
        Parameters of the adaptive threshold rule.

    Returns
    -------
    EdgeResult

    Raises
    ------
    TypeError
        For a non-real image, sigma or threshold (``"0.5"`` is not a threshold), a
        non-bool ``use_quantiles`` or a ``bank`` that is not a :class:`ScaleBank`.
    ValueError
        For wrong shapes, non-finite values, scales or thresholds out of bounds, or
        ``low_threshold > high_threshold``.

    See Also
    --------
    canny : the edge map alone.
    rangescale.scale_from_range : the per-pixel scale ``K / R``.
    skimage.feature.canny : the single-scale original this follows.

    Notes
    -----
    1. Gaussian-derivative responses at ``sigma`` (interpolated from the bank in
       ``log_ratio(sigma)`` for a per-pixel scale, see
       :func:`rangescale.scale.bank_responses`).
    2. Normalisation: ``m = sigma(x, y) * |grad|``, so a step of height ``h`` gives
       ``h / sqrt(2 pi)`` at every scale.
    3. Non-maximum suppression along the gradient with bilinear interpolation
       (:func:`nonmax_suppression`).
    4. Hysteresis: the 8-connected groups of kept pixels above ``low`` that hold one
       above ``high`` (:func:`hysteresis`), grown from the weak pixels.

    Quantiles are exact (``np.quantile``'s "linear" method, by a radix select). Steps 3
    and 4 and the interpolation of step 1 are compiled loops
    (:mod:`rangescale._kernels`, numba, cached in ``__pycache__``: the first call in a
    fresh environment compiles them in a few seconds).

    References
    ----------
    .. [1] C. F. Olson, "Adaptive-Scale Filtering and Feature Detection Using Range Data",
           IEEE TPAMI 22(9), 2000. :DOI:`10.1109/34.877521`
    .. [2] J. Canny, "A Computational Approach to Edge Detection", IEEE TPAMI 8(6), 1986.
           :DOI:`10.1109/TPAMI.1986.4767851`

    Examples
    --------
    >>> img = np.zeros((20, 20)); img[:, 10:] = 1
    >>> res = detect_edges(img, np.full(img.shape, 2.0))
    >>> np.flatnonzero(res.edges.any(axis=0)).tolist(), round(float(res.magnitude.max()), 3)
    ([9], 0.399)
    """
    img = as_image(image)
    sig = as_sigma(sigma, img.shape)
    m = as_mask(mask, img.shape)
    bank = as_bank(bank)
    border = border_code(mode)
    low_threshold, high_threshold, use_quantiles, high_quantile, low_ratio = \
        _check_thresholds(low_threshold, high_threshold, use_quantiles, high_quantile,
                          low_ratio)
    # Filtered at a power-of-two scale near 1 (exact), so that neither float32's range
    # nor the kernels' floors depend on the image's magnitude; results are scaled back.
    unit, img = at_unit(img)
    if not use_quantiles:
        scale = dtype_max(image) / unit
        low_threshold = None if low_threshold is None else low_threshold / scale
        high_threshold = None if high_threshold is None else high_threshold / scale

    return _detect(img, sig, m, bank, border, low_threshold, high_threshold, use_quantiles,
                   high_quantile, low_ratio, unit=unit)


def _detect(img: NDArray[np.float32], sig: float | NDArray[np.float32],
            m: NDArray[np.bool_] | None, bank: ScaleBank, border: int,
            low_threshold: float | None, high_threshold: float | None, use_quantiles: bool,
            high_quantile: float, low_ratio: float, *,
            levels: tuple[NDArray[np.float32], NDArray[np.int64]] | None = None,
            unit: float = 1.0) -> EdgeResult:
    """:func:`detect_edges` on checked arguments (absolute thresholds already in the
    image's [0, 1] units); ``levels``: the bank's ``dx``, ``dy`` level responses on
    every row, when the caller has them (see :func:`rangescale.scale.bank_responses`);
    ``unit``: the power of two ``img`` was scaled by, undone on the results."""
    (gx, gy, magnitude), used = bank_responses(img, sig, ("dx", "dy"), bank, border,
                                               normalized=True, spare=1, levels=levels)
    hypot(gx, gy, out=magnitude)

    if use_quantiles:
        low = _quantile(magnitude, low_threshold if low_threshold is not None else 0.1, m)
        high = _quantile(magnitude, high_threshold if high_threshold is not None else 0.2, m)
    else:
        high = (high_threshold if high_threshold is not None
                else _quantile(magnitude, high_quantile, m))
        low = low_threshold if low_threshold is not None else low_ratio * high
        if low > high:  # only possible when low was given and high came from the rule
            raise ValueError(f"low_threshold must not exceed high_threshold, got {low} > "
                             f"{high} (the adaptive high threshold)")
    # Hysteresis on the suppressed magnitude, without building it: a kept pixel is weak
    # above ``low`` and strong above ``high`` (``low <= high`` here).
    state, weak, n_weak = _state(gx, gy, magnitude, m, low, high, is_hypot=True,
                                 out=workspace("edges_state", magnitude.shape, np.uint8))
    edges = _flood(state, weak, n_weak)
    if unit != 1.0:
        back = np.float32(1.0 / unit)
        for plane in (magnitude, gx, gy):
            plane *= back
        low, high = low / unit, high / unit
    return EdgeResult(edges, magnitude, gx, gy, used, float(low), float(high))


def canny(image: ArrayLike, sigma: float | ArrayLike | ScaleMap = 1.0,
          low_threshold: float | None = None, high_threshold: float | None = None,
          mask: ArrayLike | None = None, use_quantiles: bool = False, *,
          bank: ScaleBank | None = None, mode: str = "nearest",
          high_quantile: float = HIGH_QUANTILE, low_ratio: float = LOW_RATIO,
          ) -> NDArray[np.bool_]:
    """Canny edges at a constant or per-pixel scale; the edge map of :func:`detect_edges`.

    Parameters and threshold semantics are those of :func:`detect_edges`, which follow
    ``skimage.feature.canny`` except for the defaults: with ``use_quantiles=False`` (the
    default) and no thresholds, the adaptive quantile rule applies (high = 0.7 quantile of
    the normalised magnitude, low = 0.4 x high); quantiles are taken over the mask rather
    than the whole image; and ``sigma`` may be a per-pixel map or a
    :class:`~rangescale.ScaleMap`. A constant ``sigma`` must lie in ``[0.3, max(H, W)]``.

    Returns
    -------
    edges : (H, W) ndarray of bool

    See Also
    --------
    detect_edges : the same with magnitudes, gradients and thresholds.
    skimage.feature.canny

    Examples
    --------
    >>> img = np.zeros((20, 20)); img[:, 10:] = 1
    >>> cols = np.flatnonzero(canny(img, 1.0).any(axis=0))
    >>> cols.tolist()
    [9]
    >>> from rangescale import scale_from_range
    >>> sm = scale_from_range(np.full(img.shape, 8.0), 16.0)  # sigma = 16 / 8 = 2
    >>> bool((canny(img, sm) == canny(img, 2.0)).all())
    True
    """
    return detect_edges(image, sigma, low_threshold, high_threshold, mask, use_quantiles,
                        bank=bank, mode=mode, high_quantile=high_quantile,
                        low_ratio=low_ratio).edges
