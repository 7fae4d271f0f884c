"""Dense stereo on a rectified pair (paper section 3, after Matthies).

Laplacian-of-Gaussian images, SSD over a square window for every disparity (a box filter
per disparity, never an (H, W, D) volume), winner-take-all with a running minimum,
parabolic subpixel refinement, a left-right consistency check, rejection of flat cost
curves (low texture), and a 3x3 smoothing of the result.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rangescale._validate import as_image
from rangescale.camera import StereoRig, range_from_disparity


@dataclass(frozen=True)
class Disparity:
    """A left-image disparity map.

    Attributes
    ----------
    values : (H, W) ndarray of float32
        Subpixel disparity ``u_left - u_right`` in pixels; NaN where not ``valid``.
    valid : (H, W) ndarray of bool
    cost : (H, W) ndarray of float32
        The winning SSD per pixel (window mean of squared LoG differences).
    reasons : dict of str to (H, W) ndarray of bool
        Why pixels were rejected: ``"margin"`` (the right image cannot see them),
        ``"texture"`` (flat cost curve), ``"lr_check"``, ``"boundary"`` (the minimum is
        at the end of the search range, so no parabola), ``"discontinuity"`` (the window
        straddles a depth step). Pixels at ``u < d`` cannot be
        matched at ``d``; what the matcher picks for them instead fails the checks.
    """

    values: NDArray[np.float32]
    valid: NDArray[np.bool_]
    cost: NDArray[np.float32]
    reasons: dict

    @property
    def coverage(self) -> float:
        """Fraction of pixels with a valid disparity."""
        return float(self.valid.mean())


def _check_pair(left: ArrayLike, right: ArrayLike) -> tuple[NDArray, NDArray]:
    la, ra = np.asarray(left), np.asarray(right)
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


def stereo_match(left: ArrayLike, right: ArrayLike, max_disparity: int, *, window: int = 7,
                 log_sigma: float = 1.0, min_disparity: int = 0, lr_tolerance: float = 1.0,
                 texture_threshold: float = 0.1, discontinuity: float = 3.0,
                 smooth: bool = True) -> Disparity:
    """Disparity of a rectified grey pair by SSD matching of LoG images.

    Parameters
    ----------
    left, right : (H, W) array_like
        Rectified grey images; a scene point at ``u`` in the left image is at
        ``u - d`` in the right one.
    max_disparity : int
        Largest disparity searched, ``0 < max_disparity < W``.
    window : int
        Side of the square SSD window; odd, at least 3.
    log_sigma : float
        Scale of the Gaussian in the Laplacian-of-Gaussian prefilter.
    min_disparity : int
        Smallest disparity searched.
    lr_tolerance : float
        Largest allowed ``|d_left(u) - d_right(u - d_left(u))|`` in pixels.
    texture_threshold : float
        Pixels whose windowed LoG energy is below this fraction of the image's median
        energy have a flat cost curve and are invalid, not guessed.
    discontinuity : float
        Pixels whose window holds winning disparities more than this many px apart sit on
        a depth discontinuity, where window matching fattens the nearer surface; they are
        invalid. (A ground plane seen by the default rig changes by about 1.4 px over a
        7-row window, well inside the default 3 px.)
    smooth : bool
        Apply the 3x3 smoothing (see Notes).

    Returns
    -------
    Disparity

    Notes
    -----
    For each ``d`` the cost is ``S_d = box_w((L(u) - R(u - d))**2)``; a running minimum
    keeps the winner and the costs at ``d - 1`` and ``d + 1`` for the subpixel parabola
    ``d* = d + (S- - S+) / (2 (S- - 2 S0 + S+))``. The right image's own winner comes from
    the same cost slices, shifted, for the left-right check. Memory is a few (H, W) float32
    maps, whatever the disparity range. Rows are processed in strips (cache-sized, on a
    few threads; OpenCV and numpy release the GIL).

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
    if int(max_disparity) != max_disparity or not 0 < max_disparity < w:
        raise ValueError(f"`max_disparity` must be an integer in (0, width={w}), got "
                         f"{max_disparity!r}")
    if int(min_disparity) != min_disparity or not 0 <= min_disparity < max_disparity:
        raise ValueError(f"`min_disparity` must be an integer in [0, max_disparity), got "
                         f"{min_disparity!r}")
    if int(window) != window or window < 3 or window % 2 == 0:
        raise ValueError(f"`window` must be an odd integer >= 3, got {window!r}")
    if not (np.isfinite(log_sigma) and log_sigma > 0):
        raise ValueError(f"`log_sigma` must be positive, got {log_sigma!r}")
    if not (np.isfinite(lr_tolerance) and lr_tolerance >= 0):
        raise ValueError(f"`lr_tolerance` must be non-negative, got {lr_tolerance!r}")

    L, R = _log(lf, log_sigma), _log(rf, log_sigma)
    d_lo, d_hi = int(min_disparity), int(max_disparity)
    half = int(window) // 2
    best = np.empty((h, w), np.float32)
    best_d = np.empty((h, w), np.int32)
    s_minus = np.empty((h, w), np.float32)
    s_plus = np.empty((h, w), np.float32)
    best_rd = np.empty((h, w), np.int32)

    def strip(r0: int, r1: int) -> None:
        # Rows r0:r1 with a window halo; small enough to stay in cache.
        a, b = max(r0 - half, 0), min(r1 + half, h)
        out = _wta(L[a:b], R[a:b], d_lo, d_hi, int(window))
        sl = slice(r0 - a, r0 - a + (r1 - r0))
        for dst, src in zip((best, best_d, s_minus, s_plus, best_rd), out, strict=True):
            dst[r0:r1] = src[sl]

    bounds = [*range(0, h, _STRIP_ROWS), h]
    with ThreadPoolExecutor(max_workers=_threads()) as pool:
        list(pool.map(lambda i: strip(bounds[i], bounds[i + 1]), range(len(bounds) - 1)))

    found = best_d >= 0
    interior = (found & (best_d > d_lo) & (best_d < d_hi) & np.isfinite(s_minus)
                & np.isfinite(s_plus))
    with np.errstate(invalid="ignore", divide="ignore"):
        curvature = s_minus - 2 * best + s_plus
        ok = interior & (curvature > 0)
        offset = np.where(ok, (s_minus - s_plus) / (2 * np.where(ok, curvature, 1)), 0)
    disp = best_d.astype(np.float32) + np.clip(offset, -0.5, 0.5).astype(np.float32)

    # Left-right check: follow the left disparity into the right image and back.
    cols = np.arange(w)[None, :]
    target = np.clip(cols - np.rint(np.where(found, disp, 0)).astype(np.int64), 0, w - 1)
    rows = np.arange(h)[:, None]
    d_back = best_rd[rows, target].astype(np.float32)
    lr_ok = found & (np.abs(disp - d_back) <= lr_tolerance + 0.5)

    energy = cv2.sqrBoxFilter(L, cv2.CV_32F, (int(window), int(window)),
                              borderType=cv2.BORDER_REPLICATE)
    texture_ok = energy > texture_threshold * float(np.median(energy))
    # The SSD window around u - d leaves the right image: the cost there is not a match.
    margin = ~found | (cols - best_d < int(window) // 2)
    # Near a depth discontinuity the window straddles two surfaces and the nearer one
    # wins on both sides ("fattening"), consistently in both images, so the left-right
    # check cannot see it: reject pixels whose window holds winners that differ by more
    # than `discontinuity` px.
    kernel = np.ones((int(window), int(window)), np.uint8)
    d_int = np.where(found, best_d, d_lo).astype(np.float32)
    spread = cv2.dilate(d_int, kernel) - cv2.erode(d_int, kernel)
    smooth_ok = spread <= discontinuity
    valid = interior & lr_ok & texture_ok & smooth_ok & ~margin
    reasons = {"margin": margin, "texture": ~texture_ok, "lr_check": found & ~lr_ok,
               "boundary": found & ~interior, "discontinuity": ~smooth_ok}
    if smooth:
        disp = _valid_mean3(disp, valid)
    values = np.where(valid, disp, np.nan).astype(np.float32)
    return Disparity(values, valid, np.where(found, best, np.nan).astype(np.float32), reasons)


_STRIP_ROWS = 96


def _threads() -> int:
    return max(1, min(os.cpu_count() or 1, 4))


def _wta(L: NDArray[np.float32], R: NDArray[np.float32], d_lo: int, d_hi: int,
         window: int) -> tuple[NDArray, ...]:
    """Running winner-take-all over disparities for one strip of rows.

    Returns the best cost, its disparity (-1 where no disparity could be tried), the costs
    at d - 1 and d + 1 of the winner, and the right image's winning disparity.
    """
    h, w = L.shape
    inf = np.float32(np.inf)
    best = np.full((h, w), inf, np.float32)
    best_d = np.full((h, w), -1, np.int32)
    s_minus = np.full((h, w), inf, np.float32)
    s_plus = np.full((h, w), inf, np.float32)
    best_r = np.full((h, w), inf, np.float32)
    best_rd = np.full((h, w), -1, np.int32)
    prev = np.full((h, w), inf, np.float32)
    cost = np.empty((h, w), np.float32)
    ksize = (window, window)
    for d in range(d_lo, d_hi + 1):
        cost[:, :d] = inf
        # Window mean of squared LoG differences; sqrBoxFilter squares and sums in one go.
        cost[:, d:] = cv2.sqrBoxFilter(L[:, d:] - R[:, : w - d], cv2.CV_32F, ksize,
                                       borderType=cv2.BORDER_REPLICATE)
        # The costs at d complete the parabola of pixels that won at d - 1.
        np.copyto(s_plus, cost, where=best_d == d - 1)
        better = cost < best
        np.copyto(best, cost, where=better)
        np.copyto(best_d, np.int32(d), where=better)
        np.copyto(s_minus, prev, where=better)
        np.copyto(s_plus, inf, where=better)
        # Right image: its pixel u - d sees the same cost.
        c_r, b_r = cost[:, d:], best_r[:, : w - d]
        better_r = c_r < b_r
        np.copyto(b_r, c_r, where=better_r)
        np.copyto(best_rd[:, : w - d], np.int32(d), where=better_r)
        prev, cost = cost, prev
    return best, best_d, s_minus, s_plus, best_rd


def _valid_mean3(values: NDArray[np.float32], valid: NDArray[np.bool_], *,
                 tolerance: float = 1.0) -> NDArray[np.float32]:
    """3x3 mean over the valid neighbours within ``tolerance`` px of the centre pixel.

    Averaging only neighbours on the same surface reduces subpixel noise without
    inventing in-between disparities across a depth discontinuity.
    """
    h, w = values.shape
    v = np.where(valid, values, np.nan).astype(np.float32)
    padded = np.pad(v, 1, constant_values=np.nan)
    num = np.zeros((h, w), np.float32)
    den = np.zeros((h, w), np.float32)
    for dr in range(3):
        for dc in range(3):
            nb = padded[dr:dr + h, dc:dc + w]
            with np.errstate(invalid="ignore"):
                same = np.abs(nb - v) <= tolerance
            num += np.where(same, nb, 0)
            den += same
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1), values).astype(np.float32)


def stereo_metrics(disparity: ArrayLike, gt_disparity: ArrayLike, gt_valid: ArrayLike, *,
                   valid: ArrayLike | None = None, rig: StereoRig | None = None,
                   filled_range: ArrayLike | None = None) -> dict[str, float]:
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
    dict
        ``bad1``, ``bad2``: fraction of valid estimates (where the truth is defined) off by
        more than 1 and 2 px; ``mae`` in px; ``rmse`` in px; ``coverage``: fraction of
        ground-truth-valid pixels with a valid estimate; and ``range_rel_error`` when asked.
    """
    d = np.asarray(disparity, dtype=np.float64)
    gt = np.asarray(gt_disparity, dtype=np.float64)
    gv = np.asarray(gt_valid, dtype=bool)
    if d.shape != gt.shape or gv.shape != gt.shape:
        raise ValueError(f"shapes differ: disparity {d.shape}, gt_disparity {gt.shape}, "
                         f"gt_valid {gv.shape}")
    v = np.isfinite(d) if valid is None else np.asarray(valid, dtype=bool)
    both = v & gv & np.isfinite(gt)
    err = np.abs(d[both] - gt[both])
    n = max(err.size, 1)
    out = {
        "bad1": float(np.count_nonzero(err > 1) / n),
        "bad2": float(np.count_nonzero(err > 2) / n),
        "mae": float(err.mean()) if err.size else float("nan"),
        "rmse": float(np.sqrt(np.mean(err**2))) if err.size else float("nan"),
        "coverage": float(np.count_nonzero(both) / max(np.count_nonzero(gv), 1)),
    }
    if filled_range is not None:
        if rig is None:
            raise ValueError("`rig` is needed with `filled_range`")
        r_gt = range_from_disparity(gt, rig)
        r = np.asarray(filled_range, dtype=np.float64)
        ok = gv & np.isfinite(r_gt)
        out["range_rel_error"] = float(np.median(np.abs(r[ok] - r_gt[ok]) / r_gt[ok]))
    return out
