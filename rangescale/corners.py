"""Foerstner-Guelch corners at a constant or per-pixel scale (paper section 7).

Points are (x, y) = (column, row), as in OpenCV, :class:`rangescale.PinholeCamera` and the
recognizer (:mod:`rangescale.recognition`); images are indexed ``image[y, x]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from skimage.feature import peak_local_max

from rangescale._validate import (
    as_image,
    as_sigma,
    at_unit,
    border_code,
    check_sigma,
    positive,
)
from rangescale.camera import _integer
from rangescale.scale import ScaleBank, as_bank, filter_at

#: Default integration (window) scale as a multiple of the derivative scale.
WINDOW_RATIO = 1.0
#: Default ``w_min`` of :func:`detect_corners` as a multiple of the image's median ``w``.
W_MIN_MEDIAN_FACTOR = 5.0


@dataclass(frozen=True)
class Foerstner:
    """Foerstner's two measures at every pixel (see :func:`foerstner`).

    Attributes
    ----------
    w : (H, W) ndarray of float32
        Precision ``2 det N / tr N`` (0 where ``tr N = 0``).
    q : (H, W) ndarray of float32
        Roundness ``4 det N / tr(N)**2`` in [0, 1] (0 where ``tr N = 0``).
    """

    w: NDArray[np.float32]
    q: NDArray[np.float32]


@dataclass(frozen=True)
class Corners:
    """Detected corners, strongest (largest ``w``) first; arrays of length N.

    Attributes
    ----------
    xy : (N, 2) ndarray of intp
        (x, y) = (column, row) of each corner: ``image[xy[:, 1], xy[:, 0]]`` samples an
        image there.
    w, q : (N,) ndarray of float32
        Foerstner precision and roundness at each corner.
    """

    xy: NDArray[np.intp]
    w: NDArray[np.float32]
    q: NDArray[np.float32]

    def __len__(self) -> int:
        return len(self.w)


def _structure_tensor(img: NDArray[np.float32], sigma: float, window: float,
                      border: int) -> tuple[NDArray, NDArray, NDArray]:
    gx = np.float32(sigma) * filter_at(img, sigma, "dx", border)
    gy = np.float32(sigma) * filter_at(img, sigma, "dy", border)
    return tuple(filter_at(p, window, "smooth", border)
                 for p in (gx * gx, gx * gy, gy * gy))


def foerstner(image: ArrayLike, sigma: float | ArrayLike = 1.0, *,
              bank: ScaleBank | None = None, window_sigma: float | None = None,
              mode: str = "nearest") -> Foerstner:
    """Foerstner precision ``w`` and roundness ``q`` from normalised derivatives.

    Parameters
    ----------
    image : (H, W) array_like
    sigma : float or (H, W) array_like
        Derivative scale; a per-pixel map is clamped to ``bank`` and the tensor entries
        interpolated from it.
    bank : ScaleBank, optional
    window_sigma : float, optional
        Scale of the Gaussian window summing the derivative products. By default
        ``sigma`` at each bank level (``WINDOW_RATIO``), so the window scales with range
        too; this choice puts the corners of a pixel square on its corner pixels at
        ``sigma <= 1`` (a wider window moves the maxima of ``w`` inwards).
    mode : str
        Border handling, as in :func:`rangescale.smooth`.

    Returns
    -------
    Foerstner
        ``w`` and ``q``, (H, W) float32 each.

    See Also
    --------
    detect_corners : corners as local maxima of ``w``.
    skimage.feature.corner_foerstner : the same measures at one scale, with ``w`` halved.

    Notes
    -----
    With the derivatives normalised by their scale, ``Ix = sigma dI/dx`` and
    ``Iy = sigma dI/dy`` (Gaussian derivative kernels of
    :func:`rangescale.scale.gaussian_kernels`), and ``G`` the Gaussian window::

        N = [[G * Ix**2,  G * Ix Iy],
             [G * Ix Iy,  G * Iy**2]]
        w = 2 det N / tr N        (the paper's; scikit-image's ``w`` is det / tr)
        q = 4 det N / tr(N)**2    = 1 - ((Nxx - Nyy)**2 + 4 Nxy**2) / tr(N)**2

    ``N`` is positive semi-definite, so ``det N >= 0`` and ``0 <= q <= 1``; only a
    negative ``det N`` left by float32 rounding where ``N`` has rank one (a straight
    edge) is set to 0. Both measures are 0 where ``tr N = 0``.

    References
    ----------
    .. [1] W. Foerstner and E. Guelch, "A fast operator for detection and precise
           location of distinct points, corners and centres of circular features",
           ISPRS Intercommission Workshop, Interlaken, 1987.
    .. [2] C. F. Olson, "Adaptive-scale filtering and feature detection using range
           data", IEEE TPAMI 22(9), 2000.

    Examples
    --------
    A straight edge has one gradient direction (``q`` near 0); a corner has two:

    >>> img = np.zeros((16, 16)); img[4:12, 4:12] = 1
    >>> f = foerstner(img, 1.0)
    >>> bool(f.q[8, 4] < 0.05), bool(f.q[4, 4] > 0.5)
    (True, True)
    """
    img = as_image(image)
    sig = as_sigma(sigma, img.shape)
    # At a power-of-two scale near 1 (exact): `w` grows with the image's square, so the
    # floor on tr N below and float32's range would otherwise depend on its magnitude.
    unit, img = at_unit(img)
    if bank is not None and not isinstance(bank, ScaleBank):
        raise TypeError(f"`bank` must be a ScaleBank, got {type(bank).__name__}")
    if not isinstance(mode, str):
        raise TypeError(f"`mode` must be a string, got {mode!r} ({type(mode).__name__})")
    border = border_code(mode)
    if window_sigma is not None:
        window_sigma = check_sigma(window_sigma, "window_sigma")

    def window(s: float) -> float:
        return WINDOW_RATIO * s if window_sigma is None else float(window_sigma)

    if np.ndim(sig) == 0:
        nxx, nxy, nyy = _structure_tensor(img, float(sig), window(float(sig)), border)
    else:
        bank = as_bank(bank)
        weights = bank.level_weights(sig)
        nxx, nxy, nyy = (np.zeros(img.shape, np.float32) for _ in range(3))
        for n, s in enumerate(bank.sigmas):
            if not weights[n].any():
                continue
            for acc, part in zip((nxx, nxy, nyy), _structure_tensor(img, s, window(s), border),
                                 strict=True):
                acc += weights[n] * part
    # A rank-one N (a straight edge) can come out with det slightly below 0 in float32.
    det = np.maximum(nxx * nyy - nxy * nxy, 0.0)
    tr = nxx + nyy
    ok = tr > 1e-12
    safe = np.where(ok, tr, 1.0)
    w = np.where(ok, 2.0 * det / safe, 0.0).astype(np.float32)
    q = np.where(ok, 4.0 * det / (safe * safe), 0.0).astype(np.float32)
    if unit != 1.0:
        w *= np.float32(unit**-2)
    return Foerstner(w, q)


def detect_corners(image: ArrayLike, sigma: float | ArrayLike = 1.0, *, q_min: float = 0.5,
                   w_min: float | None = None, min_distance: int = 3,
                   bank: ScaleBank | None = None, window_sigma: float | None = None,
                   mode: str = "nearest") -> Corners:
    """Foerstner corners: local maxima of ``w`` with ``q >= q_min`` and ``w > w_min``.

    Parameters
    ----------
    image, sigma, bank, window_sigma, mode
        As in :func:`foerstner`.
    q_min : float
        Minimum roundness in [0, 1].
    w_min : float, optional
        Minimum precision; by default ``W_MIN_MEDIAN_FACTOR`` (5) times the image's median
        ``w`` (zero on an image that is mostly flat, which keeps every round maximum).
    min_distance : int
        Minimum separation of corners in pixels (``skimage.feature.peak_local_max``).

    Returns
    -------
    Corners
        (x, y) = (column, row) positions with their ``w`` and ``q``, strongest first.

    See Also
    --------
    foerstner : the measures ``w`` and ``q`` at every pixel.
    skimage.feature.peak_local_max : the local-maximum search.

    Examples
    --------
    The four corners of a rectangle (rows 4-11, columns 3-13), found on its corner
    pixels:

    >>> img = np.zeros((16, 17)); img[4:12, 3:14] = 1
    >>> c = detect_corners(img, 1.0)
    >>> sorted(map(tuple, c.xy.tolist()))
    [(3, 4), (3, 11), (13, 4), (13, 11)]
    """
    q_min = positive(q_min, "q_min", allow_zero=True, maximum=1.0)
    min_distance = _integer(min_distance, "min_distance")
    if w_min is not None:
        w_min = positive(w_min, "w_min", allow_zero=True)
    f = foerstner(image, sigma, bank=bank, window_sigma=window_sigma, mode=mode)
    if w_min is None:
        w_min = W_MIN_MEDIAN_FACTOR * float(np.median(f.w))
    score = np.where((f.q >= q_min) & (f.w > w_min), f.w, 0.0)
    if not score.any():
        return Corners(np.empty((0, 2), np.intp), np.empty(0, np.float32),
                       np.empty(0, np.float32))
    rc = peak_local_max(score, min_distance=int(min_distance), threshold_abs=0.0,
                        exclude_border=False).astype(np.intp)
    return Corners(np.ascontiguousarray(rc[:, ::-1]), f.w[rc[:, 0], rc[:, 1]],
                   f.q[rc[:, 0], rc[:, 1]])
