"""Dense stereo on a rectified pair (paper section 3, after Matthies).

Laplacian-of-Gaussian images, SSD over a square window for every disparity, winner-take-all
for both images from the one cost pass, parabolic subpixel refinement, a left-right
consistency check, rejection of windows whose texture does not rise above the image noise
and of windows that straddle a depth step, and a 3x3 smoothing of the result.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import ArrayLike, NDArray

from rangescale._validate import as_image, positive
from rangescale.camera import StereoRig, _bool_array, _integer, _real_array, range_from_disparity

#: Bit pattern of float32 +inf: as uint32, every finite non-negative float is below it,
#: and every negative one (a running sum that rounded below zero) above it.
_INF_BITS = 0x7F800000


@dataclass(frozen=True)
class Disparity:
    """A left-image disparity map.

    Attributes
    ----------
    values : (H, W) ndarray of float32
        Subpixel disparity ``u_left - u_right`` in pixels; NaN where not ``valid``.
    valid : (H, W) ndarray of bool
    cost : (H, W) ndarray of float32
        The winning SSD per pixel (window mean of squared LoG differences); NaN where no
        disparity could be tried.
    reasons : dict of str to (H, W) ndarray of bool
        Why pixels were rejected (a pixel may have several): ``"margin"`` (the window
        around its match leaves the right image), ``"texture"`` (the window's LoG energy
        does not rise above the image noise, so the cost curve is flat), ``"lr_check"``,
        ``"boundary"`` (the minimum is at an end of the search range or the cost curve
        is not convex there, so no parabola), ``"discontinuity"`` (the window straddles
        a depth step).
    noise : float
        The estimated image noise (standard deviation, image units) behind ``texture``.
    """

    values: NDArray[np.float32]
    valid: NDArray[np.bool_]
    cost: NDArray[np.float32]
    reasons: dict[str, NDArray[np.bool_]]
    noise: float = 0.0

    @property
    def coverage(self) -> float:
        """Fraction of pixels with a valid disparity."""
        return float(self.valid.mean())


@dataclass(frozen=True)
class StereoMetrics:
    """Quality of a disparity map against ground truth (see :func:`stereo_metrics`).

    Attributes
    ----------
    bad1, bad2 : float
        Fraction of valid estimates (where the truth is defined) off by more than 1 and
        2 px.
    mae, rmse : float
        Mean absolute and root-mean-square error in px (NaN when nothing is valid).
    coverage : float
        Fraction of ground-truth-valid pixels with a valid estimate.
    range_rel_error : float or None
        Median ``|R - R_gt| / R_gt`` after hole filling, when asked for.
    """

    bad1: float
    bad2: float
    mae: float
    rmse: float
    coverage: float
    range_rel_error: float | None = None

    def as_dict(self) -> dict[str, float]:
        """The figures as a dict (``range_rel_error`` only when it was computed)."""
        return {k: v for k, v in asdict(self).items() if v is not None}


def _check_pair(left: ArrayLike, right: ArrayLike) -> tuple[NDArray, NDArray]:
    la, ra = np.asarray(left), np.asarray(right)
    for name, a in (("left", la), ("right", ra)):
        if a.dtype.kind not in "buif" or a.ndim not in (2, 3):
            as_image(a, name)  # raises the TypeError / ValueError that names it
    if la.ndim != ra.ndim:
        raise ValueError(f"`left` and `right` must both be grey (2-D) or both colour, got "
                         f"{la.ndim}-D and {ra.ndim}-D")
    if la.shape != ra.shape:
        raise ValueError(f"`left` and `right` must have the same shape, got {la.shape} and "
                         f"{ra.shape}")
    if la.ndim == 3:
        raise ValueError(f"stereo_match takes grey images; convert the colour pair "
                         f"(shape {la.shape}) to grey first")
    return as_image(la, "left"), as_image(ra, "right")


def _log(image: NDArray[np.float32], sigma: float) -> NDArray[np.float32]:
    smoothed = cv2.GaussianBlur(image, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    return cv2.Laplacian(smoothed, cv2.CV_32F, ksize=1, borderType=cv2.BORDER_REPLICATE)


def _noise_sd(image: NDArray[np.float32]) -> float:
    """Robust sd of white noise in ``image``: the median absolute finest-scale diagonal
    Haar coefficient over 0.6745 (Donoho's estimator; image structure barely reaches that
    band, so texture does not count as noise)."""
    h, w = (s - s % 2 for s in image.shape)
    if h == 0 or w == 0:
        return 0.0
    x = image[:h, :w]
    hh = (x[0::2, 0::2] - x[0::2, 1::2] - x[1::2, 0::2] + x[1::2, 1::2]) / 2
    return float(np.median(np.abs(hh)) / 0.6745)


def _log_gain(sigma: float) -> float:
    """Sum of squares of the LoG filter's kernel: the LoG energy of unit white noise."""
    n = 2 * int(np.ceil(4 * sigma)) + 7
    delta = np.zeros((n, n), np.float32)
    delta[n // 2, n // 2] = 1
    return float(np.sum(_log(delta, sigma).astype(np.float64) ** 2))


def stereo_match(left: ArrayLike, right: ArrayLike, max_disparity: int, *, window: int = 7,
                 log_sigma: float = 1.0, min_disparity: int = 0, lr_tolerance: float = 1.0,
                 texture_threshold: float = 0.0, discontinuity: float = 3.0,
                 smooth: bool = True) -> Disparity:
    """Disparity of a rectified grey pair by SSD matching of LoG images.

    Parameters
    ----------
    left, right : (H, W) array_like
        Rectified grey images (see :func:`rangescale._validate.as_image` for dtypes); a
        scene point at ``u`` in the left image is at ``u - d`` in the right one.
    max_disparity : int
        Largest disparity searched, ``0 < max_disparity < W``.
    window : int
        Side of the square SSD window; odd, ``3 <= window <= min(H, W)``.
    log_sigma : float
        Scale of the Gaussian in the Laplacian-of-Gaussian prefilter,
        ``0 < log_sigma <= min(H, W)``.
    min_disparity : int
        Smallest disparity searched, ``0 <= min_disparity < max_disparity``.
    lr_tolerance : float
        Largest allowed ``|d_left(u) - d_right(u - d_left(u))|`` in pixels, ``>= 0``.
    texture_threshold : float
        A window is textured when its LoG energy exceeds ``1 + texture_threshold`` times
        what the image noise alone would give (the noise sd is estimated from the left
        image, see Notes); below that the cost curve is flat and the pixel is invalid,
        not guessed. ``>= 0``.
    discontinuity : float
        Pixels whose window holds winners of textured windows more than this many px
        apart sit on
        a depth discontinuity, where window matching fattens the nearer surface; they are
        invalid. (A ground plane seen by the default rig changes by about 1.4 px over a
        7-row window, well inside the default 3 px.) ``> 0``.
    smooth : bool
        Apply the 3x3 smoothing (see Notes); a bool, not any truthy value.

    Returns
    -------
    Disparity

    Raises
    ------
    ValueError
        On images of different shapes, colour or non-finite images, or an argument out of
        range; ``TypeError`` on an argument of the wrong type (``max_disparity="128"``).

    Notes
    -----
    For each ``d`` the cost is ``S_d = box_w((L(u) - R(u - d))**2)``. One pass over the
    rows keeps, per image row, the window's vertical sums for every disparity (a running
    sum over a ring of the last ``window`` rows) and filters them horizontally; the
    winner of both images comes from that one (D, W) slice of costs (the right image's
    pixel ``x`` sees the costs ``S_d(x + d)``), with the disparity packed into the low
    bits of the float's bit pattern so that one unsigned integer minimum gives value and
    index (costs keep ``23 - max(8, log2 D)`` mantissa bits, a relative error of at
    most 2**-15 for D <= 256; a running sum that rounds below zero sorts last). The costs
    at ``d - 1`` and ``d + 1`` of the winner give the subpixel parabola
    ``d* = d + (S- - S+) / (2 (S- - 2 S0 + S+))``. Memory is about ``window + 2`` slices
    of (D, W) float32, whatever the image height.

    The texture test compares the window mean of ``LoG(left)**2`` with the energy the
    noise alone would give, ``sigma_n**2 * sum(k**2)`` (k the LoG kernel), sigma_n from
    the median absolute diagonal Haar coefficient: a threshold relative to the image's
    noise, so it keeps weak but real texture on a clean image and rejects noise-only
    windows on a noisy one; by default a window must carry more energy than noise alone
    would. The discontinuity test looks only at the winners of textured windows.

    The 3x3 smoothing is a mean over the valid neighbours whose disparity is within 1 px
    of the centre's: it averages the subpixel noise, which is what the scale map ``K / R``
    needs (a 3x3 median would leave most of it); it never drags invalid pixels in, and it
    does not invent in-between disparities across a depth discontinuity, as a plain mean
    would.

    References
    ----------
    .. [1] L. Matthies, "Stereo vision for planetary rovers: stochastic modeling to near
           real-time implementation", IJCV 8(1), 1992. :DOI:`10.1007/BF00126401`
    """
    lf, rf = _check_pair(left, right)
    h, w = lf.shape
    d_hi = _integer(max_disparity, "max_disparity", maximum=w - 1)
    d_lo = _integer(min_disparity, "min_disparity", allow_zero=True)
    if d_lo >= d_hi:
        raise ValueError(f"`min_disparity` must be below `max_disparity`={d_hi}, got {d_lo}")
    win = _integer(window, "window", maximum=min(h, w))
    if win < 3 or win % 2 == 0:
        raise ValueError(f"`window` must be an odd integer >= 3, got {window!r}")
    # A prefilter wider than the image is meaningless, and its kernel (and the one
    # behind the noise gain) would grow without bound.
    log_sigma = positive(log_sigma, "log_sigma", maximum=min(h, w))
    lr_tolerance = positive(lr_tolerance, "lr_tolerance", allow_zero=True)
    texture_threshold = positive(texture_threshold, "texture_threshold", allow_zero=True)
    discontinuity = positive(discontinuity, "discontinuity")
    if not isinstance(smooth, bool | np.bool_):
        raise TypeError(f"`smooth` must be a bool, got {smooth!r} ({type(smooth).__name__})")

    L, R = _log(lf, log_sigma), _log(rf, log_sigma)
    packed_l, packed_r, s_minus, s_plus = _match(L, R, d_lo, d_hi, win)
    low = (1 << _index_bits(d_hi - d_lo + 1)) - 1
    found = packed_l < _INF_BITS
    best_d = np.where(found, d_lo + (packed_l & low).astype(np.int64), -1)
    # Where nothing was found the bit patterns are NaNs, some signalling: mask them first.
    best = np.where(found, (packed_l & np.uint32(~low & 0xFFFFFFFF)).view(np.float32),
                    np.float32(np.nan))
    s_minus = np.where(s_minus.view(np.uint32) < _INF_BITS, s_minus, np.float32(np.inf))
    s_plus = np.where(s_plus.view(np.uint32) < _INF_BITS, s_plus, np.float32(np.inf))
    best_rd = np.where(packed_r < _INF_BITS, d_lo + (packed_r & low).astype(np.int64), -1)

    interior = found & (best_d > d_lo) & (best_d < d_hi) & (s_minus < np.inf) & \
        (s_plus < np.inf)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        curvature = s_minus - 2 * best + s_plus
        ok = interior & (curvature > 0)
        offset = np.where(ok, (s_minus - s_plus) / (2 * np.where(ok, curvature, 1)), 0)
    disp = best_d.astype(np.float32) + np.clip(offset, -0.5, 0.5).astype(np.float32)

    # Left-right check: follow the left disparity into the right image and back.
    cols = np.arange(w)[None, :]
    target = np.clip(cols - np.rint(np.where(found, disp, 0)).astype(np.int64), 0, w - 1)
    d_back = np.take_along_axis(best_rd, target, axis=1).astype(np.float32)
    lr_ok = found & (d_back >= 0) & (np.abs(disp - d_back) <= lr_tolerance + 0.5)

    noise = _noise_sd(lf)
    ksize = (win, win)
    energy = cv2.boxFilter(L * L, cv2.CV_32F, ksize, borderType=cv2.BORDER_REPLICATE)
    # A floor for noiseless images, where the noise estimate is 0: exactly flat windows
    # (LoG energy at rounding level) still fail.
    floor = max((1 + texture_threshold) * noise**2 * _log_gain(log_sigma),
                1e-6 * float(np.mean(energy)))
    texture_ok = energy > floor
    # The SSD window around u - d leaves the right image: the cost there is not a match.
    margin = ~found | (cols - best_d < win // 2)
    # Near a depth discontinuity the window straddles two surfaces and the nearer one
    # wins on both sides ("fattening"), consistently in both images, so the left-right
    # check cannot see it: reject pixels whose window holds winners that differ by more
    # than `discontinuity` px. The winners of textured windows count, consistent or not:
    # next to an occluded band (textured, inconsistent) the fattened winners are the
    # consistent ones. The random winners of untextured windows do not count, or every
    # textured pixel near a flat patch would go with them.
    kernel = np.ones(ksize, np.uint8)
    textured = found & texture_ok
    hi = cv2.dilate(np.where(textured, best_d, d_lo - 1).astype(np.float32), kernel)
    lo = cv2.erode(np.where(textured, best_d, d_hi + 1).astype(np.float32), kernel)
    smooth_ok = ~textured | (hi - lo <= discontinuity)
    valid = ok & lr_ok & textured & smooth_ok & ~margin
    reasons = {"margin": margin, "texture": ~texture_ok, "lr_check": found & ~lr_ok,
               "boundary": found & ~ok, "discontinuity": ~smooth_ok}
    if smooth:
        disp = _valid_mean3(disp, valid)
    values = np.where(valid, disp, np.nan).astype(np.float32)
    cost = (best / np.float32(win * win)).astype(np.float32)
    return Disparity(values, valid, cost, reasons, noise)


def _index_bits(n: int) -> int:
    """Low mantissa bits that carry the disparity index (at least 8: ties of costs equal
    to 2**-15 relative then go to the smaller disparity)."""
    return max(8, (n - 1).bit_length())


def _match(L: NDArray[np.float32], R: NDArray[np.float32], d_lo: int, d_hi: int,
           win: int) -> tuple[NDArray[np.uint32], NDArray[np.uint32], NDArray, NDArray]:
    """Winner-take-all for both images.

    Returns the packed winning costs of the left and right images (uint32 views of the
    window SSD with the disparity index ``d - d_lo`` in the low bits; ``>= _INF_BITS``
    where no disparity could be tried) and the left winner's window SSD at ``d - 1`` and
    ``d + 1`` (float32, inf or NaN where undefined).
    """
    h, w = L.shape
    n_d = d_hi - d_lo + 1
    bits = _index_bits(n_d)
    # Slice k of the cost block holds disparity d = d_hi - k, so that the right image's
    # samples R(u - d) for all d are one overlapping view of a left-padded row.
    d_of_k = (d_hi - np.arange(n_d, dtype=np.int32))[:, None]
    # OR-ed into the costs: the index, and +inf's exponent where u < d (no match there).
    orp = np.where(np.arange(w)[None, :] < d_of_k, _INF_BITS, 0).astype(np.uint32)
    orp |= (d_of_k - d_lo).astype(np.uint32)
    r_pad = np.pad(R, ((0, 0), (d_hi, 0)), mode="edge")
    # One thread: on a shared two-core machine a second thread that restarts the running
    # sums and competes for the cache measured slower (1.6x SGBM against 1.2x).
    return _match_rows(L, r_pad, 0, h, d_lo, d_hi, win, bits, orp)


def _match_rows(L, r_pad, i0, i1, d_lo, d_hi, win, bits, orp):
    """:func:`_match` for output rows ``i0:i1`` (see there)."""
    h, w = L.shape
    n_d = d_hi - d_lo + 1
    half = win // 2
    mask = np.uint32(0xFFFFFFFF ^ ((1 << bits) - 1))
    ring = np.empty((win, n_d, w), np.float32)  # squared differences of the last rows
    vsum = np.empty((n_d, w), np.float32)
    # The cost slice and one row of +inf after it, for the right image's diagonal view.
    buf = np.full((n_d + 1, w), np.inf, np.float32)
    cost = buf[:n_d]
    cost_i = cost.view(np.uint32)
    flat = buf.view(np.uint32).reshape(-1)
    # Right pixel x at disparity d is left pixel x + d: slice k, column x + d_hi - k.
    right_view = as_strided(flat[d_hi:], shape=(n_d, w), strides=((w - 1) * 4, 4))
    kernel = np.ones((1, win), np.float32)
    n = i1 - i0
    out_l = np.empty((n, w), np.uint32)
    out_r = np.empty((n, w), np.uint32)
    s_minus = np.empty((n, w), np.uint32)
    s_plus = np.empty((n, w), np.uint32)
    cols = np.arange(w)
    low = (1 << bits) - 1
    # shifted[j, k, u] = R(j, u - d) for d = d_hi - k: one overlapping view of the padding.
    shifted = as_strided(r_pad, shape=(h, n_d, w), strides=(r_pad.strides[0], 4, 4))

    def squared_diff(j: int, out: NDArray[np.float32]) -> None:
        j = min(max(j, 0), h - 1)  # rows past the border repeat it
        np.subtract(L[j], shifted[j], out=out)
        np.multiply(out, out, out=out)

    for j in range(i0 - half, i0 + half + 1):
        squared_diff(j, ring[j % win])
    np.sum(ring, axis=0, out=vsum)
    for i in range(i0, i1):
        if i > i0:
            slot = (i + half) % win  # held row i - half - 1, now gets row i + half
            np.subtract(vsum, ring[slot], out=vsum)
            squared_diff(i + half, ring[slot])
            if (i - i0) % 32 == 0:  # re-add from scratch: no drift of the running sum
                np.sum(ring, axis=0, out=vsum)
            else:
                np.add(vsum, ring[slot], out=vsum)
        cv2.filter2D(vsum, -1, kernel, dst=cost, borderType=cv2.BORDER_REPLICATE)
        np.bitwise_and(cost_i, mask, out=cost_i)
        np.bitwise_or(cost_i, orp, out=cost_i)
        r = i - i0
        np.minimum.reduce(cost_i, axis=0, out=out_l[r])
        np.minimum.reduce(right_view, axis=0, out=out_r[r])
        # The diagonal view wraps for the last column; its only candidate is d = 0.
        out_r[r, -1] = cost_i[n_d - 1, -1] if d_lo == 0 else _INF_BITS
        k = (d_hi - d_lo) - (out_l[r] & low).astype(np.intp)
        s_minus[r] = cost_i[np.minimum(k + 1, n_d - 1), cols] & mask  # d - 1: slice k + 1
        s_plus[r] = cost_i[np.maximum(k - 1, 0), cols] & mask
    return out_l, out_r, s_minus.view(np.float32), s_plus.view(np.float32)


def _valid_mean3(values: NDArray[np.float32], valid: NDArray[np.bool_], *,
                 tolerance: float = 1.0) -> NDArray[np.float32]:
    """3x3 mean over the valid neighbours within ``tolerance`` px of the centre pixel.

    Averaging only neighbours on the same surface reduces subpixel noise without
    inventing in-between disparities across a depth discontinuity. Invalid pixels keep
    their value.
    """
    h, w = values.shape
    v = np.where(valid, values, 0).astype(np.float32)
    # Invalid pixels and the border sit far from every disparity, so they never count.
    far = np.float32(1e9)
    padded = cv2.copyMakeBorder(np.where(valid, v, far).astype(np.float32), 1, 1, 1, 1,
                                cv2.BORDER_CONSTANT, value=float(far))
    num = v.copy()
    den = np.ones((h, w), np.float32)
    ones = np.ones((h, w), np.float32)
    for dr in range(3):
        for dc in range(3):
            if dr == dc == 1:
                continue
            nb = padded[dr:dr + h, dc:dc + w]
            same = cv2.compare(cv2.absdiff(nb, v), tolerance, cv2.CMP_LE)
            cv2.add(num, nb, dst=num, mask=same)
            cv2.add(den, ones, dst=den, mask=same)
    return np.where(valid, num / den, values).astype(np.float32)


def stereo_metrics(disparity: ArrayLike, gt_disparity: ArrayLike, gt_valid: ArrayLike, *,
                   valid: ArrayLike | None = None, rig: StereoRig | None = None,
                   filled_range: ArrayLike | None = None) -> StereoMetrics:
    """Quality of a disparity map against ground truth.

    Parameters
    ----------
    disparity : (H, W) array_like
        Estimated disparity; NaN marks invalid pixels (or pass ``valid``).
    gt_disparity, gt_valid : (H, W) array_like
        True disparity and where it is defined.
    valid : (H, W) array_like of bool, optional
        Estimated validity; default ``isfinite(disparity)``.
    rig : StereoRig, optional
        With ``filled_range``: to compute the true range from ``gt_disparity``.
    filled_range : (H, W) array_like, optional
        Range after hole filling; gives ``range_rel_error`` (median of ``|R - R_gt| / R_gt``
        over every ground-truth-valid pixel, filled holes included).

    Returns
    -------
    StereoMetrics
        ``bad1``, ``bad2``, ``mae``, ``rmse``, ``coverage`` and, when asked,
        ``range_rel_error``; ``.as_dict()`` gives them as a dict.
    """
    d = _real_array(disparity, "disparity")
    gt = _real_array(gt_disparity, "gt_disparity")
    gv = _bool_array(gt_valid, "gt_valid")
    if d.shape != gt.shape or gv.shape != gt.shape:
        raise ValueError(f"shapes differ: disparity {d.shape}, gt_disparity {gt.shape}, "
                         f"gt_valid {gv.shape}")
    v = np.isfinite(d) if valid is None else _bool_array(valid, "valid")
    if v.shape != gt.shape:
        raise ValueError(f"`valid` must have shape {gt.shape}, got {v.shape}")
    both = v & gv & np.isfinite(gt) & np.isfinite(d)
    err = np.abs(d[both] - gt[both])
    n = max(err.size, 1)
    rel = None
    if filled_range is not None:
        if rig is None:
            raise ValueError("`rig` is needed with `filled_range`")
        if not isinstance(rig, StereoRig):
            raise TypeError(f"`rig` must be a StereoRig, got {type(rig).__name__}")
        r_gt = range_from_disparity(gt, rig)
        r = _real_array(filled_range, "filled_range")
        if r.shape != gt.shape:
            raise ValueError(f"`filled_range` must have shape {gt.shape}, got {r.shape}")
        ok = gv & np.isfinite(r_gt) & np.isfinite(r)
        rel = float(np.median(np.abs(r[ok] - r_gt[ok]) / r_gt[ok])) if ok.any() else float(
            "nan")
    return StereoMetrics(
        bad1=float(np.count_nonzero(err > 1) / n),
        bad2=float(np.count_nonzero(err > 2) / n),
        mae=float(err.mean()) if err.size else float("nan"),
        rmse=float(np.sqrt(np.mean(err**2))) if err.size else float("nan"),
        coverage=float(np.count_nonzero(both) / max(np.count_nonzero(gv), 1)),
        range_rel_error=rel,
    )
