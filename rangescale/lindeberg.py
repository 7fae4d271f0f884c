"""Lindeberg's automatic scale selection for edges: the range-free baseline."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rangescale import _kernels as _compiled
from rangescale._validate import as_image, border_code, positive
from rangescale.scale import ScaleBank, _filter_levels, _kernels, as_bank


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
    sigma, _ = _select(as_image(image), bank, gamma, border_code(mode))
    return sigma


def _select(img: NDArray[np.float32], bank: ScaleBank, gamma: float, border: int,
            ) -> tuple[NDArray[np.float32], tuple[NDArray[np.float32], NDArray[np.int64]]]:
    """:func:`lindeberg_scale` on checked arguments, and the bank's ``dx``, ``dy`` level
    responses on every row it computed them from (a workspace stack and its slots, as
    :func:`rangescale.scale._filter_levels` returns them), for the edges that follow."""
    need = np.ones((bank.levels, img.shape[0]), bool)
    stack, slot = _filter_levels(img, need, ("dx", "dy"), bank, border)
    coef = np.empty(bank.levels, np.float32)
    for n, s in enumerate(bank.sigmas):
        # Unit-slope derivatives: the measured structure is blurred, and the theory's
        # t**gamma |grad L|**2 assumes derivatives exact on smooth signals. The bank's
        # kernels answer a step exactly; times 1 / sum(i k[i]) they have unit slope.
        _, dg = _kernels(s)
        slope = math.fsum(i * float(k) for i, k in enumerate(dg.tolist(), -(dg.size // 2)))
        coef[n] = s ** (2 * gamma) / (slope * slope)
    sigma = np.empty(img.shape, np.float32)
    _compiled.lindeberg_select(stack, slot, coef, bank.sigma0, math.log(bank.ratio),
                               np.float32(bank.sigma_min), np.float32(bank.sigma_max), sigma)
    return sigma, (stack, slot)
