"""Edge salience with range (paper section 6): length, strength and straightness of
chains, each in an image version and a range-normalised one.

For chain pixel ``i`` with step weight ``s_i`` (half of each adjacent step, 1 or sqrt 2
pixels, so that a chain's weights sum to its length), magnitude ``m_i``, gradient
direction ``theta_i`` and range ``R_i``::

    length_px   = sum s_i                 length_m    = sum s_i R_i / fx
    strength_px = sum m_i s_i             strength_m  = sum m_i s_i R_i / fx
    curvature_px = mean |d theta| / step  curvature_m = mean |d theta| / (step R / fx)

``curvature_m`` is the world curvature (rad per metre): the same bend seen farther away
turns faster per pixel, so dividing by the step's world length makes it range-free.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rangescale._validate import positive
from rangescale.chains import Chains


def _on_chains(chains: Chains, values: ArrayLike, name: str) -> NDArray[np.float64]:
    """``values`` along the chains as float64, or raise: it must be a real 2-D map that
    holds every chain pixel and is finite on them."""
    a = np.asarray(values)
    if a.dtype.kind not in "buif":
        raise TypeError(f"`{name}` must be a real-valued (H, W) array, got dtype {a.dtype}")
    if a.ndim != 2:
        raise ValueError(f"`{name}` must be a 2-D array, got shape {a.shape}")
    if len(chains.rows) and (chains.rows.max() >= a.shape[0] or
                             chains.cols.max() >= a.shape[1]):
        raise ValueError(f"`{name}` of shape {a.shape} does not hold the chains (pixel "
                         f"({int(chains.cols.max())}, {int(chains.rows.max())}))")
    out = a[chains.rows, chains.cols].astype(np.float64)
    if not np.isfinite(out).all():
        raise ValueError(f"`{name}` must be finite on the chains")
    return out


@dataclass(frozen=True)
class Salience:
    """Salience measures of K chains; (K,) float arrays (see the module docstring).

    Attributes
    ----------
    length_px, length_m : (K,) ndarray
        Length in pixels and in metres.
    strength_px, strength_m : (K,) ndarray
        Gradient magnitude summed over the pixel length and over the world length.
    curvature_px, curvature_m : (K,) ndarray
        Mean change of gradient direction per pixel and per metre (rad); NaN for chains
        of fewer than 3 pixels and for junction clusters.
    range_m : (K,) ndarray
        Median range along the chain.
    """

    length_px: NDArray[np.float64]
    length_m: NDArray[np.float64]
    strength_px: NDArray[np.float64]
    strength_m: NDArray[np.float64]
    curvature_px: NDArray[np.float64]
    curvature_m: NDArray[np.float64]
    range_m: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.length_px)

    def to_dict(self) -> dict[str, NDArray[np.float64]]:
        """The measures by name, in field order (for tables)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def chain_salience(chains: Chains, magnitude: ArrayLike, orientation: ArrayLike,
                   range_m: ArrayLike, fx: float) -> Salience:
    """Salience measures of every chain.

    Parameters
    ----------
    chains : Chains
        From :func:`rangescale.chains.link_edges`.
    magnitude, orientation : (H, W) array_like
        Gradient magnitude and direction (radians) of the edge map the chains came from.
    range_m : (H, W) array_like
        Range in metres; finite and positive on the chains.
    fx : float
        Focal length in pixels.

    Returns
    -------
    Salience
        Arrays of length ``len(chains)``.

    See Also
    --------
    rangescale.chains.link_edges : the chains.

    Examples
    --------
    A straight 20-pixel line at 8 m seen with fx = 512 is 20 * 8 / 512 m long, and not
    curved:

    >>> from rangescale.chains import link_edges
    >>> e = np.zeros((5, 30), bool); e[2, 5:25] = True
    >>> s = chain_salience(link_edges(e), np.ones(e.shape), np.zeros(e.shape),
    ...                    np.full(e.shape, 8.0), 512.0)
    >>> float(s.length_px[0]), float(s.length_m[0]), float(s.curvature_m[0])
    (20.0, 0.3125, 0.0)
    """
    if not isinstance(chains, Chains):
        raise TypeError(f"`chains` must be Chains (from link_edges), got "
                        f"{type(chains).__name__}")
    fx = positive(fx, "fx")
    r = _on_chains(chains, range_m, "range_m")
    if (r <= 0).any():
        raise ValueError("`range_m` must be finite and positive on the chains (fill holes)")
    m = _on_chains(chains, magnitude, "magnitude")
    th = _on_chains(chains, orientation, "orientation")
    shapes = {n: np.shape(a) for n, a in (("magnitude", magnitude),
                                          ("orientation", orientation), ("range_m", range_m))}
    if len(set(shapes.values())) > 1:
        raise ValueError(f"`magnitude`, `orientation` and `range_m` must have one shape, "
                         f"got {shapes}")
    k = len(chains)
    label = chains.label
    n = label.size
    same = np.zeros(max(n - 1, 0), bool)
    if n > 1:
        same = (label[1:] == label[:-1]) & ~chains.junction[label[1:]]
    step = np.hypot(np.diff(chains.rows), np.diff(chains.cols)).astype(np.float64)
    step = np.where(same, step, 0.0)
    weight = np.zeros(n)
    weight[:-1] += 0.5 * step
    weight[1:] += 0.5 * step
    # Every pixel counts at least one pixel length (isolated pixels, junction clusters).
    weight = np.where(weight > 0, weight, 1.0)
    ends = np.r_[True, ~same] | np.r_[~same, True]
    weight = np.where(ends & (weight < 1.0), weight + 0.5, weight)
    world = weight * r / fx

    def per_chain(values):
        return np.bincount(label, values, minlength=k)

    dtheta = np.abs(np.angle(np.exp(1j * np.diff(th)))) if n > 1 else np.zeros(0)
    steps_r = 0.5 * (r[1:] + r[:-1]) if n > 1 else np.zeros(0)
    seg = label[1:][same] if n > 1 else np.zeros(0, np.intp)
    count = np.bincount(seg, minlength=k).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        curv_px = np.bincount(seg, (dtheta / step)[same] if n > 1 else [], minlength=k) / count
        curv_m = np.bincount(seg, (dtheta / (step * steps_r / fx))[same] if n > 1 else [],
                             minlength=k) / count
    short = (chains.sizes < 3) | chains.junction
    curv_px[short] = np.nan
    curv_m[short] = np.nan
    order = np.lexsort((r, label))
    mid = chains.start[:-1] + chains.sizes // 2
    median_r = r[order][np.minimum(mid, n - 1)] if n else np.zeros(0)
    return Salience(per_chain(weight), per_chain(world), per_chain(m * weight),
                    per_chain(m * world), curv_px, curv_m, median_r)
