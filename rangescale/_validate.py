"""Argument checks shared by the public functions: validate at the door, once.

One dtype rule for the whole package: images are converted with
``skimage.util.img_as_float32`` (integers scaled to [0, 1] by their dtype's range, floats
kept as they are), and all filtering runs in float32, OpenCV's fast path. 64-bit integer
images are refused, as scikit-image refuses them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from skimage.util import img_as_float32

_OPENCV_BORDERS = {"nearest": 1, "reflect": 2, "mirror": 4, "constant": 0}  # cv2.BORDER_*


def as_image(image: ArrayLike, name: str = "image") -> NDArray[np.float32]:
    """Return ``image`` as a C-contiguous float32 (H, W) array, or raise.

    Raises ``TypeError`` for unsupported dtypes and ``ValueError`` for a wrong ndim, an
    empty array, or non-finite values.
    """
    a = np.asarray(image)
    if a.dtype.kind == "c":
        raise TypeError(f"`{name}` has complex dtype {a.dtype}; pass the real part or the "
                        "magnitude explicitly")
    if a.dtype.kind not in "buif":
        raise TypeError(f"`{name}` has unsupported dtype {a.dtype}; use an integer, bool "
                        "or float image")
    if a.dtype.kind in "ui" and a.dtype.itemsize == 8:
        raise TypeError(f"64-bit integer images are not supported (`{name}` is {a.dtype})")
    if a.ndim != 2:
        raise ValueError(f"The parameter `{name}` must be a 2-dimensional array, got "
                         f"shape {a.shape}")
    if a.size == 0:
        raise ValueError(f"The parameter `{name}` must not be empty, got shape {a.shape}")
    out = np.ascontiguousarray(img_as_float32(a))
    if not np.isfinite(out).all():
        raise ValueError(f"The parameter `{name}` contains NaN or infinite values")
    return out


def dtype_max(image: ArrayLike) -> float:
    """The value that ``img_as_float32`` maps to 1.0 (1 for float and bool images)."""
    dt = np.asarray(image).dtype
    return float(np.iinfo(dt).max) if dt.kind in "ui" else 1.0


def as_sigma(sigma: float | ArrayLike, shape: tuple[int, int],
             name: str = "sigma") -> float | NDArray[np.float32]:
    """Return a positive float, or a positive finite float32 array of ``shape``."""
    if np.ndim(sigma) == 0:
        try:
            s = float(sigma)
        except (TypeError, ValueError):
            raise TypeError(f"`{name}` must be a number or an array, got {sigma!r}") from None
        if not np.isfinite(s) or s <= 0:
            raise ValueError(f"`{name}` must be positive and finite, got {s!r}")
        return s
    a = np.asarray(sigma, dtype=np.float32)
    if a.shape != shape:
        raise ValueError(f"`{name}` must be a float or have the image's shape {shape}, "
                         f"got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"`{name}` contains NaN or infinite values")
    if (a <= 0).any():
        raise ValueError(f"`{name}` must be positive everywhere, got minimum {a.min()!r}")
    return np.ascontiguousarray(a)


def as_mask(mask: ArrayLike | None, shape: tuple[int, int],
            name: str = "mask") -> NDArray[np.bool_] | None:
    if mask is None:
        return None
    m = np.asarray(mask)
    if m.shape != shape:
        raise ValueError(f"`{name}` must have the image's shape {shape}, got {m.shape}")
    return m.astype(bool, copy=False)


def border_code(mode: str) -> int:
    """OpenCV border flag for a scikit-image/scipy style ``mode`` name."""
    try:
        return _OPENCV_BORDERS[mode]
    except KeyError:
        raise ValueError(f"Unknown `mode` {mode!r}; choose one of "
                         f"{sorted(_OPENCV_BORDERS)}") from None


def check_choice(value: str, choices, name: str) -> str:
    if value not in choices:
        raise ValueError(f"Unknown `{name}` {value!r}; choose one of {sorted(choices)}")
    return value


def positive(value, name: str, *, integer: bool = False, allow_zero: bool = False,
             maximum: float | None = None) -> float | int:
    """Return ``value`` as a finite positive float (or int), or raise.

    ``TypeError`` when it is not a real number (strings, ``None``, complex, arrays, and
    for ``integer=True`` also non-integral floats); ``ValueError`` when it is NaN,
    infinite, not positive (or negative, with ``allow_zero``) or above ``maximum``. Every
    message names the argument and the value.
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"`{name}` must be a real number, got {value!r} "
                        f"({type(value).__name__})")
    if integer:
        if isinstance(value, float | np.floating) and not float(value).is_integer():
            raise TypeError(f"`{name}` must be an integer, got {value!r}")
        if isinstance(value, float | np.floating) and not np.isfinite(value):
            raise ValueError(f"`{name}` must be finite, got {value!r}")
        out: float | int = int(value)
    else:
        out = float(value)
        if not np.isfinite(out):
            raise ValueError(f"`{name}` must be finite, got {value!r}")
    if out < 0 or (out == 0 and not allow_zero):
        bound = "non-negative" if allow_zero else "positive"
        raise ValueError(f"`{name}` must be {bound}, got {value!r}")
    if maximum is not None and out > maximum:
        raise ValueError(f"`{name}` must be at most {maximum}, got {value!r}")
    return out
