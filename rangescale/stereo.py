"""Dense stereo on a rectified pair (paper section 3, after Matthies).

Laplacian-of-Gaussian images, SSD over a square window for every disparity, winner-take-all
for both images from the one cost pass, parabolic subpixel refinement, a left-right
consistency check, rejection of windows whose texture does not rise above the image noise
and of windows that straddle a depth step; then larger windows on the half-resolution pair
for the pixels so rejected, under guards against fattening, occlusion and the bias a
slanted surface gives a large window; and a 3x3 smoothing of the result.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from itertools import pairwise

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rangescale import _stereo_kernels as _kernels
from rangescale._validate import as_image, at_unit, check_bool, check_choice, positive
from rangescale.camera import StereoRig, _bool_array, _integer, _real_array, range_from_disparity
from rangescale.scale import laplacian_of_gaussian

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
        a depth step). These are the full-resolution window's: a pixel that a coarse
        window filled (``source >= 1``) is valid though flagged here.
    noise : float
        The estimated image noise (standard deviation, image units) behind ``texture``.
    source : (H, W) ndarray of int8
        Which matching gave the value: 0 the full-resolution window, ``k >= 1`` the
        ``k``-th of ``coarse_windows`` (see :func:`stereo_match`), -1 invalid. Empty
        (shape (0, 0)) when built without it.
    """

    values: NDArray[np.float32]
    valid: NDArray[np.bool_]
    cost: NDArray[np.float32]
    reasons: dict[str, NDArray[np.bool_]]
    noise: float = 0.0
    source: NDArray[np.int8] = field(default_factory=lambda: np.zeros((0, 0), np.int8))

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
        2 px; NaN when no estimate is valid where the truth is (nothing was evaluated).
    mae, rmse : float
        Mean absolute and root-mean-square error in px (NaN when nothing is valid).
    coverage : float
        Fraction of ground-truth-valid pixels with a valid estimate (NaN when the truth
        is defined nowhere).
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
    return laplacian_of_gaussian(image, sigma)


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


#: Coarse matching (see :func:`stereo_match`, Notes). A window of the half-resolution
#: pair counts as textured above this fraction of the noise-only LoG energy: averaged
#: over hundreds of pixels the noise energy hardly fluctuates, and the left-right and
#: discontinuity checks carry the rejection.
_COARSE_TEXTURE = 0.3
#: The full-resolution window at the coarse disparity matches when its mean squared LoG
#: difference is below this multiple of what the noise of two images gives.
_COARSE_MATCH = 2.0
#: ... and it straddles a depth step when more than this fraction of the textured
#: winners in it are more than ``discontinuity`` px away from its own.
_COARSE_FAR_FRACTION = 0.3
#: Blobs of fewer than this many full-resolution winners within 1 px of each other are
#: noise (random winners of weak texture), not surfaces, for the coarse guard.
_GUARD_SPECKLE = 200
#: A coarse winner is refused where the slant of the surface, with its texture off the
#: window's centre, biases it by more than this many px ...
_COARSE_BIAS = 0.5
#: ... or where its window reaches past the image border and the disparity changes by
#: more than this many px across the window's half-width.
_COARSE_BORDER_SLANT = 1.0
#: The slopes are measured over a box this many half-resolution window sides wide, in
#: full-resolution px (8: four coarse windows wide).
#: ``_COARSE_BIAS``, ``_COARSE_BORDER_SLANT`` and ``_SLOPE_WINDOWS`` were chosen on
#: development data by ``scripts/tune_stereo.py`` (record in ``harness/tuning/stereo``).
_SLOPE_WINDOWS = 8
#: Fewer same-surface differences than this in the box: the slope is taken as 0.
_SLOPE_MIN_COUNT = 30
#: Tile side of the slope sums (px).
_SLOPE_BLOCK = 4


@dataclass(frozen=True)
class _Match:
    """Winner-take-all of one window size with its per-pixel checks (all (H, W))."""

    disp: NDArray[np.float32]  # subpixel disparity (meaningless where not found)
    best_d: NDArray[np.int32]  # integer winner, -1 where nothing was tried
    best: NDArray[np.float32]  # winning window SSD (sum), NaN where nothing was tried
    found: NDArray[np.bool_]
    ok: NDArray[np.bool_]  # interior minimum with a convex parabola
    lr_ok: NDArray[np.bool_]
    margin: NDArray[np.bool_]
    energy: NDArray[np.float32]  # window mean of LoG(left)**2


def stereo_match(left: ArrayLike, right: ArrayLike, max_disparity: int, *, window: int = 7,
                 log_sigma: float = 1.0, min_disparity: int = 0, lr_tolerance: float = 1.0,
                 texture_threshold: float = 0.0, discontinuity: float = 3.0,
                 smooth: bool = True, coarse_windows: tuple[int, ...] = (15, 23),
                 coarse_guard: str = "span") -> Disparity:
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
    coarse_windows : tuple of int
        Windows (odd, ``>= 3``, in pixels of the half-resolution pair) of the coarse
        matchings that fill pixels the full-resolution window rejected (see Notes);
        ``()`` turns them off. A window larger than the half-resolution image is skipped.
    coarse_guard : {'span', 'texture'}
        Near depth steps: ``'span'`` refuses a coarse winner wherever the
        full-resolution winners around it span more than ``discontinuity + 1`` px (see
        Notes); ``'texture'`` waives that where the full-resolution window is textured,
        leaving the shifted-window test to catch fattening there. ``'texture'`` keeps
        more of a real image near its depth steps, at a higher error rate: on the
        development frames of rendered terrain coverage 0.875 -> 0.897 and bad-2
        0.0015 -> 0.0020; on the photo pairs of the tests it covers more than
        ``cv2.StereoSGBM`` on every noise draw tried, where ``'span'`` is at parity on
        one of them.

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
    rows keeps, per image row, the window's vertical sums for every disparity (float32
    running sums, recomputed from scratch every 32 rows; the sum along the row is
    float64) and sums them along the row; the winner of both images comes from
    that one (W, D) block of costs (the right image's pixel ``x`` sees the costs
    ``S_d(x + d)``), with the disparity packed into the low bits of the float's bit
    pattern so that one unsigned integer minimum gives value and index (costs keep
    ``23 - max(8, log2 D)`` mantissa bits, a relative error of at most 2**-15 for
    D <= 256). The loop is compiled (numba, cached on disk); the coarse matchings'
    scans (below) run on a second thread while the full-resolution winners are checked.
    The costs at ``d - 1`` and ``d + 1`` of the winner give the subpixel parabola
    ``d* = d + (S- - S+) / (2 (S- - 2 S0 + S+))``.

    The texture test compares the window mean of ``LoG(left)**2`` with the energy the
    noise alone would give, ``sigma_n**2 * sum(k**2)`` (k the LoG kernel), sigma_n from
    the median absolute diagonal Haar coefficient: a threshold relative to the image's
    noise, so it keeps weak but real texture on a clean image and rejects noise-only
    windows on a noisy one; by default a window must carry more energy than noise alone
    would. The discontinuity test looks only at the winners of textured windows.

    Coarse matching. A 7-pixel window cannot match the weakly textured parts of a
    photograph (sky, skin, a plain wall): on the photograph pairs of the tests fewer
    than 78% of its raw winners are within 2 px, so no check can keep more. The pixels
    it rejects may take the winner of a larger window, matched on the half-resolution
    pair (``cv2.pyrDown``, 1/8 of the work per window) with the same LoG, left-right
    and parabola tests, a texture test at a fraction of the noise energy, and a
    discontinuity test that rejects a pixel when more than 30% of the textured winners
    in its window are more than ``discontinuity`` px from its own (a larger window
    averages more pixels, so a few random winners must not reject it); both the
    left-right and the discontinuity tolerance are halved there, so that they mean the
    same full-resolution pixels as for the 7x7 window. The windows are
    tried in order; each fills only pixels still invalid. Large windows fatten depth
    steps and blur slanted surfaces over their width, so a coarse winner is taken only
    where the full-resolution winners of textured windows within its (full-resolution)
    extent span at most ``discontinuity + 1`` px and bracket it to within 1 px (winners
    in blobs of fewer than 200 pixels, random winners of weak texture, do not count),
    and where the full-resolution window, shifted by the coarse disparity, matches to
    within twice the noise of two images (in an occluded band the fattened coarse
    winner is consistent in both images, and only this test sees that nothing matches
    there); never where the full-resolution window carries less LoG energy than 0.3 of
    the noise's (an exactly flat or saturated patch, where nothing is measured), nor
    where it leaves the right image.

    A window's winner is, to first order, the disparity of its texture's centroid
    (weighted by the squared horizontal LoG gradient, which is what the SSD curvature
    sums), not of its centre: on a surface whose disparity changes by ``(gu, gv)`` px
    per px, a window whose texture lies ``(mu, mv)`` full-resolution px off its centre
    is off by ``gu mu + gv mv``. The slopes are the mean central differences of the valid
    disparities (neighbours within 1 px of each other, so not across a step) over a
    box four coarse windows wide (summed per 4 px tile; taken as 0, and the test so
    off, where fewer than 30 differences fall in it). A coarse winner is refused where
    that predicted bias exceeds 0.5 px (the far ground near the horizon, whose texture
    fades with range while its disparity falls 0.1-0.2 px per row), and where its window
    reaches past the image border on a surface whose disparity changes by more than 1 px
    across the window's half-width (the repeated border rows pose as a fronto-parallel
    surface there).
    ``Disparity.source`` says which matching gave each value; ``reasons`` are those of
    the full-resolution one.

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
    if min(h, w) < 3:
        raise ValueError(f"`left` and `right` must be at least 3 x 3 pixels (the smallest "
                         f"matching window), got shape {lf.shape}")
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
    smooth = check_bool(smooth, "smooth")
    coarse = _check_windows(coarse_windows)
    if not isinstance(coarse_guard, str):
        raise TypeError(f"`coarse_guard` must be a string, got {coarse_guard!r} "
                        f"({type(coarse_guard).__name__})")
    check_choice(coarse_guard, ("span", "texture"), "coarse_guard")

    # Matched at a power-of-two scale near 1 (one factor for both images; exact), so that
    # float32's range and the floors of the tests do not depend on the images' magnitude.
    unit, lf, rf = at_unit(lf, rf)
    L, R = _log(lf, log_sigma), _log(rf, log_sigma)
    noise = _noise_sd(lf)
    gain = _log_gain(log_sigma)
    fine = _match(L, R, d_lo, d_hi, win, lr_tolerance)
    with ThreadPoolExecutor(1) as pool:
        # The coarse scans depend on the images alone: they run on the other core while
        # this thread checks the fine winners.
        scans = _start_coarse_scans(pool, lf, rf, log_sigma, d_lo, d_hi, coarse,
                                    lr_tolerance) if coarse else None
        out = _finish(L, R, fine, scans, noise, gain, win, d_lo, d_hi, texture_threshold,
                      discontinuity, smooth, coarse_guard)
    if unit != 1.0:  # the image-unit figures back in the caller's units
        out = replace(out, cost=out.cost * np.float32(unit**-2), noise=out.noise / unit)
    return out


def _finish(L, R, fine, scans, noise, gain, win, d_lo, d_hi, texture_threshold,
            discontinuity, smooth, coarse_guard) -> Disparity:
    """The checks of the full-resolution winners, the coarse fill and the smoothing
    (see :func:`stereo_match`)."""
    # A floor for noiseless images, where the noise estimate is 0: exactly flat windows
    # (LoG energy at rounding level) still fail.
    flat = 1e-6 * float(np.mean(fine.energy))
    texture_ok = fine.energy > max((1 + texture_threshold) * noise**2 * gain, flat)
    # Near a depth discontinuity the window straddles two surfaces and the nearer one
    # wins on both sides ("fattening"), consistently in both images, so the left-right
    # check cannot see it: reject pixels whose window holds winners that differ by more
    # than `discontinuity` px. The winners of textured windows count, consistent or not:
    # next to an occluded band (textured, inconsistent) the fattened winners are the
    # consistent ones. The random winners of untextured windows do not count, or every
    # textured pixel near a flat patch would go with them.
    kernel = np.ones((win, win), np.uint8)
    textured = fine.found & texture_ok
    # Integer disparities: the morphology is exact in int16 (on half the bytes of
    # float32) when they fit.
    dt = np.int16 if d_hi < (1 << 15) - 1 else np.float32
    hi = cv2.dilate(np.where(textured, fine.best_d, d_lo - 1).astype(dt), kernel)
    lo = cv2.erode(np.where(textured, fine.best_d, d_hi + 1).astype(dt), kernel)
    smooth_ok = ~textured | (np.subtract(hi, lo, dtype=np.int32) <= discontinuity)
    valid = fine.ok & fine.lr_ok & textured & smooth_ok & ~fine.margin
    reasons = {"margin": fine.margin, "texture": ~texture_ok,
               "lr_check": fine.found & ~fine.lr_ok, "boundary": fine.found & ~fine.ok,
               "discontinuity": ~smooth_ok}
    disp = fine.disp
    source = np.where(valid, 0, -1).astype(np.int8)
    if scans is not None:
        # Not where the window is flatter than the noise alone would make it (an
        # exactly flat or saturated patch: nothing there is measured, not even noise).
        allowed = (fine.energy > max(_COARSE_TEXTURE * noise**2 * gain, flat)) & \
            ~fine.margin
        disp = disp.copy()
        _coarse_fill(scans, L, R, win, noise, gain, texture_threshold, discontinuity,
                     textured, fine.best_d, allowed, disp, valid, source,
                     span_waived=textured if coarse_guard == "texture" else None)
    if smooth:
        disp = _valid_mean3(disp, valid)
    values = np.where(valid, disp, np.nan).astype(np.float32)
    cost = (fine.best / np.float32(win * win)).astype(np.float32)
    return Disparity(values, valid, cost, reasons, noise, source)


def _check_windows(coarse_windows) -> tuple[int, ...]:
    """``coarse_windows`` as a tuple of odd ints >= 3, or a ``TypeError`` /
    ``ValueError`` that names it."""
    if isinstance(coarse_windows, str) or not isinstance(coarse_windows, tuple | list):
        raise TypeError(f"`coarse_windows` must be a tuple of odd integers, got "
                        f"{coarse_windows!r} ({type(coarse_windows).__name__})")
    out = tuple(_integer(c, "coarse_windows") for c in coarse_windows)
    bad = [c for c in out if c < 3 or c % 2 == 0]
    if bad:
        raise ValueError(f"`coarse_windows` must hold odd integers >= 3, got "
                         f"{coarse_windows!r}")
    return out


@dataclass(frozen=True)
class _CoarseScans:
    """The half-resolution pair (grey and LoG) and, per coarse window, its
    winner-take-all, computed in the background (see :func:`_start_coarse_scans`)."""

    lh: NDArray[np.float32]
    Lh: NDArray[np.float32]
    scans: list[tuple[int, int, Future]]  # (tier, window, future of its _Match)


def _start_coarse_scans(pool: ThreadPoolExecutor, lf, rf, log_sigma, d_lo, d_hi,
                        windows, lr_tolerance) -> _CoarseScans | None:
    """Submit the half-resolution matchings of ``windows`` to ``pool``; None when the
    half-resolution pair leaves no disparity range to search."""
    lh, rh = cv2.pyrDown(lf), cv2.pyrDown(rf)
    hh, wh = lh.shape
    c_lo, c_hi = d_lo // 2, min(-(-d_hi // 2), wh - 1)
    if c_hi <= c_lo:
        return None
    Lh, Rh = _log(lh, log_sigma), _log(rh, log_sigma)
    # Left-right tolerance halved: the same full-resolution pixels as the 7x7 window's.
    scans = [(tier, cw, pool.submit(_match, Lh, Rh, c_lo, c_hi, cw, lr_tolerance / 2))
             for tier, cw in enumerate(windows, start=1) if cw <= min(hh, wh)]
    return _CoarseScans(lh, Lh, scans)


def _coarse_fill(scans, L, R, win, noise, gain, texture_threshold, discontinuity,
                 textured, best_d, allowed, disp, valid, source, *,
                 span_waived=None) -> None:
    """Fill invalid pixels from matchings of the half-resolution pair (see
    :func:`stereo_match`, Notes); updates ``disp``, ``valid`` and ``source`` in place.
    The guard's span test is waived where ``span_waived`` holds."""
    h, w = L.shape
    Lh = scans.Lh
    hh, wh = Lh.shape
    noise_floor = _COARSE_TEXTURE * (1 + texture_threshold) * _noise_sd(scans.lh) ** 2 * gain
    # Two noisy images that match: a mean squared LoG difference of 2 sigma_n**2 gain.
    match_floor = _COARSE_MATCH * 2 * noise**2 * gain
    # The guard's winners: those of textured full-resolution windows, without the
    # small blobs (random winners of weak texture). The winners are integers, and
    # max_disparity < W <= 32767 for int16 (filterSpeckles takes 8- or 16-bit ints).
    d16 = np.where(textured, best_d, -1).astype(np.int16)
    cv2.filterSpeckles(d16, -1, _GUARD_SPECKLE, 1)
    guard = d16 >= 0
    # int16 (exact, half the bytes of float32 for the morphology); the sentinels lie
    # outside every disparity.
    none_hi, none_lo = np.int16(-(1 << 15)), np.int16((1 << 15) - 1)
    g_hi_src = np.where(guard, d16, none_hi)
    g_lo_src = np.where(guard, d16, none_lo)
    for tier, cw, scan in scans.scans:
        open_h = _any2(allowed & ~valid, hh, wh)  # half-resolution pixels still to fill
        if not open_h.any():
            continue
        m = scan.result()
        tex = m.found & (m.energy > max(noise_floor, 1e-6 * float(np.mean(m.energy))))
        # Counted only where a pixel below may still be filled.
        n, far = _kernels.far_counts(np.where(tex, m.best_d, -1).astype(np.int32), cw,
                                     discontinuity / 2, 2, open_h)
        ok_h = m.ok & m.lr_ok & tex & ~m.margin & (far <= _COARSE_FAR_FRACTION * n)
        # Back to full resolution: pixel (i, j) of the pair is (i // 2, j // 2) here.
        ok = _upsample2(ok_h, h, w) & allowed & ~valid
        rows, cols = np.flatnonzero(ok.any(axis=1)), np.flatnonzero(ok.any(axis=0))
        if rows.size == 0:
            continue  # nothing this tier could fill: the tests below would change nothing
        d = _upsample2(2 * m.disp, h, w)
        # The guard over the coarse window's full-resolution extent, on the box of the
        # candidates (ok is False outside it), from the box and the window's reach
        # around it: a maximum and a minimum are exact, so these are the values the
        # whole image would give.
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        e0, f0 = max(r0 - cw, 0), max(c0 - cw, 0)
        reach = (slice(e0, min(r1 + cw, h)), slice(f0, min(c1 + cw, w)))
        inner = (slice(r0 - e0, r1 - e0), slice(c0 - f0, c1 - f0))
        kernel = np.ones((2 * cw + 1, 2 * cw + 1), np.uint8)
        g_hi = cv2.dilate(np.ascontiguousarray(g_hi_src[reach]), kernel)[inner]
        g_lo = cv2.erode(np.ascontiguousarray(g_lo_src[reach]), kernel)[inner]
        box = (slice(r0, r1), slice(c0, c1))
        span_ok = np.subtract(g_hi, g_lo, dtype=np.int32) <= discontinuity + 1
        if span_waived is not None:
            span_ok |= span_waived[box]
        db = d[box]
        ok[box] &= (g_hi == none_hi) | (span_ok & (db >= g_lo - np.float32(1)) &
                                         (db <= g_hi + np.float32(1)))
        # The full-resolution window, shifted by the coarse disparity, must match to
        # within the noise: in an occluded band the coarse winner is the fattened
        # nearer surface, consistent in both images, and only the fine window shows
        # that nothing there matches it.
        ok &= _kernels.shifted_ssd(L, R, d, ok, win) <= match_floor
        if ok.any():  # the slopes of what is valid so far, earlier coarse fills included
            ok &= ~_slant_biased(_Slopes(disp, valid), Lh, cw, ok)
        np.copyto(disp, d, where=ok)
        valid |= ok
        source[ok] = tier


class _Slopes:
    """Means of the disparity's same-surface central differences over boxes of tiles
    (see :func:`stereo_match`, Notes).

    A difference ``(d(u + 1) - d(u - 1)) / 2`` (and the same down a column) counts where
    all three pixels are valid and each step is below 1 px (one surface). The sums are
    kept per ``_SLOPE_BLOCK``-pixel tile: the slopes are wanted over boxes of 100-200 px,
    where a few pixels more or less at the edge do not matter.
    """

    def __init__(self, values: NDArray[np.float32], valid: NDArray[np.bool_]) -> None:
        self.tiles = _kernels.slope_blocks(values, valid, _SLOPE_BLOCK)

    def over(self, size: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per tile, the slopes ``(gu, gv)`` (disparity change per px along a row, down a
        column) over the tiles up to ``ceil((size // 2) / _SLOPE_BLOCK)`` away (cut at
        the border); 0 where fewer than ``_SLOPE_MIN_COUNT`` differences fall there.

        Returns
        -------
        gu, gv : (ceil(H / _SLOPE_BLOCK), ceil(W / _SLOPE_BLOCK)) ndarray of float64
        """
        k = 2 * -(-(size // 2) // _SLOPE_BLOCK) + 1
        n_u, s_u, n_v, s_v = (cv2.boxFilter(t, cv2.CV_64F, (k, k), normalize=False,
                                            borderType=cv2.BORDER_CONSTANT)
                              for t in self.tiles)
        return tuple(np.where(n >= _SLOPE_MIN_COUNT, t / np.maximum(n, 1), 0.0)
                     for n, t in ((n_u, s_u), (n_v, s_v)))


def _slant_biased(slopes: _Slopes, Lh: NDArray[np.float32], cw: int,
                  candidates: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The ``candidates`` (full-resolution pixels) whose half-resolution ``cw`` window a
    slanted surface biases (see :func:`stereo_match`, Notes)."""
    h, w = candidates.shape
    hh, wh = Lh.shape
    iy, ix = np.nonzero(candidates)
    gu, gv = _slopes_at(slopes, iy, ix, cw)
    # Offsets from the window's centre, in full-resolution px. (The pixel itself is up
    # to 1 px off that centre; counting that too gave 2,672 wrong pixels on the six
    # development frames against 2,662 without.)
    mu_h, mv_h = _texture_offsets(Lh, cw)
    yh, xh = iy // 2, ix // 2
    mu, mv = 2 * mu_h[yh, xh], 2 * mv_h[yh, xh]
    biased = np.abs(gu * mu + gv * mv) > _COARSE_BIAS
    r = cw // 2  # the window's half-width: r half-resolution, about cw full-resolution px
    border = (yh < r) | (yh >= hh - r) | (xh < r) | (xh >= wh - r)
    biased |= border & ((np.abs(gu) + np.abs(gv)) * cw > _COARSE_BORDER_SLANT)
    out = np.zeros((h, w), np.bool_)
    out[iy[biased], ix[biased]] = True
    return out


def _slopes_at(slopes: _Slopes, iy: NDArray[np.intp], ix: NDArray[np.intp], cw: int
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The slopes ``(gu, gv)`` at full-resolution pixels ``(iy, ix)`` over the box that
    goes with the half-resolution window side ``cw``."""
    return tuple(g[iy // _SLOPE_BLOCK, ix // _SLOPE_BLOCK]
                 for g in slopes.over(_SLOPE_WINDOWS * cw + 1))


def _texture_offsets(image: NDArray[np.float32], win: int
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per pixel, the offset ``(mu, mv)`` from the centre of its ``win x win`` window of
    the window's centroid weighted by the squared horizontal gradient of ``image``, both
    (H, W) float64. The border is repeated, as in the cost scan, and a repeated pixel
    counts at the position of the pixel it repeats."""
    # float64: the squared gradients of a very dim image underflow float32. The central
    # difference of two float32 values is exact in float64.
    padded = np.pad(image.astype(np.float64), ((0, 0), (1, 1)), mode="edge")
    gx = 0.5 * (padded[:, 2:] - padded[:, :-2])
    weight = gx * gx
    hh, wh = image.shape
    v, u = np.mgrid[0:hh, 0:wh].astype(np.float64)

    def box(a):
        return cv2.boxFilter(a, cv2.CV_64F, (win, win), normalize=False,
                             borderType=cv2.BORDER_REPLICATE)

    total = box(weight)
    some = total > 0  # no texture at all: no offset
    scale = np.where(some, 1 / np.where(some, total, 1), 0)
    return (box(weight * u) * scale - u) * some, (box(weight * v) * scale - v) * some


def _any2(mask: NDArray[np.bool_], hh: int, wh: int) -> NDArray[np.bool_]:
    """The (hh, wh) mask of the 2 x 2 blocks of ``mask`` (H, W) that hold a True pixel
    (the inverse of :func:`_upsample2`'s mapping; a last odd row or column is a block of
    its own)."""
    h, w = mask.shape
    padded = np.zeros((2 * hh, 2 * wh), np.bool_)
    padded[:h, :w] = mask
    # Four strided views or-ed: numpy's any() over the (1, 3) axes is ten times slower.
    return (padded[0::2, 0::2] | padded[0::2, 1::2]) | (padded[1::2, 0::2] |
                                                       padded[1::2, 1::2])


def _upsample2(a: NDArray, h: int, w: int) -> NDArray:
    """The (H, W) array whose pixel (i, j) is ``a[i // 2, j // 2]``."""
    hh, wh = a.shape
    u8 = a.dtype == np.bool_
    src = a.view(np.uint8) if u8 else a
    # Nearest neighbour at exactly twice the size picks a[i // 2, j // 2].
    out = cv2.resize(src, (2 * wh, 2 * hh), interpolation=cv2.INTER_NEAREST)[:h, :w]
    return out.view(np.bool_) if u8 else out


def _index_bits(n: int) -> int:
    """Low mantissa bits that carry the disparity index (at least 8: ties of costs equal
    to 2**-15 relative then go to the smaller disparity)."""
    return max(8, (n - 1).bit_length())


def _match(L: NDArray[np.float32], R: NDArray[np.float32], d_lo: int, d_hi: int,
           win: int, lr_tolerance: float) -> _Match:
    """Winner-take-all for both images, subpixel refinement and the left-right check,
    for the LoG images ``L``, ``R`` (see :func:`stereo_match`)."""
    h, w = L.shape
    bits = _index_bits(d_hi - d_lo + 1)
    r_pad = np.pad(R, ((0, 0), (d_hi, 0)), mode="edge")
    packed_l = np.empty((h, w), np.uint32)
    packed_r = np.empty((h, w), np.uint32)
    s_minus = np.empty((h, w), np.uint32)
    s_plus = np.empty((h, w), np.uint32)
    # Two strips of rows on two threads (the kernel releases the GIL); each strip
    # starts its running sums afresh, which costs `win` rows.
    cuts = (0, h // 2, h) if h >= 4 * win else (0, h)
    strips = list(pairwise(cuts))

    def run(i0: int, i1: int) -> None:
        _kernels.wta_rows(L, r_pad, d_lo, d_hi, win, bits, i0, i1, packed_l[i0:i1],
                          packed_r[i0:i1], s_minus[i0:i1], s_plus[i0:i1])

    if len(strips) == 1:
        run(*strips[0])
    else:
        with ThreadPoolExecutor(len(strips)) as pool:
            for f in [pool.submit(run, *st) for st in strips]:
                f.result()
    disp, best_d, best, found, ok, lr_ok, margin = _kernels.decode(
        packed_l, packed_r, s_minus, s_plus, d_lo, d_hi, bits, win, lr_tolerance)
    energy = cv2.boxFilter(L * L, cv2.CV_32F, (win, win), borderType=cv2.BORDER_REPLICATE)
    return _Match(disp, best_d, best, found, ok, lr_ok, margin, energy)


def _valid_mean3(values: NDArray[np.float32], valid: NDArray[np.bool_], *,
                 tolerance: float = 1.0) -> NDArray[np.float32]:
    """3x3 mean over the valid neighbours within ``tolerance`` px of the centre pixel.

    Averaging only neighbours on the same surface reduces subpixel noise without
    inventing in-between disparities across a depth discontinuity. Invalid pixels keep
    their value.
    """
    return _kernels.valid_mean3(np.ascontiguousarray(values, np.float32),
                                np.ascontiguousarray(valid, np.bool_), float(tolerance))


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
    n_truth = int(np.count_nonzero(gv))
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
    nan = float("nan")
    # A rate over no pixel is NaN, not 0: nothing evaluated is not "nothing wrong".
    return StereoMetrics(
        bad1=float(np.count_nonzero(err > 1) / err.size) if err.size else nan,
        bad2=float(np.count_nonzero(err > 2) / err.size) if err.size else nan,
        mae=float(err.mean()) if err.size else nan,
        rmse=float(np.sqrt(np.mean(err**2))) if err.size else nan,
        coverage=float(np.count_nonzero(both) / n_truth) if n_truth else nan,
        range_rel_error=rel,
    )
