"""Lindeberg's automatic scale selection for edges: the range-free baseline."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rangescale import _kernels as _compiled
from rangescale._validate import as_image, border_code, positive
from rangescale.scale import ScaleBank, as_bank, filter_at


def lindeberg_scale(image: ArrayLike, *, bank: ScaleBank | None = None, gamma: float = 0.5,
                    mode: str = "nearest") -> NDArray[np.float32]:
    """Per-pixel scale maximising the gamma-normalised gradient strength.

    Parameters
    ----------
    image : (H, W) array_like
    bank : ScaleBank, optional
        The scales searched; ``ScaleBank()`` (1, 2, 4) by default. Its bounds (0.3 to
        1024 px) are the bounds of the selected scale.
    gamma : float in [0, 1]
        Normalisation exponent; 1/2 selects, at a step blurred by ``t0``, the scale
        ``t = t0`` exactly. Lindeberg's theory uses ``gamma <= 1`` (1 for blobs, 3/4 for
        ridges, 1/2 for edges); above 1 the normalised strength grows with scale at any
        structure and the largest scale always wins.
    mode : str
        Border handling, as in :func:`rangescale.smooth`.

    Returns
    -------
    sigma : (H, W) ndarray of float32
        Selected scale, inside ``[bank.sigma_min, bank.sigma_max]``; feed it to
        :func:`rangescale.canny` as ``sigma``.

    Raises
    ------
    TypeError
        For a non-real image or ``gamma``, or a ``bank`` that is not a ScaleBank.
    ValueError
        For a wrong image shape, non-finite pixels, ``gamma`` outside [0, 1], or an
        unknown ``mode``.

    See Also
    --------
    rangescale.scale_from_range : the range-guided scale this baseline stands in for.

    Notes
    -----
    With ``t = sigma**2`` the strength is ``E = t**gamma * |grad L|**2``. Per pixel the
    bank level ``k`` with the largest ``E`` (kept one level from the ends) and its
    neighbours give the parabola vertex in ``z = log_ratio(sigma / sigma_k)``::

        z* = (E[k-1] - E[k+1]) / (2 (E[k-1] - 2 E[k] + E[k+1]))

    clipped to [-1, 1]; where the three values are not concave the best level is taken.
    The parabola does not extrapolate: a blur scale near the bank's ends selects the end.

    References
    ----------
    .. [1] T. Lindeberg, "Edge Detection and Ridge Detection with Automatic Scale
           Selection", IJCV 30(2), 1998. :DOI:`10.1023/A:1008097225773`

    Examples
    --------
    A step blurred by sigma 2 selects sigma 2 (within the parabola's accuracy) on it:

    >>> from scipy import ndimage as ndi
    >>> img = ndi.gaussian_filter(np.kron(np.ones((32, 1)), np.r_[np.zeros(24), np.ones(24)]), 2)
    >>> bool(abs(lindeberg_scale(img)[16, 23] - 2.0) < 0.3)
    True
    """
    bank = as_bank(bank)
    try:
        gamma = positive(gamma, "gamma", allow_zero=True, maximum=1.0)
    except ValueError:
        raise ValueError(f"`gamma` must be between 0 and 1, got {gamma!r}") from None
    img = as_image(image)
    border = border_code(mode)
    strength = np.empty((bank.levels, *img.shape), np.float32)
    for n, s in enumerate(bank.sigmas):
        # Unit-slope kernels: the measured structure is blurred, and the theory's
        # t**gamma |grad L|**2 assumes derivatives exact on smooth signals.
        gx, gy = filter_at(img, s, "dx_ramp", border), filter_at(img, s, "dy_ramp", border)
        strength[n] = np.float32(s ** (2 * gamma)) * (gx * gx + gy * gy)
    best = np.argmax(strength, axis=0)
    k = np.clip(best, 1, bank.levels - 2)
    take = np.take_along_axis
    e_m = take(strength, (k - 1)[None], 0)[0]
    e_0 = take(strength, k[None], 0)[0]
    e_p = take(strength, (k + 1)[None], 0)[0]
    curvature = e_m - 2 * e_0 + e_p
    concave = curvature < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(concave, (e_m - e_p) / (2 * np.where(concave, curvature, 1)), 0.0)
    z = np.where(concave, np.clip(z, -1.0, 1.0), best - k)
    sigma = np.empty(img.shape, np.float32)
    _compiled.exp_scale(np.ascontiguousarray(k + z, dtype=np.float64), bank.sigma0,
                        math.log(bank.ratio), sigma)
    return np.clip(sigma, np.float32(bank.sigma_min), np.float32(bank.sigma_max))
