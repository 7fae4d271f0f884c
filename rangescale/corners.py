"""Foerstner-Guelch corners at a constant or per-pixel scale (paper section 7)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from skimage.feature import peak_local_max

from rangescale._validate import as_image, as_sigma, border_code
from rangescale.scale import ScaleBank, filter_at

#: Default integration (window) scale as a multiple of the derivative scale.
WINDOW_RATIO = 1.0
#: Default ``w_min`` of :func:`detect_corners` as a multiple of the image's median ``w``.
W_MIN_MEDIAN_FACTOR = 5.0


def _structure_tensor(img: NDArray[np.float32], sigma: float, window: float,
                      border: int) -> tuple[NDArray, NDArray, NDArray]:
    gx = np.float32(sigma) * filter_at(img, sigma, "dx", border)
    gy = np.float32(sigma) * filter_at(img, sigma, "dy", border)
    return tuple(filter_at(p, window, "smooth", border)
                 for p in (gx * gx, gx * gy, gy * gy))


def foerstner(image: ArrayLike, sigma: float | ArrayLike = 1.0, *,
              bank: ScaleBank | None = None, window_sigma: float | None = None,
              mode: str = "nearest") -> tuple[NDArray[np.float32], NDArray[np.float32]]:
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
    w, q : (H, W) ndarrays of float32
        ``w = 2 det N / tr N`` (as in the paper; scikit-image's ``w`` is ``det / tr``) and
        ``q = 4 det N / tr(N)**2`` in [0, 1], with ``N`` the windowed matrix of products
        of the normalised derivatives ``sigma * dI/dx``, ``sigma * dI/dy``. Both are 0
        where ``tr N = 0``.

    Examples
    --------
    >>> img = np.zeros((10, 10)); img[2:8, 2:8] = 1
    >>> w, q = foerstner(img, 1.0)
    >>> bool(q.max() <= 1.0 + 1e-6)
    True
    """
    img = as_image(image)
    sig = as_sigma(sigma, img.shape)
    border = border_code(mode)
    if window_sigma is not None and not (np.isfinite(window_sigma) and window_sigma > 0):
        raise ValueError(f"`window_sigma` must be positive, got {window_sigma!r}")

    def window(s: float) -> float:
        return WINDOW_RATIO * s if window_sigma is None else float(window_sigma)

    if np.ndim(sig) == 0:
        nxx, nxy, nyy = _structure_tensor(img, float(sig), window(float(sig)), border)
    else:
        bank = bank or ScaleBank()
        weights = bank.level_weights(sig)
        nxx, nxy, nyy = (np.zeros(img.shape, np.float32) for _ in range(3))
        for n, s in enumerate(bank.sigmas):
            if not weights[n].any():
                continue
            for acc, part in zip((nxx, nxy, nyy), _structure_tensor(img, s, window(s), border),
                                 strict=True):
                acc += weights[n] * part
    det = nxx * nyy - nxy * nxy
    tr = nxx + nyy
    ok = tr > 1e-12
    safe = np.where(ok, tr, 1.0)
    w = np.where(ok, 2.0 * det / safe, 0.0).astype(np.float32)
    q = np.where(ok, np.clip(4.0 * det / (safe * safe), 0.0, 1.0), 0.0).astype(np.float32)
    return w, q


def detect_corners(image: ArrayLike, sigma: float | ArrayLike = 1.0, *, q_min: float = 0.5,
                   w_min: float | None = None, min_distance: int = 3,
                   bank: ScaleBank | None = None, window_sigma: float | None = None,
                   mode: str = "nearest") -> NDArray[np.intp]:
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
    corners : (N, 2) ndarray of intp
        (row, col) of each corner, strongest first.
    """
    if not 0.0 <= q_min <= 1.0:
        raise ValueError(f"`q_min` must be between 0 and 1, got {q_min!r}")
    if int(min_distance) != min_distance or min_distance < 1:
        raise ValueError(f"`min_distance` must be a positive integer, got {min_distance!r}")
    w, q = foerstner(image, sigma, bank=bank, window_sigma=window_sigma, mode=mode)
    if w_min is None:
        w_min = W_MIN_MEDIAN_FACTOR * float(np.median(w))
    elif not np.isfinite(w_min) or w_min < 0:
        raise ValueError(f"`w_min` must be non-negative, got {w_min!r}")
    score = np.where((q >= q_min) & (w > w_min), w, 0.0)
    if not score.any():
        return np.empty((0, 2), np.intp)
    return peak_local_max(score, min_distance=int(min_distance), threshold_abs=0.0,
                          exclude_border=False).astype(np.intp)
