"""Scale maps and the interpolated Gaussian filter bank (paper section 4).

Filtering with a scale that varies per pixel is approximated by filtering at a few discrete
scales ``sigma_n = sigma0 * ratio**n`` and interpolating each pixel's response with a
parabola in ``z = log_ratio(sigma / sigma_k)`` through the nearest bank scale ``k`` and its
two neighbours::

    F(z) = a z**2 + b z + c,   a = (F[k-1] - 2 F[k] + F[k+1]) / 2,
                               b = (F[k+1] - F[k-1]) / 2,   c = F[k]

which is the weighted sum ``F = z(z-1)/2 F[k-1] + (1-z**2) F[k] + z(z+1)/2 F[k+1]``.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rangescale import _filters
from rangescale import _kernels as _compiled
from rangescale._validate import (
    SIGMA_MAX,
    as_image,
    as_sigma,
    border_code,
    check_bool,
    check_sigma,
    positive,
)

#: Gaussian kernels are cut at this many standard deviations (scipy's default).
TRUNCATE = 4.0
#: Most levels a bank may have (each level is a full set of filtered images).
MAX_LEVELS = 32


@dataclass(frozen=True)
class ScaleBank:
    """Discrete Gaussian scales ``sigma0 * ratio**n`` for ``n = 0 .. levels-1``.

    Parameters
    ----------
    sigma0 : float
        The smallest scale, in pixels, at least ``SIGMA_MIN`` (0.3 px: a sampled Gaussian
        narrower than that is a delta, see :data:`rangescale._validate.SIGMA_MIN`).
    levels : int
        Number of scales, from 3 (the parabola needs three) to ``MAX_LEVELS`` (32).
    ratio : float
        Ratio between neighbouring scales, greater than 1. The paper uses 2. The largest
        scale ``sigma0 * ratio**(levels - 1)`` must not exceed ``SIGMA_MAX`` (1024 px).

    Raises
    ------
    TypeError
        If an argument is not a real number (``levels`` not an integer).
    ValueError
        If an argument is out of the bounds above.

    See Also
    --------
    scale_from_range : a per-pixel scale map clamped to a bank.
    bank_responses : the interpolated filtering.

    Examples
    --------
    >>> ScaleBank().sigmas
    (1.0, 2.0, 4.0)
    >>> ScaleBank(0.5, 4).sigma_max
    4.0
    """

    sigma0: float = 1.0
    levels: int = 3
    ratio: float = 2.0

    def __post_init__(self) -> None:
        sigma0 = check_sigma(self.sigma0, "sigma0")
        levels = positive(self.levels, "levels", integer=True)
        if not 3 <= levels <= MAX_LEVELS:
            raise ValueError(f"`levels` must be an integer from 3 to {MAX_LEVELS}, got "
                             f"{self.levels!r}")
        ratio = positive(self.ratio, "ratio")
        if not ratio > 1:
            raise ValueError(f"`ratio` must be greater than 1, got {self.ratio!r}")
        top = sigma0 * ratio ** (levels - 1)
        if top > SIGMA_MAX:
            raise ValueError(f"the bank's largest scale sigma0 * ratio**(levels - 1) = {top:g} "
                             f"exceeds {SIGMA_MAX:g} px (sigma0={self.sigma0!r}, "
                             f"levels={self.levels!r}, ratio={self.ratio!r})")
        # Plain Python numbers, so that equal banks compare and hash equal.
        object.__setattr__(self, "sigma0", sigma0)
        object.__setattr__(self, "levels", levels)
        object.__setattr__(self, "ratio", ratio)

    @property
    def sigmas(self) -> tuple[float, ...]:
        """The bank's scales, smallest first."""
        return tuple(float(self.sigma0 * self.ratio**n) for n in range(self.levels))

    @property
    def sigma_min(self) -> float:
        """The smallest scale, ``sigma0``."""
        return self.sigmas[0]

    @property
    def sigma_max(self) -> float:
        """The largest scale, ``sigma0 * ratio**(levels - 1)``."""
        return self.sigmas[-1]

    def clamp(self, sigma: ArrayLike) -> tuple[NDArray[np.float32], int, int]:
        """Clamp ``sigma`` to ``[sigma_min, sigma_max]``.

        Returns
        -------
        clamped : ndarray of float32
        n_below, n_above : int
            How many values were raised to ``sigma_min`` and lowered to ``sigma_max``.

        Examples
        --------
        >>> s, below, above = ScaleBank().clamp([0.5, 2.0, 9.0])
        >>> s.tolist(), below, above
        ([1.0, 2.0, 4.0], 1, 1)
        """
        with np.errstate(over="ignore"):  # values past float32 are clamped anyway
            s = np.asarray(sigma, dtype=np.float32)
        lo, hi = np.float32(self.sigma_min), np.float32(self.sigma_max)
        n_below = int(np.count_nonzero(s < lo))
        n_above = int(np.count_nonzero(s > hi))
        return np.clip(s, lo, hi), n_below, n_above

    def _log_index(self, clamped: NDArray[np.float32],
                   ) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """``log_ratio(clamped / sigma0)`` (a workspace array), snapped to the integer
        within 1e-5 so that the weights are exactly one-hot at the bank's scales, and the
        ``(levels, H)`` rows where each level has a non-zero weight somewhere.

        The logarithm is the compiled :func:`rangescale._kernels.log_ratio_of` (the same
        bits on every CPU, unlike numpy's); the snapping and the rows are one more compiled
        pass (:func:`rangescale._kernels.snap_log_index`).
        """
        zf = workspace("log_index", clamped.shape)
        _compiled.log_ratio_of(clamped, np.float32(self.sigma0),
                               np.float32(math.log(self.ratio)), zf)
        need = np.empty((self.levels, clamped.shape[0]), bool)
        _compiled.snap_log_index(zf, self.levels, need)
        return zf, need

    def level_weights(self, sigma: ArrayLike) -> NDArray[np.float32]:
        """Per-level interpolation weights for a scale map, shape ``(levels, H, W)``.

        ``sum_n weights[n] * F[n]`` is the parabolic interpolation of responses ``F[n]``
        computed at ``sigmas[n]``. ``sigma`` is clamped to the bank first. At a bank scale
        the weights are exactly one-hot, so the result equals that scale's response.

        Examples
        --------
        Halfway between 2 and 4 in ``log2`` (``z = 0.5`` about level 1):

        >>> ScaleBank().level_weights([[2 * np.sqrt(2)]])[:, 0, 0].round(4).tolist()
        [-0.125, 0.75, 0.375]
        """
        s, _, _ = self.clamp(sigma)
        s = np.ascontiguousarray(s.reshape(s.shape[0], -1) if s.ndim == 2 else
                                 s.reshape(1, -1))
        zf, _ = self._log_index(s)
        weights = np.empty((self.levels, *s.shape), np.float32)
        _compiled.level_weights(zf, self.levels, weights)
        return weights.reshape(self.levels, *np.shape(sigma))


def as_bank(bank, name: str = "bank"):
    """``bank`` if it is a :class:`rangescale.ScaleBank`, ``ScaleBank()`` for ``None``."""
    if bank is None:
        return ScaleBank()
    if not isinstance(bank, ScaleBank):
        raise TypeError(f"`{name}` must be a ScaleBank or None, got {bank!r} "
                        f"({type(bank).__name__})")
    return bank


_LOCAL = threading.local()
#: Largest scratch array kept between calls by :func:`workspace`, in elements (128 MiB of
#: float32: the level stack of a 4 MP image), and the most bytes kept per thread (past it
#: the cache starts afresh).
WORKSPACE_MAX = 1 << 25
WORKSPACE_BYTES = 1 << 28


def workspace(slot: str, shape: tuple[int, ...], dtype=np.float32, *,
              grow: bool = False) -> NDArray:
    """A scratch array for ``slot``, kept per thread and reused by the next call.

    With ``grow`` the slot keeps a flat block that only has to be large enough: calls of
    varying shapes (row bands of one image) then share it instead of each making one.

    Contents are undefined. A fresh full-size array costs a page fault per 4 KiB at first
    touch (0.3 ms for a 750x500 float32 map, more than a pass of arithmetic over it);
    reusing one across calls of the same size avoids that. A caller must not let the
    array escape, nor use one slot twice at a time. Arrays above ``WORKSPACE_MAX``
    elements are not kept, and a thread keeps at most ``WORKSPACE_BYTES`` (about 14 MB
    for adaptive edges on 750x500 images).
    """
    cache = getattr(_LOCAL, "arrays", None)
    if cache is None:
        cache = _LOCAL.arrays = {}
    dtype = np.dtype(dtype)
    a = cache.get(slot)
    if grow and a is not None and a.dtype == dtype and a.ndim == 1 and \
            a.size >= math.prod(shape):
        return a[:math.prod(shape)].reshape(shape)
    if a is None or a.shape != tuple(shape) or a.dtype != dtype:
        a = np.empty(math.prod(shape) if grow else shape, dtype)
        if a.size <= WORKSPACE_MAX:
            cache.pop(slot, None)
            if sum(b.nbytes for b in cache.values()) + a.nbytes > WORKSPACE_BYTES:
                cache.clear()
            cache[slot] = a
    return a.reshape(shape) if grow else a


@dataclass(frozen=True)
class ScaleMap:
    """A per-pixel scale map with its book-keeping, as :func:`scale_from_range` makes it.

    :func:`rangescale.canny`, :func:`rangescale.detect_edges`, :func:`smooth` and
    :func:`gaussian_gradient` take one as ``sigma`` (they use its ``sigma``).

    Attributes
    ----------
    sigma : (H, W) ndarray of float32
        Scale in pixels, clamped to the bank.
    valid : (H, W) ndarray of bool
        Where the range was finite and positive; invalid pixels get ``bank.sigma_max``.
    n_below, n_above : int
        Valid pixels whose ``K / R`` fell below or above the bank and were clamped.
    """

    sigma: NDArray[np.float32]
    valid: NDArray[np.bool_]
    n_below: int
    n_above: int

    @property
    def shape(self) -> tuple[int, int]:
        """The map's shape ``(H, W)``."""
        return self.sigma.shape


def scale_from_range(range_m: ArrayLike, K: float, *, bank: ScaleBank | None = None) -> ScaleMap:
    """Scale map ``sigma = K / R`` from a range map, clamped to the bank.

    Parameters
    ----------
    range_m : (H, W) array_like of real numbers
        Range along each pixel's ray in metres. NaN, infinite or non-positive values are
        invalid pixels; they receive the bank's largest scale (smooth most where range is
        unknown) and are flagged in ``valid``.
    K : float
        Scale constant in pixel-metres, positive and finite: a feature of world size ``s``
        metres seen by a camera of focal length ``fx`` pixels gives ``K = fx * s``. It
        needs no upper bound: the map is clamped to the bank, whose scales are bounded.
    bank : ScaleBank, optional
        The bank to clamp to; ``ScaleBank()`` (1, 2, 4) by default.

    Returns
    -------
    ScaleMap

    Raises
    ------
    TypeError
        If ``K`` is not a real number, ``range_m`` not real-valued, or ``bank`` not a
        :class:`ScaleBank`.
    ValueError
        If ``K`` is not positive and finite, ``range_m`` is not 2-D, or no pixel has a
        valid range.

    See Also
    --------
    rangescale.canny : takes the returned map as ``sigma``.

    Examples
    --------
    >>> sm = scale_from_range([[2.0, 4.0, 8.0, np.nan]], 8.0)
    >>> sm.sigma.tolist(), sm.valid.tolist()
    ([[4.0, 2.0, 1.0, 4.0]], [[True, True, True, False]])
    """
    bank = as_bank(bank)
    K = positive(K, "K")
    r = np.asarray(range_m)
    if r.dtype.kind not in "buif":
        raise TypeError(f"`range_m` must be a real-valued array, got dtype {r.dtype}")
    r = r.astype(np.float64, copy=False)
    if r.ndim != 2 or r.size == 0:
        raise ValueError(f"`range_m` must be a non-empty 2-D array, got shape {r.shape}")
    valid = np.isfinite(r) & (r > 0)
    if not valid.any():
        raise ValueError("`range_m` has no valid pixel (all NaN, infinite or non-positive)")
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        raw = np.where(valid, K / np.where(valid, r, 1.0), bank.sigma_max)
    sigma, n_below, n_above = bank.clamp(raw)
    return ScaleMap(sigma, valid, n_below, n_above)


# --- filtering --------------------------------------------------------------------------

def _radius(sigma: float) -> int:
    """Half-width of the kernels of :func:`gaussian_kernels` at ``sigma``."""
    return max(1, int(TRUNCATE * sigma + 0.5))


@functools.lru_cache(maxsize=64)
def _kernels(sigma: float) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    radius = _radius(sigma)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    # math.exp (the C library's) rather than numpy's, whose AVX-512 code differs from its
    # AVX2 code in the last bit: the taps are then the same on every CPU.
    g = np.array([math.exp(-0.5 * (t / sigma) * (t / sigma)) for t in x.tolist()])
    g /= g.sum()
    dg = x * g
    dg *= 1.0 / (sigma * math.sqrt(2 * math.pi) * dg[x > 0].sum())
    g, dg = g.astype(np.float32), dg.astype(np.float32)
    g.flags.writeable = dg.flags.writeable = False  # shared by every caller
    return g, dg


def gaussian_kernels(sigma: float) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Sampled 1-D Gaussian and Gaussian-derivative kernels, cut at ``TRUNCATE * sigma``.

    The smoothing kernel sums to 1. The derivative kernel ``k[i] ~ i g[i]`` (for
    correlation) is scaled so that an ideal unit step through a pixel centre gets the
    continuous response ``sum_{i>0} k[i] = 1 / (sigma sqrt(2 pi))`` exactly. This is what
    makes the normalised response ``sigma * k`` of a step the same at every scale: scaled
    instead to a unit ramp slope, the sampled kernel at ``sigma = 1`` answers a step 9%
    weaker than at ``sigma = 4``. (Its ramp slope is then ``1.10`` at ``sigma = 1``,
    ``1.02`` at 2 and ``1.005`` at 4; :func:`ramp_derivative_kernel` is the unit-slope
    variant, for measurements on smooth signals.)

    ``sigma`` must lie in ``[SIGMA_MIN, SIGMA_MAX]`` (0.3 to 1024 px): below, the
    derivative kernel's taps underflow and its normalisation divides by zero.

    Examples
    --------
    >>> g, dg = gaussian_kernels(1.0)
    >>> g.size, round(float(g.sum()), 6), round(float(dg[5:].sum() * np.sqrt(2 * np.pi)), 5)
    (9, 1.0, 1.0)
    """
    g, dg = _kernels(check_sigma(sigma))
    return g.copy(), dg.copy()


def ramp_derivative_kernel(sigma: float) -> NDArray[np.float32]:
    """The derivative kernel of :func:`gaussian_kernels` scaled to unit ramp slope
    (``sum_i i k[i] = 1``), as scipy's is: right for smooth (already blurred) signals."""
    _, dg = _kernels(check_sigma(sigma))
    x = np.arange(dg.size, dtype=np.float64) - dg.size // 2
    return (dg / np.sum(x * dg)).astype(np.float32)


_KINDS = ("smooth", "dx", "dy", "dx_ramp", "dy_ramp")


def filter_at(image: NDArray[np.float32], sigma: float, kind: str,
              border: int = cv2.BORDER_REPLICATE) -> NDArray[np.float32]:
    """One Gaussian response at a constant scale: ``"smooth"``, ``"dx"`` (along columns),
    ``"dy"`` (along rows), or ``"dx_ramp"`` / ``"dy_ramp"`` with unit-slope derivative
    kernels. ``image`` must already be float32; ``sigma`` within
    ``[SIGMA_MIN, SIGMA_MAX]``.

    Examples
    --------
    >>> step = np.zeros((3, 9), np.float32); step[:, 5:] = 1; step[:, 4] = 0.5
    >>> r = filter_at(step, 1.0, "dx")[1, 4]
    >>> bool(np.isclose(r, 1 / np.sqrt(2 * np.pi)))
    True
    """
    if kind not in _KINDS:
        raise ValueError(f"Unknown `kind` {kind!r}; choose one of {list(_KINDS)}")
    return _filter_into(image, check_sigma(sigma), kind, border, None)


def _filter_into(image: NDArray[np.float32], sigma: float, kind: str, border: int,
                 dst: NDArray[np.float32] | None) -> NDArray[np.float32]:
    """:func:`filter_at` without the checks, into ``dst`` when given."""
    g, dg = _kernels(sigma)
    if kind.endswith("_ramp"):
        dg = ramp_derivative_kernel(sigma)
        kind = kind[:2]
    kx, ky = {"smooth": (g, g), "dx": (dg, g), "dy": (g, dg)}[kind]
    return correlate_separable(image, kx, ky, border, dst=dst)


def _filter_gradient(image: NDArray[np.float32], sigma: float, border: int,
                     dst_x: NDArray[np.float32], dst_y: NDArray[np.float32]) -> None:
    """``_filter_into(image, sigma, "dx", ...)`` and ``"dy"`` into ``dst_x``, ``dst_y``
    in one pass of each direction (:func:`rangescale._filters.sep_gradient`: the same
    bits)."""
    g, dg = _kernels(sigma)
    tg = workspace("separable_rows", image.shape, grow=True)
    tdg = workspace("separable_rows_dg", image.shape, grow=True)
    _filters.sep_gradient(image, g, dg, border, tg, tdg, dst_x, dst_y)


def correlate_separable(image: NDArray[np.float32], kx: NDArray[np.float32],
                        ky: NDArray[np.float32], border: int = cv2.BORDER_REPLICATE, *,
                        dst: NDArray[np.float32] | None = None) -> NDArray[np.float32]:
    """``image`` (H, W) float32 correlated along rows with ``kx``, then along columns with
    ``ky`` (odd-length float32 kernels), as ``cv2.sepFilter2D`` does, but with the same
    bits on every CPU (:mod:`rangescale._filters`). ``border`` is an OpenCV border code
    (constant, replicate, reflect or reflect-101); ``dst`` (H, W) float32 receives the
    result when given.

    Examples
    --------
    >>> img = np.zeros((5, 5), np.float32); img[2, 2] = 1
    >>> k = np.array([1, 2, 1], np.float32)
    >>> correlate_separable(img, k, k)[1:4, 1:4].tolist()
    [[1.0, 2.0, 1.0], [2.0, 4.0, 2.0], [1.0, 2.0, 1.0]]
    """
    kx = np.ascontiguousarray(kx, dtype=np.float32)
    ky = np.ascontiguousarray(ky, dtype=np.float32)
    if dst is None:
        dst = np.empty(image.shape, np.float32)
    tmp = workspace("separable_rows", image.shape, grow=True)
    _filters.sep_filter(image, kx, _filters.symmetry(kx), ky, _filters.symmetry(ky), border,
                        tmp, dst)
    return dst


def laplacian_of_gaussian(image: NDArray[np.float32], sigma: float) -> NDArray[np.float32]:
    """The 5-point Laplacian of ``image`` (H, W) float32 smoothed at ``sigma`` (within
    ``[SIGMA_MIN, SIGMA_MAX]``), the border replicated: the stereo matcher's prefilter,
    with the same bits on every CPU.

    Examples
    --------
    >>> img = np.zeros((9, 9), np.float32); img[4, 4] = 1
    >>> log = laplacian_of_gaussian(img, 1.0)
    >>> bool(log[4, 4] < 0), bool(abs(float(log.sum())) < 1e-6)
    (True, True)
    """
    g, _ = _kernels(check_sigma(sigma))
    smoothed = correlate_separable(image, g, g, cv2.BORDER_REPLICATE)
    out = np.empty_like(smoothed)
    _filters.laplacian(smoothed, out)
    return out


def hypot(gx: NDArray[np.float32], gy: NDArray[np.float32], *,
          out: NDArray[np.float32] | None = None) -> NDArray[np.float32]:
    """``sqrt(gx**2 + gy**2)`` of two C-contiguous float32 arrays of one shape, rounded
    the same way on every CPU (``cv2.magnitude`` is not); ``out`` may be one of them."""
    if out is None:
        out = np.empty(gx.shape, np.float32)
    _filters.hypot(gx, gy, out)
    return out


# --- reduced grids ------------------------------------------------------------------------
#
# A bank level at a wide scale needs no full-resolution taps: its responses are smooth at
# the scale of sigma, so they are computed at every h-th pixel (the grid step h = 2, 4,
# ...) and evaluated at every pixel by a quintic B-spline. The three steps, per level:
#
# 1. P: the image smoothed by a Gaussian of sigma h (fine pixels) at every h-th pixel of
#    every h-th row (:func:`rangescale._filters.decimate`); its frequencies near the
#    coarse grid's are damped below exp(-2 pi^2) = 3e-9, so sampling aliases nothing.
# 2. C: P correlated with the coarse kernels, a Gaussian (or its derivative) of
#    sigma_c = sqrt(sigma^2 - h^2) / h coarse pixels, so that P's smoothing and this one
#    compose to sigma, folded with the inverse of the sampled B-spline: C are the spline
#    coefficients of the response, not its samples.
# 3. the spline evaluated at every column of the needed coefficient rows, then at every
#    needed row (:func:`rangescale._filters.upsample_columns`, ``upsample_rows``).
#
# The derivative's coarse kernel is scaled so that the composite kernel at the grid's
# pixels answers a step through a pixel centre exactly as the full-grid kernel does
# (:func:`gaussian_kernels`). Every tap is computed with ``math.fsum`` (exactly rounded,
# order-free) from ``math.exp`` and ``math.sqrt``, never numpy's dispatched loops or BLAS,
# so the taps are the same on every machine; the arithmetic is float32 with explicit FMAs.

#: A bank level is filtered on a grid of step h = 2, 4, ... when ``sigma / h`` stays at
#: least this (:func:`grid_step`). At 2 the coarse Gaussian (``sigma_c >= sqrt(3)``
#: coarse pixels) and the spline's accuracy keep the responses within
#: :data:`REDUCED_TOLERANCE` of the full-grid filter.
REDUCED_MIN_RATIO = 2.0
#: Bound on the difference between a level's responses on a reduced grid and on the full
#: grid, as a fraction of the image's range times the response to a unit step (``1`` for
#: smoothing, ``1 / (sigma sqrt(2 pi))`` for a derivative). Measured: at most 3e-4 on
#: photographs, rendered frames and uniform noise (tests/rangescale/test_reduced.py).
REDUCED_TOLERANCE = 1e-3
#: The coarse kernels are cut where the taps left out sum to less than this fraction of
#: the kernel's absolute sum.
_TAIL = 1e-7


def grid_step(sigma: float) -> int:
    """The grid step a bank level at ``sigma`` is filtered on: the largest power of two
    ``h`` with ``sigma / h >= REDUCED_MIN_RATIO``, or 1 (the full grid).

    Examples
    --------
    >>> [grid_step(s) for s in (2.0, 3.9, 4.0, 8.6, 17.2)]
    [1, 1, 2, 4, 8]
    """
    h = 1
    while sigma >= 2 * h * REDUCED_MIN_RATIO:
        h *= 2
    return h


def _bspline5(t: float) -> float:
    """The centred quintic B-spline at ``t`` (support ``|t| < 3``)."""
    t = abs(t)
    return sum(c * (a - t) ** 5 for c, a in ((1.0, 3.0), (-6.0, 2.0), (15.0, 1.0))
               if a > t) / 120.0


@functools.lru_cache(maxsize=1)
def _bspline5_inverse(n: int = 40) -> tuple[float, ...]:
    """Taps ``-n .. n`` of the inverse of the sampled quintic B-spline
    ``(1, 26, 66, 26, 1) / 120``: ``sum_k b(k) p(m - k) = [m == 0]``.

    The filter's poles are ``z = (w + sqrt(w^2 - 4)) / 2`` for ``w = -13 +- sqrt(105)``
    (the roots of ``z^2 + 26 z + 66 + 26 / z + 1 / z^2``), and its inverse is the
    product of the two-sided geometric sequences ``z^|m| / (1 - z^2)``, times
    ``120 z1 z2``.
    """
    poles = []
    for w in (-13.0 + math.sqrt(105.0), -13.0 - math.sqrt(105.0)):
        z = (w + math.sqrt(w * w - 4.0)) / 2.0
        poles.append(z if abs(z) < 1 else 1.0 / z)
    z1, z2 = poles
    m = 2 * n
    g1 = [z1 ** abs(k) / (1.0 - z1 * z1) for k in range(-m, m + 1)]
    g2 = [z2 ** abs(k) / (1.0 - z2 * z2) for k in range(-m, m + 1)]
    scale = 120.0 * z1 * z2
    return tuple(scale * math.fsum(g1[i + m] * g2[k - i + m] for i in range(-m, m + 1)
                                   if -m <= k - i <= m) for k in range(-n, n + 1))


def _fold(k: list[float]) -> tuple[list[float], float, int]:
    """``k`` (odd length, symmetric or antisymmetric) convolved with
    :func:`_bspline5_inverse`: the taps at offsets ``0, 1, ...``, the sign that mirrors
    them, and the radius past which they sum to less than :data:`_TAIL` of the whole."""
    p = _bspline5_inverse()
    rp, rk = len(p) // 2, len(k) // 2
    half = [math.fsum(k[i + rk] * p[t - i + rp] for i in range(-rk, rk + 1)
                      if -rp <= t - i <= rp) for t in range(rk + rp + 1)]
    sign = 1.0 if k[0] == k[-1] else -1.0  # mirror exactly: an (anti)symmetric kernel
    total = 2 * math.fsum(abs(v) for v in half[1:]) + abs(half[0])
    cut = len(half) - 1
    while cut > 1 and 2 * math.fsum(abs(v) for v in half[cut:]) <= _TAIL * total:
        cut -= 1
    return half, sign, cut


def _taps(half: list[float], sign: float, radius: int) -> NDArray[np.float32]:
    """The float32 kernel of :func:`_fold`'s taps out to ``radius``."""
    return np.array([sign * v for v in half[radius:0:-1]] + half[:radius + 1], np.float32)


@dataclass(frozen=True)
class _Reduced:
    """The kernels of one level on a reduced grid (see the comment above)."""

    step: int
    pre: NDArray[np.float32]      # the fine Gaussian of sigma = step, for P
    smooth: NDArray[np.float32]   # coarse smoothing, spline-folded
    deriv: NDArray[np.float32]    # coarse derivative, spline-folded, calibrated
    weights: NDArray[np.float32]  # (step, 6): B-spline weights per phase

    @property
    def radius(self) -> int:
        return max(self.smooth.size, self.deriv.size) // 2


@functools.lru_cache(maxsize=64)
def _reduced(sigma: float, h: int) -> _Reduced:
    """The kernels of a level at ``sigma`` on the grid of step ``h``."""
    pre, _ = _kernels(float(h))
    sc = math.sqrt(sigma * sigma - h * h) / h
    rc = math.ceil(6 * sc)  # the coarse Gaussian is cut past its fold's accuracy
    e = [math.exp(-0.5 * (u / sc) * (u / sc)) for u in range(-rc, rc + 1)]
    total = math.fsum(e)
    gc = [v / total for v in e]
    dgc = [u * v for u, v in zip(range(-rc, rc + 1), gc, strict=True)]
    # At the grid's pixels the composite derivative kernel is sum_u dgc[u] pre[t - h u];
    # its half sum over t > 0 is set to the full-grid kernel's, 1 / (sigma sqrt(2 pi)).
    rp = pre.size // 2
    half = math.fsum(d * float(p) for u, d in zip(range(-rc, rc + 1), dgc, strict=True)
                     for tau, p in zip(range(-rp, rp + 1), pre.tolist(), strict=True)
                     if h * u + tau > 0)
    alpha = 1.0 / (sigma * math.sqrt(2 * math.pi) * half)
    weights = np.array([[_bspline5(p / h + 2 - k) for k in range(6)] for p in range(h)],
                       np.float32)
    folded = _fold(gc), _fold([alpha * d for d in dgc])
    # One radius for both, so that the gradient's two coarse kernels share one pass.
    radius = max(cut for _, _, cut in folded)
    (gh, gs, _), (dh, ds, _) = folded
    out = _Reduced(h, pre, _taps(gh, gs, radius), _taps(dh, ds, radius), weights)
    for a in (out.smooth, out.deriv, out.weights):
        a.flags.writeable = False  # shared by every caller
    return out


def _filter_reduced(image: NDArray[np.float32], sigma: float, kinds: tuple[str, ...],
                    lo: int, hi: int, border: int, outs: list[NDArray[np.float32]]) -> None:
    """The responses ``kinds`` of a bank level at ``sigma`` on the rows ``[lo, hi)``,
    into ``outs`` (each (hi - lo, W) float32), from the reduced grid of
    :func:`grid_step`."""
    h = grid_step(sigma)
    red = _reduced(sigma, h)
    w = image.shape[1]
    rc = red.radius
    # Spline coefficients at the nodes a (rows) and b (columns) that the pixels need
    # (a pixel at y reads the nodes y // h - 2 .. y // h + 3), and P with rc nodes more.
    a0, a1 = lo // h - 2 - rc, (hi - 1) // h + 3 + rc
    b0, b1 = -2 - rc, (w - 1) // h + 3 + rc
    na, nb = a1 - a0 + 1, b1 - b0 + 1
    r = red.pre.size // 2
    phases = workspace("reduced_phases", (h, nb + r // h + (r + h - 1) // h), grow=True)
    column = workspace("reduced_column", (w,), grow=True)
    p = workspace("reduced_p", (na, nb), grow=True)
    _filters.decimate(image, red.pre, h, a0, b0, border, column, phases, p)
    c = workspace("reduced_c", (na, nb), grow=True)
    u = workspace("reduced_u", (na - 2 * rc, w), grow=True)
    acc = workspace("reduced_acc", ((w + h - 1) // h,), grow=True)
    # The coarse filter's border rule reaches only the rc nodes that are dropped.
    if kinds == ("dx", "dy"):
        c2 = workspace("reduced_c2", (na, nb), grow=True)
        tg = workspace("reduced_tg", (na, nb), grow=True)
        tdg = workspace("reduced_tdg", (na, nb), grow=True)
        _filters.sep_gradient(p, red.smooth, red.deriv, cv2.BORDER_REPLICATE, tg, tdg, c, c2)
        coefficients = (c, c2)
    else:
        coefficients = []
        for n, kind in enumerate(kinds):
            kx, ky = {"smooth": (red.smooth, red.smooth), "dx": (red.deriv, red.smooth),
                      "dy": (red.smooth, red.deriv)}[kind]
            dst = workspace(f"reduced_c{n}", (na, nb), grow=True)
            coefficients.append(correlate_separable(p, kx, ky, cv2.BORDER_REPLICATE,
                                                    dst=dst))
    for coef, out in zip(coefficients, outs, strict=True):
        _filters.upsample_columns(coef, rc, rc, red.weights, u, acc)
        _filters.upsample_rows(u, lo, a0 + rc + 2, red.weights, out)


def level_response(image: NDArray[np.float32], sigma: float, kind: str,
                   border: int = cv2.BORDER_REPLICATE) -> NDArray[np.float32]:
    """One bank level's response on the whole image, as :func:`bank_responses` computes
    it: :func:`filter_at` where :func:`grid_step` is 1, the reduced grid above (within
    :data:`REDUCED_TOLERANCE` of :func:`filter_at`). ``kind`` is ``"smooth"``, ``"dx"``
    or ``"dy"``; ``image`` (H, W) float32, C-contiguous.

    Examples
    --------
    >>> img = np.zeros((40, 40), np.float32); img[:, 20:] = 1
    >>> r = level_response(img, 8.0, "dx")[20, 19:21] * 8.0 * np.sqrt(2 * np.pi)
    >>> bool(np.all(np.abs(r - 1) < 0.02))
    True
    """
    if kind not in _KINDS[:3]:
        raise ValueError(f"Unknown `kind` {kind!r}; choose one of {list(_KINDS[:3])}")
    sigma = check_sigma(sigma)
    if grid_step(sigma) == 1:
        return _filter_into(image, sigma, kind, border, None)
    out = np.empty(image.shape, np.float32)
    _filter_reduced(image, sigma, (kind,), 0, image.shape[0], border, [out])
    return out


def _row_runs(need: NDArray[np.bool_], gap: int) -> list[tuple[int, int]]:
    """Row ranges ``[a, b)`` covering the rows where ``need`` (H,) is true; runs at most
    ``gap`` rows apart are merged (filtering the gap costs less than a second halo)."""
    edges = np.flatnonzero(np.diff(need.astype(np.int8), prepend=0, append=0))
    runs: list[tuple[int, int]] = []
    for a, b in zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True):
        if runs and a - runs[-1][1] <= gap:
            runs[-1] = (runs[-1][0], b)
        else:
            runs.append((a, b))
    return runs


def _filter_levels(image: NDArray[np.float32], need: NDArray[np.bool_],
                   kinds: tuple[str, ...], bank: ScaleBank, border: int, *,
                   reduced: bool = True,
                   ) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Each level's responses on the rows ``need`` (levels, H) asks for.

    Returns a ``(len(kinds), S, H, W)`` workspace stack holding the ``S`` levels needed
    somewhere, and each level's index into it (-1 if not needed). Rows a level does not
    need are left undefined. On the full grid a run of needed rows is filtered with
    ``radius`` rows of context on each side, so its rows are bit for bit those of the
    whole image; a level of :func:`grid_step` above 1 comes from its reduced grid
    (within :data:`REDUCED_TOLERANCE`) unless ``reduced`` is false.
    """
    h, w = image.shape
    used = np.flatnonzero(need.any(axis=1)).tolist()
    slot = np.full(bank.levels, -1, np.int64)
    slot[used] = np.arange(len(used))
    stack = workspace("bank_levels", (len(kinds), len(used), h, w))
    for s, n in enumerate(used):
        s_n = bank.sigmas[n]
        step = grid_step(s_n) if reduced else 1
        if step > 1:
            # A run costs its rows and a halo of the coarse kernel's nodes.
            gap = step * (2 * _reduced(s_n, step).radius + 14)
            for a, b in _row_runs(need[n], gap):
                _filter_reduced(image, s_n, kinds, a, b, border,
                                [stack[c, s, a:b] for c in range(len(kinds))])
            continue
        radius = _radius(s_n)
        for a, b in _row_runs(need[n], 2 * radius):
            lo, hi = max(0, a - radius), min(h, b + radius)
            if kinds == ("dx", "dy"):
                _filter_gradient(image[lo:hi], s_n, border, stack[0, s, lo:hi],
                                 stack[1, s, lo:hi])
                continue
            for c, kind in enumerate(kinds):
                _filter_into(image[lo:hi], s_n, kind, border, stack[c, s, lo:hi])
    return stack, slot


def bank_responses(image: NDArray[np.float32], sigma: float | NDArray[np.float32],
                   kinds: tuple[str, ...], bank: ScaleBank, border: int, *,
                   normalized: bool = False, spare: int = 0,
                   levels: tuple[NDArray[np.float32], NDArray[np.int64]] | None = None,
                   ) -> tuple[list[NDArray[np.float32]], NDArray[np.float32] | float]:
    """Responses of ``kinds`` at a constant or per-pixel scale.

    A float ``sigma`` is filtered exactly at that scale, without the bank. An array is
    clamped to the bank and each response interpolated from the bank levels it needs;
    each level is filtered only on the rows where its weight is non-zero somewhere.

    With ``normalized`` each response is multiplied by its scale. For a per-pixel scale the
    normalised level responses ``sigma_n F_n`` are interpolated, rather than ``F_n`` being
    interpolated and multiplied by ``sigma(x, y)`` afterwards: the two agree at bank scales,
    but ``sigma F`` varies less with scale (a step's is constant), so the parabola fits it
    better (on ``skimage.data.camera`` at ratio 2: 8.2% worst-case error against 10.8%).

    ``levels``, the ``(stack, slot)`` of :func:`_filter_levels` for ``kinds`` on every
    row, is used instead of filtering again (a caller that needed the levels itself).

    Returns the responses, in the order of ``kinds``, followed by ``spare`` uninitialised
    planes for the caller's own results, and the (clamped) sigma used. All are planes of
    one fresh block: a block of 4 MiB or more is backed by huge pages, which costs a
    quarter of the page faults of separate arrays (1 ms for four 750x500 maps).

    Notes
    -----
    1. One pass over the scale map gives ``z = log_ratio(sigma / sigma0)`` (snapped to the
       bank's scales within 1e-5, so their weights are exactly one-hot) and, per level,
       the rows where its weight is non-zero.
    2. Each level's filters run on those rows only (:func:`_filter_levels`): below
       ``2 * REDUCED_MIN_RATIO`` px on the full grid (:mod:`rangescale._filters`),
       extended by the kernel's radius, so that the rows inside are bit for bit those of
       the whole image; above it on a reduced grid (:func:`grid_step`; within
       :data:`REDUCED_TOLERANCE` of the full-grid filter, :func:`level_response`). A
       scene whose far rows lie below the bank filters them at the smallest scale alone.
    3. One compiled pass (:func:`rangescale._kernels.interpolate`) computes each pixel's
       weights from ``z`` and sums ``(w_n sigma_n) F_n`` over the levels its row needs,
       in float32 and in level order. No weight stack and no temporary is made.
    """
    h, w = image.shape
    n_out = len(kinds) + spare
    if np.ndim(sigma) == 0:
        sigma = check_sigma(float(sigma))
        block = np.empty((n_out, h, w), np.float32)
        if kinds == ("dx", "dy"):
            _filter_gradient(image, sigma, border, block[0], block[1])
        else:
            for kind, plane in zip(kinds, block, strict=False):
                _filter_into(image, sigma, kind, border, plane)
        if normalized:
            block[:len(kinds)] *= np.float32(sigma)
        return list(block), sigma
    block = np.empty((n_out + 1, h, w), np.float32)
    clamped = block[n_out]
    zf = workspace("log_index", (h, w))
    need = np.empty((bank.levels, h), bool)
    _compiled.clamp_log_index(np.ascontiguousarray(sigma, dtype=np.float32),
                              np.float32(bank.sigma_min), np.float32(bank.sigma_max),
                              np.float32(bank.sigma0), np.float32(math.log(bank.ratio)),
                              bank.levels, clamped, zf, need)
    stack, slot = levels or _filter_levels(image, need, kinds, bank, border)
    scales = np.array(bank.sigmas if normalized else [1.0] * bank.levels, np.float32)
    _compiled.interpolate(zf, need, slot, stack, scales, block[:len(kinds)])
    return list(block[:n_out]), clamped


def smooth(image: ArrayLike, sigma: float | ArrayLike | ScaleMap = 1.0, *,
           bank: ScaleBank | None = None, mode: str = "nearest") -> NDArray[np.float32]:
    """Gaussian smoothing at a constant or per-pixel scale.

    Parameters
    ----------
    image : (H, W) array_like
        Grey image; integers are scaled to [0, 1]. Must be finite and real.
    sigma : float, (H, W) array_like or ScaleMap
        Scale in pixels. A float filters exactly at that scale and must lie in
        ``[0.3, max(H, W)]`` (below 0.3 px a sampled Gaussian is a delta; a kernel much
        wider than the image only smears its border, see
        :func:`rangescale._validate.sigma_bound`). A map (the :class:`ScaleMap` of
        :func:`scale_from_range`, or any finite positive array of the image's shape) is
        clamped to the bank and interpolated from it (paper eq. for ``F(x, y)``).
    bank : ScaleBank, optional
        Discrete scales for a per-pixel ``sigma``; ``ScaleBank()`` (1, 2, 4) by default.
    mode : {"nearest", "reflect", "mirror", "constant"}
        How the image is extended past its border.

    Returns
    -------
    smoothed : (H, W) ndarray of float32

    Raises
    ------
    TypeError
        For a non-real image or sigma, or a ``bank`` that is not a :class:`ScaleBank`.
    ValueError
        For a wrong shape, non-finite values, or a scale out of bounds.

    See Also
    --------
    gaussian_gradient : the derivatives at the same scales.
    scipy.ndimage.gaussian_filter : the same at a constant scale (``mode="nearest"``).

    Examples
    --------
    >>> img = np.zeros((9, 9)); img[4, 4] = 1
    >>> bool(np.isclose(smooth(img, 1.0).sum(), 1.0))
    True
    >>> bool(np.allclose(smooth(img, np.full((9, 9), 2.0)), smooth(img, 2.0)))
    True
    """
    img = as_image(image)
    sig = as_sigma(sigma, img.shape)
    (out,), _ = bank_responses(img, sig, ("smooth",), as_bank(bank), border_code(mode))
    return out


@dataclass(frozen=True)
class Gradient:
    """Gaussian-derivative responses, as :func:`gaussian_gradient` returns them.

    Attributes
    ----------
    x : (H, W) ndarray of float32
        Derivative along columns.
    y : (H, W) ndarray of float32
        Derivative along rows.
    sigma : float or (H, W) ndarray of float32
        The scale used (clamped to the bank for a per-pixel scale).
    """

    x: NDArray[np.float32]
    y: NDArray[np.float32]
    sigma: float | NDArray[np.float32]

    @property
    def magnitude(self) -> NDArray[np.float32]:
        """``sqrt(x**2 + y**2)``."""
        return hypot(self.x, self.y)


def gaussian_gradient(image: ArrayLike, sigma: float | ArrayLike | ScaleMap = 1.0, *,
                      bank: ScaleBank | None = None, normalized: bool = True,
                      mode: str = "nearest") -> Gradient:
    """Gaussian-derivative responses at a constant or per-pixel scale.

    Parameters
    ----------
    image : (H, W) array_like
    sigma : float, (H, W) array_like or ScaleMap
        As in :func:`smooth` (a float in ``[0.3, max(H, W)]``, or a map).
    bank : ScaleBank, optional
    normalized : bool
        Multiply by ``sigma(x, y)`` (a bool: ``"no"`` is refused, not taken as true). A
        step edge of height ``h`` then responds with ``h / sqrt(2 pi)`` at every scale,
        so magnitudes are comparable across the image.
        For a per-pixel scale the normalised bank responses are what is interpolated
        (see :func:`bank_responses`).
    mode : str
        Border handling, as in :func:`smooth`.

    Returns
    -------
    Gradient
        ``x`` = dI/dcol and ``y`` = dI/drow, each (H, W) float32, and the sigma used.

    See Also
    --------
    smooth, rangescale.detect_edges

    Examples
    --------
    >>> img = np.zeros((16, 16)); img[:, 8:] = 1
    >>> g = gaussian_gradient(img, 2.0)
    >>> int(np.argmax(g.x[8])), bool(np.allclose(g.y, 0))
    (7, True)
    """
    img = as_image(image)
    sig = as_sigma(sigma, img.shape)
    (gx, gy), used = bank_responses(img, sig, ("dx", "dy"), as_bank(bank),
                                    border_code(mode),
                                    normalized=check_bool(normalized, "normalized"))
    return Gradient(gx, gy, used)
