"""Filling the holes a stereo matcher leaves in a range (or disparity) map."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage as ndi

from rangescale._validate import check_choice


def _nearest(values: NDArray[np.float64], valid: NDArray[np.bool_]) -> NDArray[np.float64]:
    # The exact Euclidean nearest valid pixel, in linear time.
    _, (ri, ci) = ndi.distance_transform_edt(~valid, return_indices=True)
    return values[ri, ci]


def _inpaint(values: NDArray[np.float64], valid: NDArray[np.bool_]) -> NDArray[np.float64]:
    # cv2.inpaint wants 8-bit or float32 with one channel; float32 keeps the range values.
    out = cv2.inpaint(np.where(valid, values, 0).astype(np.float32),
                      (~valid).astype(np.uint8), 5, cv2.INPAINT_TELEA)
    return out.astype(np.float64)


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
        ``"inpaint"``: OpenCV's Telea inpainting (radius 5). ``"diffusion"``: a smooth
        membrane by push-pull over a pyramid (no nearest-neighbour seams).

    Returns
    -------
    filled : (H, W) ndarray of float64
        Valid pixels unchanged.

    Raises
    ------
    ValueError
        On an unknown method (the known ones are listed), mismatched shapes, or when no
        pixel is valid.

    Examples
    --------
    >>> fill_holes(np.array([[1.0, np.nan, np.nan, 4.0]])).tolist()
    [[1.0, 1.0, 4.0, 4.0]]
    """
    check_choice(method, FILL_METHODS, "method")
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or v.size == 0:
        raise ValueError(f"`values` must be a non-empty 2-D array, got shape {v.shape}")
    ok = (np.isfinite(v) & (v > 0)) if valid is None else np.asarray(valid, dtype=bool)
    if ok.shape != v.shape:
        raise ValueError(f"`valid` must have the shape of `values` {v.shape}, got {ok.shape}")
    ok = ok & np.isfinite(v)
    if not ok.any():
        raise ValueError("`values` has no valid pixel to fill from")
    if ok.all():
        return v.copy()
    return np.where(ok, v, FILL_METHODS[method](v, ok))
