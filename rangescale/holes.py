"""Filling the holes a stereo matcher leaves in a range (or disparity) map."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage as ndi

from rangescale._validate import as_image, check_choice, positive
from rangescale.camera import _integer
from rangescale.camera import _real_array as _real_values
from rangescale.scale import laplacian_of_gaussian


def _choice(value, choices, name: str) -> str:
    """``check_choice`` for a name given as a string; anything else is a ``TypeError``."""
    if not isinstance(value, str):
        raise TypeError(f"`{name}` must be a string, one of {sorted(choices)}; got "
                        f"{value!r} ({type(value).__name__})")
    return check_choice(value, choices, name)


def _nearest(values: NDArray[np.float64], valid: NDArray[np.bool_]) -> NDArray[np.float64]:
    # The exact Euclidean nearest valid pixel, in linear time.
    _, (ri, ci) = ndi.distance_transform_edt(~valid, return_indices=True)
    return values[ri, ci]


def _inpaint(values: NDArray[np.float64], valid: NDArray[np.bool_]) -> NDArray[np.float64]:
    # OpenCV's Telea inpainting of float32 images goes wrong on range maps (a median
    # error of 16% on 30% dropout, against 0.4% here), so the values are scaled into
    # 16 bits, which it handles; the quantisation step is span / 65535 (4 mm for 2-260 m).
    lo, hi = float(values[valid].min()), float(values[valid].max())
    span = hi - lo if hi > lo else 1.0
    coded = np.where(valid, np.round((values - lo) / span * 65535), 0).astype(np.uint16)
    out = cv2.inpaint(coded, (~valid).astype(np.uint8), 5, cv2.INPAINT_TELEA)
    return out.astype(np.float64) / 65535 * span + lo


def _diffusion(values: NDArray[np.float64], valid: NDArray[np.bool_], *,
               levels: int | None = None) -> NDArray[np.float64]:
    """Smooth membrane fill: push-pull over an image pyramid (normalised convolution).

    Valid pixels are kept; holes get a smooth blend of the surrounding valid values, with
    no seams between nearest-neighbour cells. Coarse levels fill large holes, finer ones
    restore detail near the hole border.
    """
    h, w = values.shape
    if levels is None:
        levels = max(1, int(np.ceil(np.log2(max(h, w)))))
    num = np.where(valid, values, 0.0).astype(np.float32)
    den = valid.astype(np.float32)
    pyramid = [(num, den)]
    for _ in range(levels):
        n, d = pyramid[-1]
        if min(n.shape) < 2:
            break
        pyramid.append((cv2.pyrDown(n), cv2.pyrDown(d)))
    n, d = pyramid[-1]
    est = np.where(d > 1e-6, n / np.maximum(d, 1e-6), 0.0).astype(np.float32)
    if not (d > 1e-6).all():
        est = _nearest(est.astype(np.float64), d > 1e-6).astype(np.float32)
    for n, d in reversed(pyramid[:-1]):
        up = cv2.pyrUp(est, dstsize=(n.shape[1], n.shape[0]))
        alpha = np.clip(d, 0.0, 1.0)  # how much of this level's own data there is
        own = np.where(d > 1e-6, n / np.maximum(d, 1e-6), up)
        est = alpha * own + (1 - alpha) * up
    return est.astype(np.float64)


FILL_METHODS = {"nearest": _nearest, "inpaint": _inpaint, "diffusion": _diffusion}


def fill_holes(values: ArrayLike, valid: ArrayLike | None = None, *,
               method: str = "nearest") -> NDArray[np.float64]:
    """Fill invalid pixels of a range or disparity map.

    Parameters
    ----------
    values : (H, W) array_like
        The map; its values at invalid pixels are ignored.
    valid : (H, W) array_like of bool, optional
        Where ``values`` is known; default: finite and positive values.
    method : {"nearest", "inpaint", "diffusion"}
        ``"nearest"``: every hole takes the value of the nearest valid pixel (exact
        Euclidean distance, ``scipy.ndimage.distance_transform_edt``), as in the paper.
        ``"inpaint"``: OpenCV's Telea inpainting (radius 5, on 16-bit coded values).
        ``"diffusion"``: a smooth membrane by push-pull over a pyramid (no
        nearest-neighbour seams; biased in large holes where range is far from linear).

    Returns
    -------
    filled : (H, W) ndarray of float64
        Valid pixels unchanged.

    Raises
    ------
    ValueError
        On an unknown method (the known ones are listed), mismatched shapes, or when no
        pixel is valid.
    TypeError
        When ``values`` is not real-valued or ``valid`` not boolean.

    Examples
    --------
    >>> fill_holes(np.array([[1.0, np.nan, np.nan, 4.0]])).tolist()
    [[1.0, 1.0, 4.0, 4.0]]
    """
    _choice(method, FILL_METHODS, "method")
    v = _real_array(values, "values")
    if v.ndim != 2 or v.size == 0:
        raise ValueError(f"`values` must be a non-empty 2-D array, got shape {v.shape}")
    ok = (np.isfinite(v) & (v > 0)) if valid is None else np.asarray(valid)
    if ok.shape != v.shape:
        raise ValueError(f"`valid` must have the shape of `values` {v.shape}, got {ok.shape}")
    if ok.dtype != bool:
        raise TypeError(f"`valid` must be a boolean mask, got dtype {ok.dtype}")
    ok = ok & np.isfinite(v)
    if not ok.any():
        raise ValueError("`values` has no valid pixel to fill from")
    if ok.all():
        return v.copy()
    return np.where(ok, v, FILL_METHODS[method](v, ok))


def _real_array(values: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(values)
    if a.dtype.kind not in "buif":
        raise TypeError(f"`{name}` must be a real-valued array, got dtype {a.dtype}")
    return a.astype(np.float64)


def _check_hole_args(shape, model, fraction, seed, image, range_m):
    """Validate :func:`make_holes`' arguments; returns ``(h, w), fraction, seed``."""
    _choice(model, HOLE_MODELS, "model")
    if not isinstance(shape, tuple | list) or len(shape) != 2:
        raise ValueError(f"`shape` must be a pair (H, W), got {shape!r}")
    h = _integer(shape[0], "shape[0]")
    w = _integer(shape[1], "shape[1]")
    fraction = positive(fraction, "fraction", allow_zero=True, maximum=1.0)
    seed = _integer(seed, "seed", allow_zero=True)
    if image is not None:
        as_image(image, "image")  # real, 2-D, finite: NaN would scramble the texture order
    if range_m is not None:
        _real_values(range_m, "range_m")  # NaN is allowed there: a hole, taken as far
    for name, a in (("image", image), ("range_m", range_m)):
        if a is not None and np.shape(a) != (h, w):
            raise ValueError(f"`{name}` must have shape {(h, w)}, got {np.shape(a)}")
    return (h, w), fraction, seed


# --- hole models for stress tests -------------------------------------------------------

HOLE_MODELS = ("dropout", "blobs", "texture", "occlusion", "margin")


def make_holes(shape: tuple[int, int], model: str, fraction: float, *,
               seed: int = 0, image: ArrayLike | None = None,
               range_m: ArrayLike | None = None) -> NDArray[np.bool_]:
    """A validity mask with ``fraction`` of the pixels turned into holes.

    Parameters
    ----------
    shape : (H, W)
    model : {"dropout", "blobs", "texture", "occlusion", "margin"}
        ``dropout``: independent pixels; ``blobs``: discs of radius 2-40 px (log-uniform,
        more small than large); ``texture``: the least textured pixels first (windowed
        LoG energy of ``image``), as a matcher loses them; ``occlusion``: bands beside
        the depth discontinuities of ``range_m``, widest where the jump is, on the far
        side first; ``margin``: the left margin of a left image.
    fraction : float
        Target hole fraction in [0, 1]; 0 returns an all-valid mask.
    seed : int
        Seed of the random choices (ties are broken at random too).
    image, range_m : (H, W) array_like
        Needed by ``texture`` and ``occlusion``.

    Returns
    -------
    valid : (H, W) ndarray of bool
        False at the holes.

    Raises
    ------
    ValueError
        On an unknown model, a shape that is not two positive integers, a fraction
        outside [0, 1] (NaN included), a negative seed, or an ``image`` / ``range_m`` of
        another shape; ``TypeError`` when one is not a number.
    """
    shape, fraction, seed = _check_hole_args(shape, model, fraction, seed, image, range_m)
    h, w = shape
    n = h * w
    k = round(fraction * n)
    valid = np.ones(shape, bool)
    if k == 0:
        return valid
    rng = np.random.default_rng(seed)
    if model == "margin":
        cols = round(fraction * w)
        valid[:, :cols] = False
        return valid
    if model == "blobs":
        holes = np.zeros(shape, np.uint8)
        while np.count_nonzero(holes) < k:
            for _ in range(64):
                r = int(np.exp(rng.uniform(np.log(2), np.log(40))))
                cv2.circle(holes, (int(rng.integers(w)), int(rng.integers(h))), r, 1, -1)
                if np.count_nonzero(holes) >= k:
                    break
        return holes == 0
    if model == "dropout":
        score = rng.random(n)
    elif model == "texture":
        if image is None:
            raise ValueError("the `texture` hole model needs `image`")
        img = np.asarray(image, dtype=np.float32)
        log = laplacian_of_gaussian(np.ascontiguousarray(img), 1.0)
        energy = cv2.boxFilter(log * log, -1, (9, 9))
        score = -energy.ravel().astype(np.float64) + 1e-12 * rng.random(n)
    else:  # occlusion
        if range_m is None:
            raise ValueError("the `occlusion` hole model needs `range_m`")
        r = np.nan_to_num(np.asarray(range_m, dtype=np.float64), nan=np.inf)
        far = np.zeros(shape, bool)
        for axis in (0, 1):
            a, b = np.moveaxis(r, axis, 0)[:-1], np.moveaxis(r, axis, 0)[1:]
            with np.errstate(invalid="ignore"):
                jump = np.abs(a - b) > 0.05 * np.minimum(a, b)
            fa, fb = np.moveaxis(far, axis, 0)[:-1], np.moveaxis(far, axis, 0)[1:]
            fa |= jump & (a > b)
            fb |= jump & (b > a)
        if not far.any():  # no discontinuity: fall back to blobs
            return make_holes(shape, "blobs", fraction, seed=seed)
        dist = ndi.distance_transform_edt(~far)
        score = -dist.ravel() + 1e-6 * rng.random(n)
    order = np.argsort(-score, kind="stable")
    flat = valid.ravel()
    flat[order[:k]] = False
    return flat.reshape(shape)
