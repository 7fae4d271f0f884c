"""Straight edge segments from an edge map and its gradient orientations.

Edge pixels are grouped by gradient direction (with polarity) into line-support regions,
as in LSD: pixels whose direction falls in the same bin and that touch (8-connected) form
one region; a region that is thin along its principal axis is a segment. Two binnings
offset by half a bin keep a line whose direction sits on a bin border whole in one of them.
Everything is vectorised: scikit-image labels the regions of all bins of a binning at
once, ``np.bincount`` sums their moments, and k-d tree searches that return arrays find
the segments that continue one another.

Points are (x, y) = (column, row), as everywhere in :mod:`rangescale.recognition`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from skimage.measure import label

from rangescale._validate import positive
from rangescale.camera import _integer


def _edge_map(edges: ArrayLike, name: str = "edges") -> NDArray[np.bool_]:
    """``edges`` as a non-empty (H, W) bool map, or raise: ``TypeError`` unless it is
    bool, integer or float (a float map must be finite: NaN is not an answer to "is this
    an edge")."""
    a = np.asarray(edges)
    if a.dtype.kind not in "buif":
        raise TypeError(f"`{name}` must be a bool (H, W) edge map, got dtype {a.dtype}")
    if a.ndim != 2 or a.size == 0:
        raise ValueError(f"`{name}` must be a non-empty 2-D edge map, got shape {a.shape}")
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise ValueError(f"`{name}` contains NaN or infinite values")
    return a.astype(bool, copy=False)


def _values_at(values: ArrayLike, flat: NDArray[np.intp], shape: tuple[int, int],
               name: str) -> NDArray[np.float64]:
    """``values`` (an (H, W) real map of ``shape``) at the flat indices ``flat`` as
    float64, or raise when it is not real, has another shape, or is not finite there."""
    a = np.asarray(values)
    if a.dtype.kind not in "buif":
        raise TypeError(f"`{name}` must be a real-valued (H, W) array, got dtype {a.dtype}")
    if a.shape != shape:
        raise ValueError(f"`{name}` must have the shape of `edges` {shape}, got {a.shape}")
    out = np.ravel(a).take(flat).astype(np.float64)
    if not np.isfinite(out).all():
        raise ValueError(f"`{name}` is NaN or infinite at {int((~np.isfinite(out)).sum())} "
                         "edge pixels")
    return out


@dataclass(frozen=True)
class Segments:
    """N straight segments; arrays of length N (points as (x, y) = (col, row)).

    Attributes
    ----------
    centre : (N, 2) float
    direction : (N, 2) float
        Unit vector along the segment.
    normal_angle : (N,) float
        Mean gradient direction in radians (points from dark to light).
    length : (N,) float
        Extent along the direction, in pixels.
    thickness : (N,) float
        RMS distance of the pixels from the fitted line.
    support : (N,) int
        Number of edge pixels.
    strength : (N,) float
        Mean gradient magnitude of the pixels.
    """

    centre: NDArray[np.float64]
    direction: NDArray[np.float64]
    normal_angle: NDArray[np.float64]
    length: NDArray[np.float64]
    thickness: NDArray[np.float64]
    support: NDArray[np.int64]
    strength: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.length)

    def endpoints(self) -> NDArray[np.float64]:
        """(N, 2, 2): the two end points of each segment."""
        half = 0.5 * self.length[:, None] * self.direction
        return np.stack([self.centre - half, self.centre + half], axis=1)

    def take(self, index) -> Segments:
        """The segments at ``index`` (an index array or boolean mask), in its order."""
        return Segments(*(getattr(self, f)[index] for f in self.__dataclass_fields__))


def extract_segments(edges: ArrayLike, orientation: ArrayLike, magnitude: ArrayLike | None = None,
                     *, bins: int = 16, min_pixels: int = 5,
                     max_thickness: float = 1.0) -> Segments:
    """Straight segments in an edge map.

    Parameters
    ----------
    edges : (H, W) array_like of bool
    orientation : (H, W) array_like
        Gradient direction in radians (``atan2(gy, gx)``), as
        :attr:`rangescale.EdgeResult.orientation`.
    magnitude : (H, W) array_like, optional
        Gradient magnitude, for each segment's mean strength.
    bins : int
        Direction bins over the full circle (polarity kept); 16 gives 22.5 degrees.
    min_pixels : int
        Smallest region kept.
    max_thickness : float
        Largest RMS distance of a region's pixels from its line, in pixels.

    Returns
    -------
    Segments
        Ordered by binning, then bin, then the position of the region's first pixel
        (in 2 x 2 blocks, row-major: the order of ``cv2.connectedComponents``).

    See Also
    --------
    merge_collinear : join the pieces of one line.
    rangescale.ordnance.find_ordnance : pairs of segments as candidates.
    skimage.measure.label : the region labelling.

    Examples
    --------
    The top and bottom sides of a bright rectangle (rows 40-59, columns 30-169), on the
    rows just outside it, with their gradients pointing into it:

    >>> from rangescale import detect_edges
    >>> img = np.zeros((100, 200)); img[40:60, 30:170] = 1
    >>> res = detect_edges(img, 1.0)
    >>> seg = merge_collinear(extract_segments(res.edges, res.orientation))
    >>> sides = seg.take(seg.length > 100)
    >>> sides = sides.take(np.argsort(sides.centre[:, 1]))
    >>> sides.centre[:, 1].round().tolist(), np.degrees(sides.normal_angle).round().tolist()
    ([39.0, 60.0], [90.0, -90.0])
    """
    e = _edge_map(edges)
    bins = _integer(bins, "bins")
    if bins < 4:
        raise ValueError(f"`bins` must be an integer >= 4, got {bins!r}")
    min_pixels = _integer(min_pixels, "min_pixels")
    max_thickness = positive(max_thickness, "max_thickness")
    h, w = e.shape
    flat = np.flatnonzero(e)  # flat indices: 1-D gathers are much faster than 2-D ones
    # Only the edge pixels are read, checked and converted (float32 -> float64 is exact):
    # a NaN direction would land in an arbitrary bin, a NaN magnitude in every score.
    theta = _values_at(orientation, flat, e.shape, "orientation")
    m_edges = None if magnitude is None else _values_at(magnitude, flat, e.shape, "magnitude")
    if flat.size == 0:
        return _empty()
    rows, cols = np.divmod(flat, w)
    # Every (binning, bin) is labelled in one call per binning: scikit-image labels
    # 8-connected regions of equal value, so a pixel joins only neighbours of its own bin.
    # Regions are then put in a fixed order (binning, bin, then OpenCV's scan order: the
    # first 2 x 2 block a region touches), the order per-bin OpenCV labelling gave, so
    # that the segments, and everything built on them, do not depend on the labeller.
    block = (rows // 2) * ((w + 1) // 2) + cols // 2
    img = np.zeros((h, w), np.int32)
    pixels, labs, keys = [], [], []
    count = 0
    for o, offset in enumerate((0.0, 0.5)):
        b = (np.mod(theta + np.pi + offset * 2 * np.pi / bins, 2 * np.pi)
             * (bins / (2 * np.pi))).astype(np.int64) % bins
        img.ravel()[flat] = b + 1
        lab = label(img, background=0, connectivity=2).ravel().take(flat) - 1
        # Most regions are specks; drop them before any moment is summed.
        big = np.bincount(lab) >= min_pixels
        sel = np.flatnonzero(big.take(lab))
        n = int(big.sum())
        lab = (np.cumsum(big) - 1).take(lab.take(sel))
        first = np.full(n, np.iinfo(np.int64).max)
        np.minimum.at(first, lab, block.take(sel))
        region_bin = np.empty(n, np.int64)
        region_bin[lab] = b.take(sel)
        keys.append((np.full(n, o), region_bin, first))
        pixels.append(sel)
        labs.append(lab + count)
        count += n
    if count == 0:
        return _empty()
    order = np.lexsort(tuple(np.concatenate(k) for k in zip(*keys, strict=True))[::-1])
    rank = np.empty(count, np.int64)
    rank[order] = np.arange(count)
    # Pixels stay in raster order within each region, so every per-region sum adds the
    # same numbers in the same order as a per-bin labelling would.
    pix = np.concatenate(pixels)
    m = np.ones(pix.size) if m_edges is None else m_edges.take(pix)
    seg = _fit(rank.take(np.concatenate(labs)), count, cols.take(pix).astype(np.float64),
               rows.take(pix).astype(np.float64), theta.take(pix), m, min_pixels,
               max_thickness)
    return _empty() if seg is None else seg


def _fit(lab, n, x, y, theta, m, min_pixels, max_thickness) -> Segments | None:
    """Moments of the ``n`` regions ``lab`` (0 .. n-1) of the pixels (x, y); the regions
    that are large and thin enough, as segments in label order."""
    count = np.bincount(lab, minlength=n).astype(np.float64)
    keep = count >= min_pixels
    if not keep.any():
        return None
    sx, sy = np.bincount(lab, x, n), np.bincount(lab, y, n)
    c = np.maximum(count, 1)
    mx, my = sx / c, sy / c
    dx, dy = x - mx.take(lab), y - my.take(lab)
    cxx = np.bincount(lab, dx * dx, n) / c
    cxy = np.bincount(lab, dx * dy, n) / c
    cyy = np.bincount(lab, dy * dy, n) / c
    # Principal axis of the 2x2 covariance, in closed form.
    phi = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
    ux, uy = np.cos(phi), np.sin(phi)
    along = dx * ux.take(lab) + dy * uy.take(lab)
    lo = np.full(n, np.inf)
    hi = np.full(n, -np.inf)
    np.minimum.at(lo, lab, along)
    np.maximum.at(hi, lab, along)
    minor = np.maximum(cxx + cyy - (cxx * ux * ux + 2 * cxy * ux * uy + cyy * uy * uy), 0)
    thickness = np.sqrt(minor)
    keep &= thickness <= max_thickness
    if not keep.any():
        return None
    s, co = np.bincount(lab, np.sin(theta), n), np.bincount(lab, np.cos(theta), n)
    strength = np.bincount(lab, m, n) / c
    length = hi - lo + 1.0
    mid = 0.5 * (hi + lo)
    centre = np.stack([mx + mid * ux, my + mid * uy], 1)
    return Segments(centre[keep], np.stack([ux, uy], 1)[keep], np.arctan2(s, co)[keep],
                    length[keep], thickness[keep], count[keep].astype(np.int64),
                    strength[keep])


def _unique_sorted(keys: NDArray[np.int64]) -> NDArray[np.int64]:
    """``np.unique`` of a 1-D integer array, by sorting (numpy 2's hashing ``unique`` is
    some twenty times slower on a few hundred thousand keys)."""
    k = np.sort(keys)
    return k[np.r_[True, k[1:] != k[:-1]]] if k.size else k


def _pairs_within(points: NDArray[np.float64], reach: NDArray[np.float64], *,
                  group: NDArray[np.intp] | None = None, n_groups: int = 0,
                  ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Ordered pairs ``(a, b)``, ``a != b``, with ``|p_a - p_b|**2 <= reach[a]**2``.

    Sorted by ``a``, then ``b``, as ``cKDTree.query_ball_point`` lists them, and with
    the test it makes (squared distance against squared radius), but without a Python
    list per point: one ``query_pairs`` call (arrays, in C) at the 97th percentile of
    ``reach`` serves the common short reaches, and only the points of longer reach are
    queried one by one. Both searches use a radius a hair larger than needed and the
    exact test is made here, so which search found a pair does not matter.

    With ``group`` (values in ``0 .. n_groups - 1``, read cyclically), pairs whose groups
    are neither equal nor adjacent may be left out; every other pair is returned. The
    groups are laid out as bands far apart in one tree, each band also holding a copy
    of the previous group's points, so one search still does it all.
    """
    import itertools

    from scipy.spatial import cKDTree

    n = len(points)
    if n < 2:
        z = np.zeros(0, np.intp)
        return z, z
    x, y = np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1])
    r2 = reach * reach
    source = np.arange(n)
    where = points
    if group is not None and n_groups >= 3:
        band = float(np.ptp(y)) + 2 * float(reach.max()) + 1.0
        shifted = np.stack([x, y - y.min() + group * band], 1)
        shadow = np.stack([x, y - y.min() + (group + 1) % n_groups * band], 1)
        where = np.concatenate([shifted, shadow])
        source = np.r_[source, source]
    # Unbalanced, uncompacted: builds twice as fast; the exact test below makes the
    # result independent of the tree.
    tree = cKDTree(where, balanced_tree=False, compact_nodes=False)

    def dist2(a, b):
        dx, dy = x.take(a) - x.take(b), y.take(a) - y.take(b)
        return dx * dx + dy * dy

    r0 = float(np.quantile(reach, 0.97))
    p = source.take(tree.query_pairs(r0 * (1 + 1e-9), output_type="ndarray"))
    p0, p1 = p[:, 0], p[:, 1]
    d2 = dist2(p0, p1)  # symmetric: one distance serves both directions
    fwd, bwd = d2 <= r2.take(p0), d2 <= r2.take(p1)
    a_parts, b_parts = [p0[fwd], p1[bwd]], [p1[fwd], p0[bwd]]
    far = np.flatnonzero(reach.take(source) > r0)  # virtual points of long reach
    if far.size:
        hits = tree.query_ball_point(where[far], reach.take(source[far]) * (1 + 1e-9),
                                     return_sorted=False)
        count = np.fromiter(map(len, hits), np.intp, far.size)
        fa = source.take(np.repeat(far, count))
        fb = source.take(np.fromiter(itertools.chain.from_iterable(hits), np.intp,
                                     int(count.sum())))
        ok = dist2(fa, fb) <= r2.take(fa)
        a_parts.append(fa[ok])
        b_parts.append(fb[ok])
    a, b = np.concatenate(a_parts), np.concatenate(b_parts)
    key = _unique_sorted((a * n + b)[a != b])
    return key // n, key % n


def _empty() -> Segments:
    z = np.zeros(0)
    return Segments(np.zeros((0, 2)), np.zeros((0, 2)), z, z, z, np.zeros(0, np.int64), z)


def merge_collinear(seg: Segments, *, angle_tolerance_deg: float = 10.0,
                    max_offset: float = 2.0, max_gap: float = 6.0,
                    gap_fraction: float = 1.0) -> Segments:
    """Join segments that continue one another into longer segments.

    Parameters
    ----------
    seg : Segments
    angle_tolerance_deg : float
        Largest difference of the two gradient directions (polarity kept).
    max_offset : float
        Largest distance (px) of either centre from the other's line, plus 5% of their
        separation along the first one's direction (for a slight bend).
    max_gap : float
        Largest gap (px) between their ends along the line, plus ``gap_fraction`` times
        the shorter one's length; overlaps count as no gap.
    gap_fraction : float

    Returns
    -------
    Segments
        ``seg`` itself when nothing joins; otherwise one segment per group.

    See Also
    --------
    extract_segments : the segments.

    Notes
    -----
    Candidates are the pairs with an end of one within ``max_gap + max_offset +
    gap_fraction * L`` of an end of the other, ``L`` the length of the segment whose end
    it is; they join when the three tests above hold. Groups are the connected
    components of that relation (``scipy.sparse.csgraph``); each group is refitted as
    one segment through its members' end points, weighted by support (thickness: the
    support-weighted RMS of the members' offsets from the group's line and their own
    thicknesses).
    """
    if not isinstance(seg, Segments):
        raise TypeError(f"`seg` must be Segments, got {type(seg).__name__}")
    angle_tolerance_deg = positive(angle_tolerance_deg, "angle_tolerance_deg")
    max_offset = positive(max_offset, "max_offset", allow_zero=True)
    max_gap = positive(max_gap, "max_gap", allow_zero=True)
    gap_fraction = positive(gap_fraction, "gap_fraction", allow_zero=True)
    n = len(seg)
    if n < 2:
        return seg
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    # A continuation starts near where the other ends; the allowed gap grows with the
    # shorter segment (a long straight edge interrupted by clutter is still one edge).
    ends = seg.endpoints().reshape(-1, 2)
    reach = max_gap + max_offset + gap_fraction * np.repeat(seg.length, 2)
    # Only segments whose gradient directions agree within the tolerance can join, so
    # the search runs within and between neighbouring direction bins of that width.
    tol = np.radians(angle_tolerance_deg)
    n_groups = int(2 * np.pi // (1.01 * tol))  # bins a little wider than the tolerance
    group = (np.floor((seg.normal_angle + np.pi) / (2 * np.pi) * n_groups).astype(np.intp)
             % max(n_groups, 1))
    a, b = _pairs_within(ends, reach, group=np.repeat(group, 2), n_groups=n_groups)
    sa, sb = a // 2, b // 2
    key = _unique_sorted((sa * n + sb)[sa < sb])
    if key.size:
        i, j = key // n, key % n
        dn = np.abs(np.angle(np.exp(1j * (seg.normal_angle[i] - seg.normal_angle[j]))))
        d = seg.centre[j] - seg.centre[i]
        normal_i = np.stack([-seg.direction[i, 1], seg.direction[i, 0]], 1)
        normal_j = np.stack([-seg.direction[j, 1], seg.direction[j, 0]], 1)
        offset = np.maximum(np.abs(np.sum(d * normal_i, 1)), np.abs(np.sum(d * normal_j, 1)))
        along = np.abs(np.sum(d * seg.direction[i], 1))
        gap = along - 0.5 * (seg.length[i] + seg.length[j])
        allowed = max_gap + gap_fraction * np.minimum(seg.length[i], seg.length[j])
        # Offsets are measured at the centres, so allow for a slight bend over the distance.
        ok = (dn <= tol) & (offset <= max_offset + 0.05 * along) & (gap <= allowed)
        i, j = i[ok], j[ok]
    else:
        i = j = np.zeros(0, np.intp)
    graph = coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    if count == n:
        return seg
    wgt = seg.support.astype(np.float64)
    ends = seg.endpoints()  # (n, 2, 2)
    total = np.bincount(label, wgt, count)
    # Mean direction (sign-aligned to each group's first member) and centroid.
    first = np.full(count, -1)
    first[label[::-1]] = np.arange(n)[::-1]
    ref = seg.direction[first[label]]
    sign = np.sign(np.sum(seg.direction * ref, 1))
    sign[sign == 0] = 1
    dx = np.bincount(label, wgt * sign * seg.direction[:, 0], count)
    dy = np.bincount(label, wgt * sign * seg.direction[:, 1], count)
    norm = np.hypot(dx, dy)
    direction = np.stack([dx, dy], 1) / norm[:, None]
    cx = np.bincount(label, wgt * seg.centre[:, 0], count) / total
    cy = np.bincount(label, wgt * seg.centre[:, 1], count) / total
    centroid = np.stack([cx, cy], 1)
    t = np.sum((ends - centroid[label][:, None, :]) * direction[label][:, None, :], axis=2)
    lo = np.full(count, np.inf)
    hi = np.full(count, -np.inf)
    np.minimum.at(lo, label, t.min(axis=1))
    np.maximum.at(hi, label, t.max(axis=1))
    centre = centroid + (0.5 * (lo + hi))[:, None] * direction
    s = np.bincount(label, wgt * np.sin(seg.normal_angle), count)
    c = np.bincount(label, wgt * np.cos(seg.normal_angle), count)
    perp = np.stack([-direction[:, 1], direction[:, 0]], 1)
    resid = np.sum((seg.centre - centroid[label]) * perp[label], 1)
    thickness = np.sqrt(np.bincount(label, wgt * (resid**2 + seg.thickness**2), count) / total)
    support = np.bincount(label, wgt, count).astype(np.int64)
    strength = np.bincount(label, wgt * seg.strength, count) / total
    return Segments(centre, direction, np.arctan2(s, c), hi - lo, thickness, support, strength)
