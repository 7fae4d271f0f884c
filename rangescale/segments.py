"""Straight edge segments from an edge map and its gradient orientations.

Edge pixels are grouped by gradient direction (with polarity) into line-support regions,
as in LSD: pixels whose direction falls in the same bin and that touch (8-connected) form
one region; a region that is thin along its principal axis is a segment. Two binnings
offset by half a bin keep a line whose direction sits on a bin border whole in one of them.
Everything is vectorised: OpenCV labels the regions, ``np.bincount`` sums their moments.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray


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
    """
    e = np.asarray(edges, dtype=bool)
    ang = np.asarray(orientation, dtype=np.float64)
    if e.ndim != 2 or ang.shape != e.shape:
        raise ValueError(f"`edges` and `orientation` must be 2-D of one shape, got {e.shape} "
                         f"and {ang.shape}")
    if int(bins) != bins or bins < 4:
        raise ValueError(f"`bins` must be an integer >= 4, got {bins!r}")
    mag = np.ones(e.shape) if magnitude is None else np.asarray(magnitude, dtype=np.float64)
    rows, cols = np.nonzero(e)
    if rows.size == 0:
        return _empty()
    theta = ang[rows, cols]
    m = mag[rows, cols]
    h, w = e.shape
    parts = []
    for offset in (0.0, 0.5):
        b = (np.mod(theta + np.pi + offset * 2 * np.pi / bins, 2 * np.pi)
             * (bins / (2 * np.pi))).astype(np.int64) % bins
        for k in np.unique(b):
            sel = b == k
            if np.count_nonzero(sel) < min_pixels:
                continue
            img = np.zeros((h, w), np.uint8)
            img[rows[sel], cols[sel]] = 1
            n, labels = cv2.connectedComponents(img, connectivity=8, ltype=cv2.CV_32S)
            lab = labels[rows[sel], cols[sel]]
            parts.append(_fit(lab, n, cols[sel].astype(np.float64),
                              rows[sel].astype(np.float64), theta[sel], m[sel], min_pixels,
                              max_thickness))
    parts = [p for p in parts if p is not None]
    if not parts:
        return _empty()
    return Segments(*(np.concatenate([getattr(p, f) for p in parts])
                      for f in Segments.__dataclass_fields__))


def _fit(lab, n, x, y, theta, m, min_pixels, max_thickness) -> Segments | None:
    count = np.bincount(lab, minlength=n).astype(np.float64)
    keep = count >= min_pixels
    keep[0] = False
    if not keep.any():
        return None
    sx, sy = np.bincount(lab, x, n), np.bincount(lab, y, n)
    c = np.maximum(count, 1)
    mx, my = sx / c, sy / c
    dx, dy = x - mx[lab], y - my[lab]
    cxx = np.bincount(lab, dx * dx, n) / c
    cxy = np.bincount(lab, dx * dy, n) / c
    cyy = np.bincount(lab, dy * dy, n) / c
    # Principal axis of the 2x2 covariance, in closed form.
    phi = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
    ux, uy = np.cos(phi), np.sin(phi)
    along = dx * ux[lab] + dy * uy[lab]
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
    with np.errstate(invalid="ignore"):  # labels with no pixels left are dropped below
        length = hi - lo + 1.0
        mid = 0.5 * (hi + lo)
    centre = np.stack([mx + mid * ux, my + mid * uy], 1)
    return Segments(centre[keep], np.stack([ux, uy], 1)[keep], np.arctan2(s, co)[keep],
                    length[keep], thickness[keep], count[keep].astype(np.int64),
                    strength[keep])


def _empty() -> Segments:
    z = np.zeros(0)
    return Segments(np.zeros((0, 2)), np.zeros((0, 2)), z, z, z, np.zeros(0, np.int64), z)


def merge_collinear(seg: Segments, *, angle_tolerance_deg: float = 10.0,
                    max_offset: float = 2.0, max_gap: float = 6.0,
                    gap_fraction: float = 1.0) -> Segments:
    """Join segments that continue one another into longer segments.

    Two segments join when their gradient directions agree within the tolerance, each
    one's centre lies within ``max_offset`` px (plus 5% of their distance) of the other's
    line, and the gap between
    their ends along the line is at most ``max_gap + gap_fraction * shorter length`` px
    (overlaps count as no gap). Groups
    are the connected components of that relation (``scipy.sparse.csgraph``); each group
    is refitted as one segment through its members' end points, weighted by support.
    """
    n = len(seg)
    if n < 2:
        return seg
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    # A continuation starts near where the other ends; the allowed gap grows with the
    # shorter segment (a long straight edge interrupted by clutter is still one edge).
    ends = seg.endpoints().reshape(-1, 2)
    reach = max_gap + max_offset + gap_fraction * np.repeat(seg.length, 2)
    tree = cKDTree(ends)
    hits = tree.query_ball_point(ends, reach)
    a = np.repeat(np.arange(len(ends)), [len(h) for h in hits])
    b = np.concatenate([np.asarray(h, dtype=np.intp) for h in hits]) if len(a) else a
    sa, sb = a // 2, b // 2
    key = np.unique((sa * n + sb)[sa < sb])  # 1-D keys: far faster than unique rows
    if key.size:
        i, j = key // n, key % n
        tol = np.radians(angle_tolerance_deg)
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
