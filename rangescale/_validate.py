"""Argument checks shared by the public functions: validate at the door, once.

One dtype rule for the whole package: images are converted with
``skimage.util.img_as_float32`` (integers scaled to [0, 1] by their dtype's range, floats
kept as they are), and all filtering runs in float32, OpenCV's fast path. 64-bit integer
images are refused, as scikit-image refuses them.

One magnitude rule: an image's largest ``|value|`` must be 0 or lie in
``[IMAGE_MIN, IMAGE_MAX]`` (2**-60 to 2**60), where its squared responses (gradient
energy, Foerstner's ``w``, SSD costs) still fit float32. Within it, the detectors whose
arithmetic has a fixed floor or squares the data (:func:`rangescale.detect_edges`,
:func:`rangescale.foerstner`, :func:`rangescale.stereo_match`) filter the image scaled
by the power of two of :func:`unit_factor` and scale their results back, so that what
they find does not depend on the image's scale.
"""

from __future__ import annotations

import math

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
    peak = _peak(out)
    if peak > IMAGE_MAX or 0 < peak < IMAGE_MIN:
        raise ValueError(f"The parameter `{name}` peaks at |value| {peak:.3g}; an image "
                         f"must be all 0 or peak within [{IMAGE_MIN:.3g}, {IMAGE_MAX:.3g}] "
                         "(its squared responses must fit float32): rescale it, e.g. to "
                         "[0, 1]")
    return out


#: Bounds of an image's largest ``|value|`` (see the module docstring): 2**-60 and 2**60.
IMAGE_MIN = 2.0**-60
IMAGE_MAX = 2.0**60
#: Images whose largest ``|value|`` lies in ``[2**-4, 2**4]`` are filtered as they are
#: (every image in [0, 1] with some contrast): their results stay bit for bit those of
#: the unscaled arithmetic.
_UNSCALED = (2.0**-4, 2.0**4)


def _peak(image: NDArray) -> float:
    return max(-float(image.min()), float(image.max()))


def unit_factor(*images: NDArray[np.float32]) -> float:
    """The power of two that brings the largest ``|value|`` of ``images`` into
    [0.5, 1): 1.0 when it already lies in ``[1/16, 16]`` or every image is 0.

    Multiplying float32 data by a power of two is exact, and so is every sum, product and
    comparison made of it afterwards: a detector run on ``image * f`` gives the results
    of ``image`` scaled by ``f`` (its magnitudes) or unchanged (its positions), except
    where a fixed floor (``tr N > 1e-12``) or float32's range would have cut in.

    Examples
    --------
    >>> unit_factor(np.full((2, 2), 1e-6, np.float32)) == 2.0**19  # 1e-6 = 0.52 * 2**-19
    True
    >>> unit_factor(np.ones((2, 2), np.float32))
    1.0
    """
    peak = max(_peak(a) for a in images)
    if peak == 0 or _UNSCALED[0] <= peak <= _UNSCALED[1]:
        return 1.0
    return math.ldexp(1.0, -math.frexp(peak)[1])



def at_unit(*images: NDArray[np.float32]) -> tuple:
    """``(unit, *scaled)``: :func:`unit_factor` of ``images`` and each image multiplied by
    it (exact; the same arrays when it is 1), for a detector to filter near unit
    magnitude and scale its results back by ``1 / unit``.

    Examples
    --------
    >>> unit, scaled = at_unit(np.full((2, 2), 1e-6, np.float32))
    >>> unit == 2.0**19 and float(scaled[0, 0]) == float(np.float32(1e-6) * np.float32(2.0**19))
    True
    """
    unit = unit_factor(*images)
    if unit == 1.0:
        return (unit, *images)
    factor = np.float32(unit)
    return (unit, *(a * factor for a in images))

def check_bool(value, name: str) -> bool:
    """``value`` as a bool if it is one (Python's or numpy's), else a ``TypeError``
    naming the argument: ``"no"`` or ``1`` are not booleans (``bool("no")`` is True)."""
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"`{name}` must be a bool, got {value!r} ({type(value).__name__})")
    return bool(value)


def dtype_max(image: ArrayLike) -> float:
    """The value that ``img_as_float32`` maps to 1.0 (1 for float and bool images)."""
    dt = np.asarray(image).dtype
    return float(np.iinfo(dt).max) if dt.kind in "ui" else 1.0


#: Smallest Gaussian scale accepted, in pixels. A sampled Gaussian of standard deviation
#: ``s`` puts ``exp(-1 / (2 s**2))`` of its centre weight on each neighbour: 0.39% (one
#: grey level of an 8-bit image) at 0.3 px, and a derivative kernel below it is a
#: difference of two taps that underflow (at 0.02 px they are exactly zero, and the
#: normalised kernel is NaN). Below 0.3 px a Gaussian is a delta to the data's precision.
SIGMA_MIN = 0.3
#: Largest scale of a :class:`rangescale.ScaleBank` (and of any scale not tied to an
#: image), in pixels: its kernel has ``2 * 4 * 1024 + 1`` taps, more than any camera
#: image is wide. For an image the bound is tighter, see :func:`sigma_bound`.
SIGMA_MAX = 1024.0


#: The bound of :func:`sigma_bound` for the smallest images: a bank's default scales
#: (up to 4 px) stay usable on a tiny test image, at a trivial cost.
SIGMA_BOUND_FLOOR = 16.0


def sigma_bound(shape: tuple[int, ...]) -> float:
    """Largest constant ``sigma`` accepted for an image of ``shape``: ``max(H, W)`` (at
    least :data:`SIGMA_BOUND_FLOOR`), and at most :data:`SIGMA_MAX`.

    A kernel cut at ``4 sigma`` is then at most four times the image's size; a wider
    Gaussian only smears the border extension over the whole image (and a ``sigma`` of
    ``1e9`` would ask for a kernel of 8e9 taps).
    """
    return float(min(max(*shape, SIGMA_BOUND_FLOOR), SIGMA_MAX))


def check_sigma(value, name: str = "sigma", shape: tuple[int, ...] | None = None) -> float:
    """Return a scalar scale as a float in ``[SIGMA_MIN, sigma_bound(shape)]``, or raise.

    ``TypeError`` when it is not a real number, ``ValueError`` when it is NaN, infinite or
    out of bounds; messages name the argument and the value.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    s = positive(value, name)
    hi = SIGMA_MAX if shape is None else sigma_bound(shape)
    if not SIGMA_MIN <= s <= hi:
        where = "" if shape is None else f" for an image of shape {tuple(shape)}"
        raise ValueError(f"`{name}` must be between {SIGMA_MIN} and {hi:g} pixels{where}, "
                         f"got {value!r}")
    return s


def as_sigma(sigma: float | ArrayLike, shape: tuple[int, int],
             name: str = "sigma") -> float | NDArray[np.float32]:
    """Return a scale for an image of ``shape``: a float, or a float32 (H, W) map.

    A scalar must lie in ``[SIGMA_MIN, sigma_bound(shape)]`` (see :func:`check_sigma`).
    A :class:`rangescale.ScaleMap` stands for its ``sigma``. A map must have the image's
    shape, a real dtype, and be finite and positive everywhere; its bounds are those of
    the bank it is clamped to, so it is not bounded here.
    """
    # A ScaleMap by its shape, not its class: rangescale.scale imports this module.
    if hasattr(sigma, "sigma") and hasattr(sigma, "n_below"):
        sigma = sigma.sigma
    if np.ndim(sigma) == 0:
        if not isinstance(sigma, np.ndarray | np.generic | int | float):
            raise TypeError(f"`{name}` must be a number or an array, got {sigma!r} "
                            f"({type(sigma).__name__})")
        return check_sigma(sigma, name, shape)
    a = np.asarray(sigma)
    if a.dtype.kind not in "uif":
        raise TypeError(f"`{name}` must be a real-valued array, got dtype {a.dtype}")
    if a.shape != tuple(shape):
        raise ValueError(f"`{name}` must be a float or have the image's shape {shape}, "
                         f"got shape {a.shape}")
    a = np.ascontiguousarray(a, dtype=np.float32)
    if not np.isfinite(a).all():
        raise ValueError(f"`{name}` contains NaN or infinite values")
    if (a <= 0).any():
        raise ValueError(f"`{name}` must be positive everywhere, got minimum {a.min()!r}")
    return a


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
        if isinstance(value, float | np.floating) and not np.isfinite(value):
            raise ValueError(f"`{name}` must be finite, got {value!r}")
        if isinstance(value, float | np.floating) and not float(value).is_integer():
            raise TypeError(f"`{name}` must be an integer, got {value!r}")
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
