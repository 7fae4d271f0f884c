"""The detector protocol, and the paper's methods written to it.

A detector is any callable ``detect(image, range_m, *, fx, **params)``:

- ``image``: the left image, (H, W) float32 in [0, 1];
- ``range_m``: (H, W) float32 range in metres (distance along the ray), holes filled;
- ``fx``: the focal length in pixels;
- ``params``: the detector's own keyword arguments.

It returns an :class:`rangescale.EdgeResult` (recognition needs its ``orientation`` and
``magnitude``); an edge-only detector may return a bare (H, W) bool edge map instead,
which edge-quality experiments accept. :class:`Detector` states this as a
``typing.Protocol``. The built-in methods below follow it exactly, so a harness measures
a user's detector the same way as the paper's.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from rangescale._validate import as_image, at_unit, border_code, dtype_max, positive
from rangescale.baselines import baseline_edges
from rangescale.edges import (
    HIGH_QUANTILE,
    LOW_RATIO,
    EdgeResult,
    _check_thresholds,
    _detect,
    detect_edges,
)
from rangescale.lindeberg import _select
from rangescale.scale import ScaleBank, scale_from_range

#: The paper's smoothing scale as a fraction of the sought object's diameter:
#: ``K = fx * SIZE_FRACTION * D`` (section 4: K from the known object size).
SIZE_FRACTION = 0.25


@runtime_checkable
class Detector(Protocol):
    """``detect(image, range_m, *, fx, **params) -> EdgeResult | (H, W) bool array``."""

    def __call__(self, image: NDArray[np.float32], range_m: NDArray[np.float32], *,
                 fx: float, **params) -> EdgeResult | NDArray[np.bool_]: ...


def _bank(bank: ScaleBank | None) -> ScaleBank:
    if bank is not None and not isinstance(bank, ScaleBank):
        raise TypeError(f"`bank` must be a ScaleBank, got {type(bank).__name__}")
    return bank or ScaleBank()


def _check_range(range_m, shape: tuple[int, ...]) -> None:
    """The protocol's ``range_m``: real, of the image's shape. The harness fills its holes;
    a pixel that is still NaN, infinite or not positive is an invalid range, which
    :func:`rangescale.scale_from_range` smooths at the bank's largest scale (never a NaN
    scale)."""
    r = np.asarray(range_m)
    if r.dtype.kind not in "buif":
        raise TypeError(f"`range_m` must be a real-valued array, got dtype {r.dtype}")
    if r.shape != tuple(shape):
        raise ValueError(f"`range_m` must have the image's shape {tuple(shape)}, got "
                         f"{r.shape}")


def _rule(high_quantile: float | None, low_ratio: float,
          high_threshold: float | None) -> dict:
    """``detect_edges`` keywords of a threshold rule: the frame's ``high_quantile`` of the
    normalised magnitude (adaptive; :data:`rangescale.edges.HIGH_QUANTILE` when neither is
    given), or ``high_threshold`` on it (absolute: an ideal step of contrast c gives
    sigma |grad| = c / sqrt(2 pi)); low is ``low_ratio`` times high."""
    if high_threshold is None:
        return {"high_quantile": HIGH_QUANTILE if high_quantile is None else high_quantile,
                "low_ratio": low_ratio}
    if high_quantile is not None:
        raise ValueError(f"give `high_quantile` or `high_threshold`, not both; got "
                         f"{high_quantile!r} and {high_threshold!r}")
    return {"high_threshold": high_threshold, "low_ratio": low_ratio}


def constant_scale(image, range_m, *, fx: float, sigma: float, bank: ScaleBank | None = None,
                   high_quantile: float | None = None, low_ratio: float = LOW_RATIO,
                   high_threshold: float | None = None) -> EdgeResult:
    """Canny at one constant ``sigma`` (pixels); range is not used. ``high_threshold``,
    when given, replaces the quantile rule by an absolute one (see :func:`variable_scale`)."""
    positive(fx, "fx")  # unused, but part of the protocol: a bad value is still a bug
    return detect_edges(image, positive(sigma, "sigma"), bank=_bank(bank),
                        **_rule(high_quantile, low_ratio, high_threshold))


def variable_scale(image, range_m, *, fx: float, diameter: float,
                   size_fraction: float = SIZE_FRACTION, bank: ScaleBank | None = None,
                   high_quantile: float | None = None, low_ratio: float = LOW_RATIO,
                   high_threshold: float | None = None) -> EdgeResult:
    """Olson's method: Canny at ``sigma = K / R`` with ``K = fx * size_fraction * diameter``.

    ``diameter`` is the sought object's diameter in metres; sigma is clamped to the bank.
    Thresholds: high is the frame's ``high_quantile`` of the sigma-normalised magnitude,
    or, when ``high_threshold`` is given, that absolute value (which does not move with
    what else the frame holds); low is ``low_ratio`` times high.
    """
    K = positive(fx, "fx") * positive(size_fraction, "size_fraction") * positive(
        diameter, "diameter")
    _check_range(range_m, np.shape(image))
    bank = _bank(bank)
    scale = scale_from_range(range_m, K, bank=bank)
    return detect_edges(image, scale.sigma, bank=bank,
                        **_rule(high_quantile, low_ratio, high_threshold))


def lindeberg(image, range_m, *, fx: float, bank: ScaleBank | None = None,
              high_quantile: float | None = None, low_ratio: float = LOW_RATIO,
              high_threshold: float | None = None) -> EdgeResult:
    """Lindeberg's scale selection (from the image alone, range unused), then Canny
    (thresholds as in :func:`variable_scale`)."""
    positive(fx, "fx")
    bank = _bank(bank)
    rule = _rule(high_quantile, low_ratio, high_threshold)
    _, high, _, high_quantile, low_ratio = _check_thresholds(
        None, rule.get("high_threshold"), False, rule.get("high_quantile", HIGH_QUANTILE),
        rule["low_ratio"])
    img = as_image(image)
    unit, img = at_unit(img)  # as in detect_edges: filtered near unit magnitude
    border = border_code("nearest")
    # The scale selection and the edges use the same level responses: filtered once.
    sigma, levels = _select(img, bank, 0.5, border)
    return _detect(img, sigma, None, bank, border, None,
                   None if high is None else high / (dtype_max(image) / unit), False,
                   high_quantile, low_ratio, levels=levels, unit=unit)


def classical(image, range_m, *, fx: float, operator: str = "sobel",
              quantile: float = 0.9) -> NDArray[np.bool_]:
    """A classical operator's binary edges (:func:`rangescale.baseline_edges`); edges only."""
    positive(fx, "fx")
    return baseline_edges(image, operator, quantile=quantile)


def check_output(result: object, shape: tuple[int, int], *, need_gradients: bool,
                 name: str = "detector") -> EdgeResult | NDArray[np.bool_]:
    """Return a detector's ``result`` if it keeps the protocol, else raise.

    ``need_gradients``: only an :class:`EdgeResult` will do (recognition); otherwise a
    (H, W) bool array is accepted too. ``TypeError`` for the wrong kind of result, shape
    or dtype; ``ValueError`` for NaN or infinite magnitudes or gradients (what would
    otherwise fail later, in the recognizer, without the detector's name).
    """
    if isinstance(result, EdgeResult):
        for field in ("edges", "magnitude", "gx", "gy"):
            a = np.asarray(getattr(result, field))
            if a.shape != shape:
                raise TypeError(f"{name} returned an EdgeResult whose `{field}` has shape "
                                f"{a.shape}, expected {shape}")
            if field == "edges":
                if a.dtype != np.bool_:
                    raise TypeError(f"{name} returned an EdgeResult whose `edges` is "
                                    f"{a.dtype}, expected bool")
            elif a.dtype.kind not in "uif":
                raise TypeError(f"{name} returned an EdgeResult whose `{field}` is "
                                f"{a.dtype}, expected real numbers")
            elif not np.isfinite(a).all():
                bad = int(np.count_nonzero(~np.isfinite(a)))
                raise ValueError(f"{name} returned an EdgeResult whose `{field}` holds NaN "
                                 f"or infinite values ({bad} pixels)")
        return result
    if need_gradients:
        raise TypeError(f"{name} returned {type(result).__name__}; recognition needs a "
                        "rangescale.EdgeResult (orientation and magnitude)")
    a = np.asarray(result) if isinstance(result, np.ndarray) else None
    if a is None or a.dtype != np.bool_ or a.shape != shape:
        what = (f"an array of {a.dtype} {a.shape}" if a is not None
                else type(result).__name__)
        raise TypeError(f"{name} returned {what}; expected a rangescale.EdgeResult or a "
                        f"bool edge map of shape {shape}")
    return a
