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

import math
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rangescale._validate import as_image, as_sigma, border_code

#: Gaussian kernels are cut at this many standard deviations (scipy's default).
TRUNCATE = 4.0


@dataclass(frozen=True)
class ScaleBank:
    """Discrete Gaussian scales ``sigma0 * ratio**n`` for ``n = 0 .. levels-1``.

    Parameters
    ----------
    sigma0 : float
        The smallest scale, in pixels.
    levels : int
        Number of scales, at least 3 (the parabola needs three).
    ratio : float
        Ratio between neighbouring scales, greater than 1. The paper uses 2.

    Examples
    --------
    >>> ScaleBank().sigmas
    (1.0, 2.0, 4.0)
    """

    sigma0: float = 1.0
    levels: int = 3
    ratio: float = 2.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.sigma0) and self.sigma0 > 0):
            raise ValueError(f"`sigma0` must be positive, got {self.sigma0!r}")
        if int(self.levels) != self.levels or self.levels < 3:
            raise ValueError(f"`levels` must be an integer >= 3, got {self.levels!r}")
        if not (np.isfinite(self.ratio) and self.ratio > 1):
            raise ValueError(f"`ratio` must be greater than 1, got {self.ratio!r}")

    @property
    def sigmas(self) -> tuple[float, ...]:
        """The bank's scales, smallest first."""
        return tuple(float(self.sigma0 * self.ratio**n) for n in range(self.levels))

    @property
    def sigma_min(self) -> float:
        return self.sigmas[0]

    @property
    def sigma_max(self) -> float:
        return self.sigmas[-1]

    def clamp(self, sigma: ArrayLike) -> tuple[NDArray[np.float32], int, int]:
        """Clamp ``sigma`` to ``[sigma_min, sigma_max]``.

        Returns
        -------
        clamped : ndarray of float32
        n_below, n_above : int
            How many values were raised to ``sigma_min`` and lowered to ``sigma_max``.
        """
        s = np.asarray(sigma, dtype=np.float32)
        lo, hi = np.float32(self.sigma_min), np.float32(self.sigma_max)
        n_below = int(np.count_nonzero(s < lo))
        n_above = int(np.count_nonzero(s > hi))
        return np.clip(s, lo, hi), n_below, n_above

    def level_weights(self, sigma: ArrayLike) -> NDArray[np.float32]:
        """Per-level interpolation weights for a scale map, shape ``(levels, H, W)``.

        ``sum_n weights[n] * F[n]`` is the parabolic interpolation of responses ``F[n]``
        computed at ``sigmas[n]``. ``sigma`` is clamped to the bank first. At a bank scale
        the weights are exactly one-hot, so the result equals that scale's response.
        """
        s, _, _ = self.clamp(sigma)
        zf = np.log(s / np.float32(self.sigma0)) / np.float32(math.log(self.ratio))
        snapped = np.rint(zf)
        zf = np.where(np.abs(zf - snapped) < 1e-5, snapped, zf)  # exact at bank scales
        k = np.clip(snapped, 1, self.levels - 2)
        z = zf - k
        lagrange = (0.5 * z * (z - 1), 1 - z * z, 0.5 * z * (z + 1))  # levels k-1, k, k+1
        weights = np.zeros((self.levels, *s.shape), dtype=np.float32)
        if self.levels == 3:  # k is 1 everywhere
            for n in range(3):
                weights[n] = lagrange[n]
            return weights
        for n in range(self.levels):
            for offset, w in zip((-1, 0, 1), lagrange, strict=True):
                weights[n] += np.where(k + offset == n, w, np.float32(0))
        return weights

class ScaleMap(NamedTuple):
    """A per-pixel scale map with its book-keeping.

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


def scale_from_range(range_m: ArrayLike, K: float, *, bank: ScaleBank | None = None) -> ScaleMap:
    """Scale map ``sigma = K / R`` from a range map, clamped to the bank.

    Parameters
    ----------
    range_m : (H, W) array_like
        Range along each pixel's ray in metres. NaN, infinite or non-positive values are
        invalid pixels; they receive the bank's largest scale (smooth most where range is
        unknown) and are flagged in ``valid``.
    K : float
        Scale constant in pixel-metres: a feature of world size ``s`` metres seen by a
        camera of focal length ``fx`` pixels gives ``K = fx * s``.
    bank : ScaleBank, optional
        The bank to clamp to; ``ScaleBank()`` (1, 2, 4) by default.

    Returns
    -------
    ScaleMap

    Raises
    ------
    ValueError
        If ``K`` is not positive, ``range_m`` is not 2-D, or no pixel has a valid range.
    """
    bank = bank or ScaleBank()
    if not (np.isfinite(K) and K > 0):
        raise ValueError(f"`K` must be positive, got {K!r}")
    r = np.asarray(range_m, dtype=np.float64)
    if r.ndim != 2 or r.size == 0:
        raise ValueError(f"`range_m` must be a non-empty 2-D array, got shape {r.shape}")
    valid = np.isfinite(r) & (r > 0)
    if not valid.any():
        raise ValueError("`range_m` has no valid pixel (all NaN, infinite or non-positive)")
    with np.errstate(divide="ignore", invalid="ignore"):
        raw = np.where(valid, K / np.where(valid, r, 1.0), bank.sigma_max)
    sigma, n_below, n_above = bank.clamp(raw)
    return ScaleMap(sigma, valid, n_below, n_above)


# --- filtering --------------------------------------------------------------------------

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
    """
    radius = max(1, int(TRUNCATE * sigma + 0.5))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    dg = x * g
    dg *= 1.0 / (sigma * math.sqrt(2 * math.pi) * dg[x > 0].sum())
    return g.astype(np.float32), dg.astype(np.float32)


def ramp_derivative_kernel(sigma: float) -> NDArray[np.float32]:
    """The derivative kernel of :func:`gaussian_kernels` scaled to unit ramp slope
    (``sum_i i k[i] = 1``), as scipy's is: right for smooth (already blurred) signals."""
    _, dg = gaussian_kernels(sigma)
    x = np.arange(dg.size, dtype=np.float64) - dg.size // 2
    return (dg / np.sum(x * dg)).astype(np.float32)




def filter_at(image: NDArray[np.float32], sigma: float, kind: str,
              border: int = cv2.BORDER_REPLICATE) -> NDArray[np.float32]:
    """One Gaussian response at a constant scale: ``"smooth"``, ``"dx"`` (along columns),
    ``"dy"`` (along rows), or ``"dx_ramp"`` / ``"dy_ramp"`` with unit-slope derivative
    kernels. ``image`` must already be float32."""
    g, dg = gaussian_kernels(sigma)
    if kind.endswith("_ramp"):
        dg = ramp_derivative_kernel(sigma)
        kind = kind[:2]
    kx, ky = {"smooth": (g, g), "dx": (dg, g), "dy": (g, dg)}[kind]
    return cv2.sepFilter2D(image, cv2.CV_32F, kx, ky, borderType=border)


def bank_responses(image: NDArray[np.float32], sigma: float | NDArray[np.float32],
                   kinds: tuple[str, ...], bank: ScaleBank, border: int, *,
                   normalized: bool = False,
                   ) -> tuple[list[NDArray[np.float32]], NDArray[np.float32] | float]:
    """Responses of ``kinds`` at a constant or per-pixel scale.

    A float ``sigma`` is filtered exactly at that scale, without the bank. An array is
    clamped to the bank and each response interpolated from the bank levels it needs
    (levels whose weight is zero everywhere are not computed).

    With ``normalized`` each response is multiplied by its scale. For a per-pixel scale the
    normalised level responses ``sigma_n F_n`` are interpolated, rather than ``F_n`` being
    interpolated and multiplied by ``sigma(x, y)`` afterwards: the two agree at bank scales,
    but ``sigma F`` varies less with scale (a step's is constant), so the parabola fits it
    better (on ``skimage.data.camera`` at ratio 2: 8.2% worst-case error against 10.8%).

    Returns the responses, in the order of ``kinds``, and the (clamped) sigma used.
    """
    if np.ndim(sigma) == 0:
        gain = float(sigma) if normalized else 1.0
        out = [filter_at(image, float(sigma), k, border) for k in kinds]
        if normalized:
            for r in out:
                r *= np.float32(gain)
        return out, float(sigma)
    weights = bank.level_weights(sigma)
    out = [np.zeros(image.shape, np.float32) for _ in kinds]
    for n, s_n in enumerate(bank.sigmas):
        w = weights[n] * np.float32(s_n) if normalized else weights[n]
        if not w.any():
            continue
        for acc, kind in zip(out, kinds, strict=True):
            acc += w * filter_at(image, s_n, kind, border)
    return out, bank.clamp(sigma)[0]


def smooth(image: ArrayLike, sigma: float | ArrayLike = 1.0, *, bank: ScaleBank | None = None,
           mode: str = "nearest") -> NDArray[np.float32]:
    """Gaussian smoothing at a constant or per-pixel scale.

    Parameters
    ----------
    image : (H, W) array_like
        Grey image; integers are scaled to [0, 1].
    sigma : float or (H, W) array_like
        Scale in pixels. A float filters exactly at that scale; an array is clamped to the
        bank and interpolated from it (paper eq. for ``F(x, y)``).
    bank : ScaleBank, optional
        Discrete scales for a per-pixel ``sigma``; ``ScaleBank()`` (1, 2, 4) by default.
    mode : {"nearest", "reflect", "mirror", "constant"}
        How the image is extended past its border.

    Returns
    -------
    smoothed : (H, W) ndarray of float32

    Examples
    --------
    >>> img = np.zeros((9, 9)); img[4, 4] = 1
    >>> bool(np.isclose(smooth(img, 1.0).sum(), 1.0))
    True
    """
    img = as_image(image)
    sig = as_sigma(sigma, img.shape)
    (out,), _ = bank_responses(img, sig, ("smooth",), bank or ScaleBank(), border_code(mode))
    return out


class Gradient(NamedTuple):
    """Gaussian-derivative responses: ``x`` along columns, ``y`` along rows, and the
    (clamped) scale used."""

    x: NDArray[np.float32]
    y: NDArray[np.float32]
    sigma: float | NDArray[np.float32]


def gaussian_gradient(image: ArrayLike, sigma: float | ArrayLike = 1.0, *,
                      bank: ScaleBank | None = None, normalized: bool = True,
                      mode: str = "nearest") -> Gradient:
    """Gaussian-derivative responses at a constant or per-pixel scale.

    Parameters
    ----------
    image : (H, W) array_like
    sigma : float or (H, W) array_like
        As in :func:`smooth`.
    bank : ScaleBank, optional
    normalized : bool
        Multiply by ``sigma(x, y)``. A step edge of height ``h`` then responds with
        ``h / sqrt(2 pi)`` at every scale, so magnitudes are comparable across the image.
        For a per-pixel scale the normalised bank responses are what is interpolated
        (see :func:`bank_responses`).
    mode : str
        Border handling, as in :func:`smooth`.

    Returns
    -------
    Gradient
        ``x`` = dI/dcol and ``y`` = dI/drow, each (H, W) float32, and the sigma used.
    """
    img = as_image(image)
    sig = as_sigma(sigma, img.shape)
    (gx, gy), used = bank_responses(img, sig, ("dx", "dy"), bank or ScaleBank(),
                                    border_code(mode), normalized=normalized)
    return Gradient(gx, gy, used)
