"""Pinhole cameras and rectified stereo rigs in the OpenCV convention.

x points right, y down, the camera looks down +z; pixel centres sit at integer coordinates.
This is the one module that :mod:`scenes` imports from :mod:`rangescale`.

Depth and range are different things here: *depth* ``Z`` is the planar distance along the
optical axis, *range* ``R`` the distance from the camera centre along the pixel's ray::

    R = Z * sqrt(1 + ((u - cx) / fx)**2 + ((v - cy) / fy)**2)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rangescale._validate import positive


def _integer(value, name: str, **kwargs) -> int:
    """``positive(value, name, integer=True, ...)``, with NaN and inf a ``ValueError``
    (``positive`` calls them non-integral, a ``TypeError``)."""
    if isinstance(value, float | np.floating) and not np.isfinite(value):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    return int(positive(value, name, integer=True, **kwargs))


def _finite(value, name: str) -> float:
    """``value`` as a finite float (any sign), or a ``TypeError`` / ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"`{name}` must be a real number, got {value!r} "
                        f"({type(value).__name__})")
    if not np.isfinite(value):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    return float(value)


def _real_array(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """``values`` as a float64 array, or a ``TypeError`` naming ``name`` when it is not
    real-valued (complex, strings, objects, ``None``): no imaginary part silently dropped."""
    a = np.asarray(values)
    if a.dtype.kind not in "buif":
        raise TypeError(f"`{name}` must be a real-valued array, got dtype {a.dtype}")
    return a.astype(np.float64, copy=False)


def _bool_array(values: ArrayLike, name: str) -> NDArray[np.bool_]:
    """``values`` as a bool mask: bool, or integers that are all 0 or 1; else a
    ``TypeError`` (a float or string mask is a mistake, not a mask)."""
    a = np.asarray(values)
    if a.dtype.kind == "b":
        return a
    if a.dtype.kind in "ui" and ((a == 0) | (a == 1)).all():
        return a.astype(bool)
    raise TypeError(f"`{name}` must be a boolean mask, got dtype {a.dtype}")


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics of an undistorted pinhole camera.

    Parameters
    ----------
    fx, fy : float
        Focal lengths in pixels.
    cx, cy : float
        Principal point in pixels (OpenCV convention: the first pixel's centre is 0).
    width, height : int
        Image size in pixels.

    Raises
    ------
    ValueError
        When a focal length is not positive and finite, the principal point not finite,
        or the size not a positive integer; ``TypeError`` when one is not a number.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        # Normalised once (frozen dataclass): floats for the intrinsics, ints for the size.
        for name in ("fx", "fy"):
            object.__setattr__(self, name, positive(getattr(self, name), name))
        for name in ("cx", "cy"):
            object.__setattr__(self, name, _finite(getattr(self, name), name))
        for name in ("width", "height"):
            object.__setattr__(self, name, _integer(getattr(self, name), name))

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)``."""
        return (self.height, self.width)

    @property
    def K(self) -> NDArray[np.float64]:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def rays(self) -> NDArray[np.float64]:
        """Per-pixel ray directions ``((u - cx) / fx, (v - cy) / fy, 1)`` in the camera
        frame, shape ``(height, width, 3)``: a point at depth ``Z`` is ``Z * rays``."""
        u = (np.arange(self.width) - self.cx) / self.fx
        v = (np.arange(self.height) - self.cy) / self.fy
        return np.stack(np.broadcast_arrays(u[None, :], v[:, None],
                                            np.ones((self.height, self.width))), -1)

    def ray_norm(self) -> NDArray[np.float64]:
        """Per-pixel factor ``R / Z``, shape ``(height, width)``."""
        u = (np.arange(self.width) - self.cx) / self.fx
        v = (np.arange(self.height) - self.cy) / self.fy
        return np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2)

    def depth_to_range(self, depth: ArrayLike) -> NDArray[np.float64]:
        """Range along each pixel's ray from planar depth, shape ``(height, width)``."""
        depth = self._image(depth, "depth")
        return depth * self.ray_norm()

    def range_to_depth(self, range_m: ArrayLike) -> NDArray[np.float64]:
        """Planar depth from range along each pixel's ray, shape ``(height, width)``."""
        range_m = self._image(range_m, "range_m")
        return range_m / self.ray_norm()

    def project(self, points: ArrayLike) -> NDArray[np.float64]:
        """Project camera-frame points ``(N, 3)`` to pixel coordinates ``(N, 2)`` as (u, v).

        Points at or behind the camera (``z <= 0``) give NaN.
        """
        p = _real_array(points, "points")
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"`points` must have shape (N, 3), got {p.shape}")
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(z > 0, self.fx * p[:, 0] / z + self.cx, np.nan)
            v = np.where(z > 0, self.fy * p[:, 1] / z + self.cy, np.nan)
        return np.stack([u, v], axis=1)

    def _image(self, values: ArrayLike, name: str) -> NDArray[np.float64]:
        a = _real_array(values, name)
        if a.shape != self.shape:
            raise ValueError(f"`{name}` must have shape {self.shape}, got {a.shape}")
        return a


@dataclass(frozen=True)
class StereoRig:
    """A rectified stereo pair: two identical pinhole cameras, the right one ``baseline``
    metres along the left camera's +x axis.

    Disparity ``d = u_left - u_right = fx * baseline / Z``.

    Raises
    ------
    TypeError
        When ``camera`` is not a :class:`PinholeCamera` or ``baseline`` not a number.
    ValueError
        When ``baseline`` is not positive and finite.
    """

    camera: PinholeCamera
    baseline: float

    def __post_init__(self) -> None:
        if not isinstance(self.camera, PinholeCamera):
            raise TypeError(f"`camera` must be a PinholeCamera, got "
                            f"{type(self.camera).__name__}")
        object.__setattr__(self, "baseline", positive(self.baseline, "baseline"))

    @property
    def fx(self) -> float:
        return self.camera.fx

    def disparity_to_depth(self, disparity: ArrayLike) -> NDArray[np.float64]:
        """Planar depth ``Z = fx * B / d``; non-positive or non-finite disparity gives NaN
        (an infinite disparity is no point at zero depth)."""
        d = _real_array(disparity, "disparity")
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(np.isfinite(d) & (d > 0), self.camera.fx * self.baseline / d,
                            np.nan)

    def depth_to_disparity(self, depth: ArrayLike) -> NDArray[np.float64]:
        """Disparity ``d = fx * B / Z``; non-positive or non-finite depth gives NaN."""
        z = _real_array(depth, "depth")
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(np.isfinite(z) & (z > 0), self.camera.fx * self.baseline / z,
                            np.nan)


def range_from_disparity(disparity: ArrayLike, rig: StereoRig) -> NDArray[np.float64]:
    """Range along each pixel's ray from a left-image disparity map.

    Parameters
    ----------
    disparity : (H, W) array_like
        Disparity in pixels; non-positive, NaN or infinite values are invalid and give NaN.
    rig : StereoRig
        The rig whose left camera the map belongs to.

    Returns
    -------
    range_m : (H, W) ndarray of float64
        ``R = fx * B / d * sqrt(1 + ((u - cx) / fx)**2 + ((v - cy) / fy)**2)``.

    Raises
    ------
    ValueError
        When ``disparity`` does not have the camera's shape ``(height, width)``.
    TypeError
        When ``rig`` is not a :class:`StereoRig` or ``disparity`` is not real-valued.
    """
    if not isinstance(rig, StereoRig):
        raise TypeError(f"`rig` must be a StereoRig, got {type(rig).__name__}")
    d = rig.camera._image(disparity, "disparity")
    return rig.camera.depth_to_range(rig.disparity_to_depth(d))


def disparity_from_range(range_m: ArrayLike, rig: StereoRig) -> NDArray[np.float64]:
    """Left-image disparity from range along each pixel's ray (inverse of
    :func:`range_from_disparity`); non-positive or non-finite range gives NaN."""
    if not isinstance(rig, StereoRig):
        raise TypeError(f"`rig` must be a StereoRig, got {type(rig).__name__}")
    return rig.depth_to_disparity(rig.camera.range_to_depth(range_m))
