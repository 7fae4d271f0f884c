"""Recognising ordnance of known size from geometric cues and range.

The sought body is a cylinder-like object of length ``L`` and diameter ``D`` metres. At
range ``R`` it appears about ``w = fx D / R`` pixels wide and at most ``fx L / R`` long.
One cue set, the same for every smoothing method:

1. straight edge segments (:func:`rangescale.segments.extract_segments`), with those
   that continue one another joined (:func:`rangescale.segments.merge_collinear`); only
   segments at least ``min_side * w`` long (``w`` at the segment's centre) and no
   farther than ``max_range`` are used;
2. pairs of segments ``i`` before ``j`` (in segment order) whose centres lie within
   ``length_i + width_tolerance[1] * w_i`` of each other, whose directions are parallel within
   ``angle_tolerance_deg`` and whose gradients are antiparallel within the same
   tolerance, both pointing out of the body or both into it; on top of the tolerance,
   the angle that perspective gives a body whose ends lie at different ranges (its
   sides ``fx D / R`` apart at each end, by the range map there);
3. whose lines lie ``width_tolerance[0] * w`` to ``width_tolerance[1] * w`` apart, with
   ``w`` from the range at the candidate's centre (the middle of the overlap, halfway
   between the lines);
4. that overlap along their common axis over a length between ``min_aspect * w`` and
   ``(1 + length_tolerance) * fx L / R``, at a centre no farther than ``max_range``;
5. whose interior is nearly free of edges: of 9 x 5 samples over the middle 80% of the
   length and the inner 60% of the width (but at least 1.5 px off each side), at most a
   fraction ``max_interior_edges`` fall on edge pixels (a painted body is smooth;
   clutter between two texture edges is not);
6. scored ``coverage * strength * min(overlap / w, 10)``: the overlap's share of the
   longer side, the two sides' mean gradient magnitude, and the aspect ratio of the
   overlap capped at 10 (longer bodies are not preferred without end);
7. duplicates merged, best first (:func:`merge_duplicates`);
8. and, with ``cues.regions``, the regions the edges enclose whose size in the world is the
   body's and which stand above the ground (:func:`region_candidates`): an item seen
   end-on has no long straight sides, but its silhouette is a closed blob as wide as
   the body, whose two ends lie ``L`` apart along the ground by the range there, with
   hidden ground (a step in the range) behind it. They are merged with the pairs in
   step 7.

Points are (x, y) = (column, row) pixel coordinates; axis angles are
``atan2(dy, dx)`` modulo pi.
"""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage as ndi

from rangescale._validate import positive
from rangescale.camera import _real_array
from rangescale.segments import (
    Segments,
    _edge_map,
    _pairs_within,
    extract_segments,
    merge_collinear,
)

#: Length and diameter (m) of the small bomb of the paper's Table 1 scenes, the preset
#: of :meth:`Cues.small_bomb`.
SMALL_BOMB_SIZE = (1.9, 0.23)


@dataclass(frozen=True)
class Cues:
    """The sought body's size and the recognizer's tolerances (see :mod:`.ordnance`).

    ``length`` and ``diameter`` have no default: the cues are only meaningful for a
    stated object. :meth:`small_bomb` gives the paper's object.

    Attributes
    ----------
    length, diameter : float
        The sought body's size in metres.
    width_tolerance : tuple of float
        Allowed separation of the two sides, ``(low, high)`` multiples of ``fx D / R``.
    angle_tolerance_deg : float
        Allowed deviation of the sides from parallel, and of their gradients from
        antiparallel, in (0, 90]. Duplicates are merged at twice this angle
        (:func:`merge_duplicates`).
    min_aspect : float
        Shortest overlap of the sides, as a multiple of the expected width.
    length_tolerance : float
        Longest overlap, as a fraction above ``fx L / R``.
    min_side : float
        Shortest segment used, as a multiple of the expected width at its centre.
    max_interior_edges : float
        Largest fraction of edge pixels among the samples of the band between the sides.
    max_range : float
        Segments and candidates farther than this (metres) are not used.
    regions : bool
        Also take regions enclosed by edges as candidates (step 8 of the module
        docstring): the silhouette of an item seen end-on or with broken sides.
    region_max_range : float
        Regions farther than this (metres) are not used: far away, the gaps between the
        ground's own texture edges are as small as a body.
    merge_distance : float
        Candidates closer than this many expected widths (or half the better one's
        length, if that is more) to a better one, with axes within twice the angle
        tolerance, are its duplicates.

    Examples
    --------
    >>> Cues(length=1.2, diameter=0.1).min_aspect
    1.5
    >>> Cues.small_bomb() == Cues(length=1.9, diameter=0.23)
    True
    >>> Cues()
    Traceback (most recent call last):
    ...
    TypeError: Cues.__init__() missing 2 required positional arguments: 'length' and 'diameter'
    """

    length: float
    diameter: float
    _: KW_ONLY
    width_tolerance: tuple[float, float] = (0.5, 1.5)
    angle_tolerance_deg: float = 12.0
    min_aspect: float = 1.5
    length_tolerance: float = 0.3
    min_side: float = 1.0
    max_interior_edges: float = 0.08
    max_range: float = 35.0
    merge_distance: float = 1.5
    regions: bool = True
    region_max_range: float = 16.0

    def __post_init__(self) -> None:
        for name in ("length", "diameter", "min_aspect", "max_range", "merge_distance",
                     "region_max_range"):
            positive(getattr(self, name), name)
        # Beyond 90 degrees "parallel within" means nothing (and cos() wraps round).
        positive(self.angle_tolerance_deg, "angle_tolerance_deg", maximum=90.0)
        for name in ("length_tolerance", "min_side"):
            positive(getattr(self, name), name, allow_zero=True)
        positive(self.max_interior_edges, "max_interior_edges", allow_zero=True, maximum=1.0)
        if not isinstance(self.regions, bool):
            raise TypeError(f"`regions` must be true or false, got {self.regions!r}")
        try:
            lo, hi = (float(v) for v in self.width_tolerance)
        except (TypeError, ValueError):
            raise TypeError(f"`width_tolerance` must be a pair of numbers, got "
                            f"{self.width_tolerance!r}") from None
        if not 0 < lo < hi < np.inf:
            raise ValueError(f"`width_tolerance` must be (low, high) with 0 < low < high, "
                             f"got {self.width_tolerance!r}")
        object.__setattr__(self, "width_tolerance", (lo, hi))

    @classmethod
    def small_bomb(cls, **tolerances) -> Cues:
        """Cues for the 1.9 m x 0.23 m small bomb of the Table 1 scenes
        (:data:`SMALL_BOMB_SIZE`); keyword arguments override the tolerances."""
        length, diameter = SMALL_BOMB_SIZE
        return cls(length, diameter, **tolerances)


@dataclass(frozen=True)
class Candidates:
    """Recognised candidates, best first; arrays of length N.

    Attributes
    ----------
    centre : (N, 2) ndarray
        (x, y) pixel position of the middle of the body.
    ends : (N, 2, 2) ndarray
        (x, y) of the two ends of the overlap of the sides, along the axis.
    axis_angle : (N,) ndarray
        Axis direction ``atan2(dy, dx)`` in radians, in [0, pi).
    score : (N,) ndarray
        Edge support (see :mod:`rangescale.ordnance`, step 6).
    width, expected_width : (N,) ndarray
        Measured separation of the sides and ``fx D / R``, in pixels.
    range_m : (N,) ndarray
        Range at the centre, in metres.
    """

    centre: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    ends: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2, 2)))
    axis_angle: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    score: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    width: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    expected_width: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    range_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return len(self.score)

    def take(self, index) -> Candidates:
        """The candidates at ``index`` (an index array or boolean mask), in its order."""
        return Candidates(*(np.asarray(getattr(self, f))[index]
                            for f in self.__dataclass_fields__))

    @staticmethod
    def concatenate(parts: list[Candidates]) -> Candidates:
        """All candidates of ``parts``, best first (ties keep the order of ``parts``)."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return Candidates()
        out = Candidates(*(np.concatenate([getattr(p, f) for p in parts])
                           for f in Candidates.__dataclass_fields__))
        return out.take(np.argsort(-out.score, kind="stable"))

    def to_records(self) -> list[dict]:
        """One JSON-ready dict per candidate (``x``, ``y``, ``axis_deg``, ``ends``, ...);
        ``ends`` are rounded to 0.01 px."""
        return [{"x": float(self.centre[i, 0]), "y": float(self.centre[i, 1]),
                 "axis_deg": float(np.degrees(self.axis_angle[i])),
                 "ends": self.ends[i].round(2).tolist(), "score": float(self.score[i]),
                 "width": float(self.width[i]), "expected_width": float(self.expected_width[i]),
                 "range_m": float(self.range_m[i])} for i in range(len(self))]

    @staticmethod
    def from_records(records: list[dict]) -> Candidates:
        """The inverse of :meth:`to_records`."""
        if not records:
            return Candidates()
        return Candidates(
            np.array([[r["x"], r["y"]] for r in records], float),
            np.array([r["ends"] for r in records], float),
            np.radians([r["axis_deg"] for r in records]),
            np.array([r["score"] for r in records], float),
            np.array([r["width"] for r in records], float),
            np.array([r["expected_width"] for r in records], float),
            np.array([r["range_m"] for r in records], float))


def _sample(image: NDArray, xy: NDArray) -> NDArray:
    h, w = image.shape
    c = np.clip(np.rint(xy[..., 0]).astype(np.intp), 0, w - 1)
    r = np.clip(np.rint(xy[..., 1]).astype(np.intp), 0, h - 1)
    return image[r, c]


def find_ordnance(edges: ArrayLike, orientation: ArrayLike, range_m: ArrayLike, fx: float, *,
                  magnitude: ArrayLike | None = None, cues: Cues,
                  segments: Segments | None = None,
                  regions: Regions | None = None) -> Candidates:
    """Candidate positions of a body of known size, from edges and range.

    Parameters
    ----------
    edges : (H, W) array_like of bool
    orientation : (H, W) array_like
        Gradient direction in radians, as :attr:`rangescale.EdgeResult.orientation`.
    range_m : (H, W) array_like
        Range in metres at every pixel (holes filled).
    fx : float
        Focal length in pixels.
    magnitude : (H, W) array_like, optional
        Gradient magnitude, for the score (1 everywhere if not given).
    cues : Cues
        Size of the body and tolerances (required: there is no default object).
    segments : Segments, optional
        Precomputed (merged) segments of ``edges``; ``orientation`` and ``magnitude``
        are then not read for them.
    regions : Regions, optional
        Precomputed :func:`regions_of` ``(edges)`` (for a search over cue settings).

    Returns
    -------
    Candidates
        Best first, duplicates merged.

    See Also
    --------
    rangescale.segments.extract_segments, rangescale.segments.merge_collinear :
        the segments.
    merge_duplicates : pooling the candidates of several methods.

    Notes
    -----
    The cues are listed in the docstring of :mod:`rangescale.ordnance`.

    Examples
    --------
    A dark bar of 8 x 60 px (rows 56-63, columns 60-119) is a 0.23 m x 1.73 m body
    broadside at 20.1 m (fx = 700); its sides are found on the bar's outermost rows:

    >>> from rangescale import detect_edges
    >>> img = np.full((120, 200), 0.6); img[56:64, 60:120] = 0.2
    >>> res = detect_edges(img, 1.0)
    >>> r = np.full(img.shape, 700 * 0.23 / 8)
    >>> cand = find_ordnance(res.edges, res.orientation, r, 700.0,
    ...                      magnitude=res.magnitude, cues=Cues.small_bomb())
    >>> len(cand), float(cand.width[0]), float(cand.axis_angle[0])
    (1, 7.0, 0.0)

    Its centre is the bar's middle, (89.5, 59.5), to half a pixel (which end of a
    symmetric bar's sides the suppression keeps is a tie):

    >>> bool(np.abs(cand.centre[0] - [89.5, 59.5]).max() <= 0.5)
    True
    """
    if not isinstance(cues, Cues):
        raise TypeError(f"`cues` must be a Cues, got {type(cues).__name__}")
    if segments is not None and not isinstance(segments, Segments):
        raise TypeError(f"`segments` must be Segments, got {type(segments).__name__}")
    e = _edge_map(edges)
    r_map = _real_array(range_m, "range_m")
    if r_map.shape != e.shape:
        raise ValueError(f"`range_m` must have the shape of `edges` {e.shape}, got "
                         f"{r_map.shape}")
    if not np.isfinite(r_map).all() or (r_map <= 0).any():
        raise ValueError("`range_m` must be finite and positive everywhere (fill its holes)")
    fx = positive(fx, "fx")
    if segments is None:
        segments = merge_collinear(extract_segments(e, orientation, magnitude))
    parts = [_side_pairs(e, segments, r_map, fx, cues)]
    if cues.regions:
        parts.append(region_candidates(e, r_map, fx, cues=cues, orientation=orientation,
                                       magnitude=magnitude, regions=regions))
    return merge_duplicates(Candidates.concatenate(parts), cues)


def _side_pairs(e: NDArray, segments: Segments, r_map: NDArray, fx: float,
                cues: Cues) -> Candidates:
    """Steps 1-6: pairs of straight sides that pass every test."""
    seg = segments
    if len(seg) < 2:
        return Candidates()
    seg_r = _sample(r_map, seg.centre)
    w_exp = fx * cues.diameter / seg_r
    keep = (seg.length >= cues.min_side * w_exp) & (seg_r <= cues.max_range)
    seg, seg_r, w_exp = seg.take(keep), seg_r[keep], w_exp[keep]
    if len(seg) < 2:
        return Candidates()
    # Partners lie within a side's length plus the widest allowed separation; each pair
    # once (i < j), in the order (i, j) sorts.
    i, j = _pairs_within(seg.centre, seg.length + cues.width_tolerance[1] * w_exp)
    keep = i < j
    if not keep.any():
        return Candidates()
    ij = np.stack([i[keep], j[keep]], 1)
    cand = _pair_candidates(seg, ij, r_map, fx, cues)
    if not len(cand):
        return cand
    return cand.take(_interior_ok(e, cand, cues))


#: How much more the range must step up past a region candidate's far side than on the
#: ground just beyond, as a share of its range: a body 0.23 m high seen from 1.5 m hides some
#: 18 % of its range in ground behind it (less where a fin or its own end is in the way:
#: 2-4 % measured on development frames), while over two equal steps of a few pixels flat
#: ground's range changes its rate by a few tenths of a percent.
REGION_RAISE = 0.02
#: The share of a region candidate's rim pixels (by the sign of their gradient along the
#: direction from its centre) that must agree: net, ``|mean(sign)|``.
REGION_POLARITY = 0.8
#: Edges are thickened by this many pixels before the regions between them are labelled,
#: which closes gaps in an outline up to twice as wide.
REGION_CLOSING_PX = 2
#: A region candidate's area must fill at least this share of the rectangle of its moment
#: axes (a rectangle fills it, an ellipse 1.05 of it): a convex silhouette, not a thin
#: crescent or a branching gap between texture edges.
REGION_FILL = 0.8
#: A region candidate's length along the ground, from the range at its two ends, must be
#: at least this share of the sought length (a body partly buried, or hidden behind its
#: own near end, shows less) ...
REGION_MIN_LENGTH = 0.5


def _world_length(r_a: NDArray, r_b: NDArray, pixels: NDArray, fx: float) -> NDArray:
    """Distance in metres between two points at ranges ``r_a``, ``r_b`` whose rays are
    ``pixels`` apart in the image (the angle ``pixels / fx``, near the principal point)."""
    theta = pixels / fx
    return np.sqrt(np.maximum(r_a * r_a + r_b * r_b - 2 * r_a * r_b * np.cos(theta), 0.0))


def _raised(r_map: NDArray, mask: NDArray, x0: int, y0: int, cx: float, cy: float,
            reach: float) -> bool:
    """Whether the region ``mask`` (its box at ``(x0, y0)``) stands above the ground.

    Past the far side of a raised body (the side towards which the range grows, from the
    range map ``reach`` pixels around the centre) lies ground it hides from the camera,
    so the range jumps there; ground only grows at its own, smoothly changing rate. Along
    a line from just inside the far side outwards, the largest rise over three pixels
    must exceed three of its typical one-pixel steps by :data:`REGION_RAISE` of the
    range.
    """
    step = np.array([[reach, 0.0], [0.0, reach]])
    c = np.array([[cx, cy]])
    grad = (_sample(r_map, c + step) - _sample(r_map, c - step))
    norm = float(np.hypot(*grad))
    if not norm > 0:
        return False
    up = grad / norm
    ys, xs = np.nonzero(mask)
    t = float(((xs + x0 - cx) * up[0] + (ys + y0 - cy) * up[1]).max())
    # One sample a pixel from just inside the far side out past the thickened edges and
    # as far again; the jump, spread over up to three pixels by a matcher's smoothing,
    # against three times the typical step of the ground there.
    span = 4 * (REGION_CLOSING_PX + 2)
    r = _sample(r_map, c + np.outer(t - 1.0 + np.arange(span + 1), up))
    steps = np.diff(r)
    jump = float((r[3:] - r[:-3]).max() - 3 * np.median(steps))
    return jump >= REGION_RAISE * float(_sample(r_map, c)[0])


@dataclass(frozen=True)
class Regions:
    """The regions an edge map encloses, as :func:`regions_of` finds them: ``lab``
    (H, W) int32 labels (0 on the thickened edges), ``n`` regions, ``thick`` the thickened
    edges; for the regions of a body's possible size, their ``index`` (label - 1),
    ``area`` (pixels), centroid ``mx, my`` and second moments ``cxx, cxy, cyy``."""

    lab: NDArray[np.int32]
    n: int
    thick: NDArray[np.bool_]
    index: NDArray[np.intp]
    area: NDArray[np.float64]
    mx: NDArray[np.float64]
    my: NDArray[np.float64]
    cxx: NDArray[np.float64]
    cxy: NDArray[np.float64]
    cyy: NDArray[np.float64]


def regions_of(edges: ArrayLike) -> Regions:
    """The regions of non-edge pixels that ``edges`` enclose, the edges first thickened by
    :data:`REGION_CLOSING_PX` (which closes gaps in an outline), with the moments of
    those between 4 pixels and 5 % of the image in area: one labelling that
    :func:`region_candidates` can share across cue settings."""
    e = _edge_map(edges)
    h, w = e.shape
    thick = ndi.binary_dilation(e, iterations=REGION_CLOSING_PX)
    lab, n = ndi.label(~thick)
    flat = lab.ravel()
    inside = np.flatnonzero(flat)
    lab_in = flat[inside] - 1
    rows, cols = np.divmod(inside, w)
    count = np.bincount(lab_in, minlength=n).astype(np.float64)
    keep = (count >= 4) & (count <= 0.05 * h * w)
    sel = keep[lab_in]
    lab_in, rows, cols = lab_in[sel], rows[sel].astype(np.float64), cols[sel].astype(np.float64)
    c = np.maximum(count, 1)
    mx, my = np.bincount(lab_in, cols, n) / c, np.bincount(lab_in, rows, n) / c
    dx, dy = cols - mx[lab_in], rows - my[lab_in]
    cxx = np.bincount(lab_in, dx * dx, n) / c
    cxy = np.bincount(lab_in, dx * dy, n) / c
    cyy = np.bincount(lab_in, dy * dy, n) / c
    k = np.flatnonzero(keep)
    return Regions(lab.astype(np.int32, copy=False), int(n), thick, k, count[k], mx[k],
                   my[k], cxx[k], cxy[k], cyy[k])


def region_candidates(edges: ArrayLike, range_m: ArrayLike, fx: float, *, cues: Cues,
                      orientation: ArrayLike | None = None,
                      magnitude: ArrayLike | None = None,
                      regions: Regions | None = None) -> Candidates:
    """Candidates from the regions that edges enclose (step 8 of the module docstring).

    A body seen end-on shows no long straight sides: its silhouette is a short blob whose
    sides converge and curve. What identifies it is its size in the world. Each region of
    non-edge pixels (edges first thickened by :data:`REGION_CLOSING_PX`, which closes gaps) is
    fitted with the rectangle of its second moments; it is a candidate when its short side
    is the body's width ``fx D / R`` (within ``width_tolerance``), its long side is at least
    ``min_aspect`` times the short one, it fills :data:`REGION_FILL` of the rectangle, and the
    distance in the world between the two ends of its major axis (from the range there)
    is between :data:`REGION_MIN_LENGTH` and ``1 + length_tolerance`` times ``L``, no
    farther than ``region_max_range``; and the gradient on its rim (``orientation``)
    points out of it, or into it, at :data:`REGION_POLARITY` of the rim's pixels; and it
    stands above the ground by the range map (:func:`_raised`). Scored
    like a pair of sides: the mean gradient magnitude on its rim times its aspect
    (capped at 10).

    Parameters
    ----------
    edges, range_m, fx, cues, orientation, magnitude
        As for :func:`find_ordnance` (without ``orientation`` the rim's polarity is not
        tested).
    regions : Regions, optional
        ``regions_of(edges)``, when it is at hand.

    Returns
    -------
    Candidates
        Not merged (:func:`find_ordnance` merges them with the pairs of sides).
    """
    e = _edge_map(edges)
    r_map = _real_array(range_m, "range_m")
    reg = regions_of(e) if regions is None else regions
    if reg.lab.shape != e.shape:
        raise ValueError(f"`regions` are of an image of shape {reg.lab.shape}, not the "
                         f"edges' {e.shape}")
    lab = reg.lab
    # Regions of a plausible size only: at least a quarter of the smallest body (the
    # farthest, at max_range); the exact test follows.
    w_min = fx * cues.diameter / cues.max_range
    sel = reg.area >= 0.25 * w_min * w_min
    if not sel.any():
        return Candidates()
    k = reg.index[sel]
    cxx, cxy, cyy, mx, my, area = (getattr(reg, f)[sel] for f in
                                   ("cxx", "cxy", "cyy", "mx", "my", "area"))
    half_tr = 0.5 * (cxx + cyy)
    disc = np.sqrt(np.maximum(half_tr * half_tr - (cxx * cyy - cxy * cxy), 0.0))
    l1, l2 = half_tr + disc, np.maximum(half_tr - disc, 0.0)
    phi = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
    axis = np.stack([np.cos(phi), np.sin(phi)], 1)
    # A uniform rectangle of sides a, b has variances a**2 / 12 and b**2 / 12 (an ellipse
    # comes out 13 % short); the thickened edges took REGION_CLOSING_PX off each side.
    grow = 2 * REGION_CLOSING_PX
    major, minor = np.sqrt(12 * l1) + grow, np.sqrt(12 * l2) + grow
    centre = np.stack([mx, my], 1)
    r_c = _sample(r_map, centre)
    w_exp = fx * cues.diameter / r_c
    lo_w, hi_w = cues.width_tolerance
    ends = np.stack([centre - 0.5 * major[:, None] * axis, centre + 0.5 * major[:, None] * axis], 1)
    # The range a pixel inside each end, on the body rather than the ground past it.
    inset = np.stack([centre - (0.5 * major - 1.5)[:, None] * axis,
                      centre + (0.5 * major - 1.5)[:, None] * axis], 1)
    length = _world_length(_sample(r_map, inset[:, 0]), _sample(r_map, inset[:, 1]),
                           np.maximum(major - 3.0, 0.0), fx)
    ok = ((minor >= lo_w * w_exp) & (minor <= hi_w * w_exp) & (major >= cues.min_aspect * minor)
          & (r_c <= cues.region_max_range)
          & (area >= REGION_FILL * (major - grow) * (minor - grow))
          & (length >= REGION_MIN_LENGTH * cues.length)
          & (length <= (1 + cues.length_tolerance) * cues.length) & (r_c <= cues.max_range))
    if not ok.any():
        return Candidates()
    # The rim: the edge pixels around each remaining region. A body is darker (or
    # lighter) than all its surroundings, so the gradient on its rim points out of it
    # (or into it) all round; a gap between texture edges has rims of both signs.
    k_ok = k[ok]
    theta = None if orientation is None else np.asarray(orientation, dtype=np.float64)
    m = None if magnitude is None else np.asarray(magnitude, dtype=np.float64)
    strength = np.ones(k_ok.size)
    coherent = np.ones(k_ok.size, bool)
    boxes = ndi.find_objects(lab)
    pad = REGION_CLOSING_PX + 1
    for q, kk in enumerate(k_ok):
        sl = boxes[kk]
        y0, x0 = max(sl[0].start - pad, 0), max(sl[1].start - pad, 0)
        win = (slice(y0, sl[0].stop + pad), slice(x0, sl[1].stop + pad))
        mask = lab[win] == kk + 1
        rim = e[win] & ndi.binary_dilation(mask, iterations=pad)
        ry, rx = np.nonzero(rim)
        if ry.size == 0:
            coherent[q] = False
            continue
        cx, cy = centre[ok][q]
        if theta is not None:
            t = theta[win][ry, rx]
            out = (rx + x0 - cx) * np.cos(t) + (ry + y0 - cy) * np.sin(t)
            coherent[q] &= abs(float(np.mean(np.sign(out)))) >= REGION_POLARITY
        coherent[q] &= _raised(r_map, mask, x0, y0, cx, cy, major[ok][q])
        if m is not None:
            strength[q] = float(m[win][ry, rx].mean())
    keep = np.flatnonzero(coherent)
    if not keep.size:
        return Candidates()
    ok = np.flatnonzero(ok)[keep]
    strength = strength[keep]
    aspect = major[ok] / minor[ok]
    return Candidates(centre[ok], ends[ok], np.mod(phi[ok], np.pi),
                      strength * np.minimum(aspect, 10.0), minor[ok], w_exp[ok], r_c[ok])


#: The recognizer's tests of a pair of segments, in the order they are made (steps 2-4
#: of the module docstring); :func:`explain_miss` names the first a pair fails.
PAIR_TESTS = ("parallel", "antiparallel", "polarity", "width", "short", "long", "range")


@dataclass(frozen=True)
class _Pairs:
    """Pairs ``(i, j)`` of segments, the geometry of the candidate each would make, and
    the outcome of each of :data:`PAIR_TESTS` (bool arrays, one entry per pair)."""

    i: NDArray[np.intp]
    j: NDArray[np.intp]
    centre: NDArray[np.float64]
    axis: NDArray[np.float64]
    overlap: NDArray[np.float64]
    width: NDArray[np.float64]
    w_exp: NDArray[np.float64]
    r_c: NDArray[np.float64]
    tests: dict[str, NDArray[np.bool_]]

    def take(self, k: NDArray) -> _Pairs:
        return _Pairs(*(getattr(self, f)[k] for f in ("i", "j", "centre", "axis", "overlap",
                                                     "width", "w_exp", "r_c")),
                      {n: t[k] for n, t in self.tests.items()})

    @property
    def passed(self) -> NDArray[np.bool_]:
        ok = np.ones(len(self.i), bool)
        for t in self.tests.values():
            ok &= t
        return ok


#: Most convergence of a body's two sides that perspective is allowed to explain
#: (radians): the loose bound of the first, cheap pass over all pairs.
_MAX_CONVERGENCE = np.radians(25.0)


def _angle_deviations(seg: Segments, i: NDArray, j: NDArray,
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Angles (radians) between the directions of ``i`` and ``j`` (0 to pi/2), and
    between the gradient of ``i`` and the reverse of ``j``'s (0 to pi)."""
    cos_par = np.clip(np.abs(np.sum(seg.direction[i] * seg.direction[j], axis=1)), 0, 1)
    dn = np.angle(np.exp(1j * (seg.normal_angle[i] - seg.normal_angle[j] - np.pi)))
    return np.arccos(cos_par), np.abs(dn)


def _pair_tests(seg: Segments, i: NDArray, j: NDArray, r_map: NDArray, fx: float,
                cues: Cues, dev_dir: NDArray, dev_grad: NDArray) -> _Pairs:
    """The candidate geometry of pairs ``(i, j)`` and every test's outcome.

    The two sides of a body converge in the image where one end is nearer than the other
    (an item seen end-on, near): its sides are ``fx D / R_a`` and ``fx D / R_b`` apart at
    the ends, ``R`` from the range map at the ends of the overlap, so the angle between
    them is ``2 atan(|w_a - w_b| / 2 overlap)``. The parallel and antiparallel tests allow
    that angle on top of the tolerance.
    """
    di, dj = seg.direction[i], seg.direction[j]
    # Common axis: the mean direction (aligned), and its normal.
    dj = dj * np.where(np.sum(di * dj, axis=1) < 0, -1.0, 1.0)[:, None]
    axis = di + dj
    axis /= np.maximum(np.linalg.norm(axis, axis=1), 1e-12)[:, None]
    normal = np.stack([-axis[:, 1], axis[:, 0]], 1)
    ci, cj = seg.centre[i], seg.centre[j]
    sep = np.sum((cj - ci) * normal, axis=1)
    # Both gradients point out of the body, or both into it.
    ni = np.stack([np.cos(seg.normal_angle[i]), np.sin(seg.normal_angle[i])], 1)
    nj = np.stack([np.cos(seg.normal_angle[j]), np.sin(seg.normal_angle[j])], 1)
    out_i = np.sign(np.sum(ni * normal, axis=1)) * -np.sign(sep)
    out_j = np.sign(np.sum(nj * normal, axis=1)) * np.sign(sep)
    # Overlap along the axis.
    ti, tj = np.sum(ci * axis, axis=1), np.sum(cj * axis, axis=1)
    hi_ = np.minimum(ti + seg.length[i] / 2, tj + seg.length[j] / 2)
    lo_ = np.maximum(ti - seg.length[i] / 2, tj - seg.length[j] / 2)
    overlap = hi_ - lo_
    mid_t = 0.5 * (hi_ + lo_)
    base = 0.5 * (np.sum(ci * normal, axis=1) + np.sum(cj * normal, axis=1))
    centre = mid_t[:, None] * axis + base[:, None] * normal
    r_c = _sample(r_map, centre)
    w_exp = fx * cues.diameter / r_c
    lo_w, hi_w = cues.width_tolerance
    width = np.abs(sep)
    half = 0.5 * np.maximum(overlap, 0.0)[:, None] * axis
    w_a = fx * cues.diameter / _sample(r_map, centre - half)
    w_b = fx * cues.diameter / _sample(r_map, centre + half)
    converge = np.minimum(2 * np.arctan(np.abs(w_a - w_b) / np.maximum(2 * overlap, 1.0)),
                          _MAX_CONVERGENCE)
    tol = np.radians(cues.angle_tolerance_deg) + converge
    tests = {"parallel": dev_dir <= tol, "antiparallel": dev_grad <= tol,
             "polarity": out_i == out_j,
             "width": (width >= lo_w * w_exp) & (width <= hi_w * w_exp),
             "short": overlap >= cues.min_aspect * w_exp,
             "long": overlap <= (1 + cues.length_tolerance) * fx * cues.length / r_c,
             "range": r_c <= cues.max_range}
    return _Pairs(i, j, centre, axis, overlap, width, w_exp, r_c, tests)


def _pair_candidates(seg: Segments, ij: NDArray, r_map: NDArray, fx: float,
                     cues: Cues) -> Candidates:
    i, j = ij[:, 0], ij[:, 1]
    dev_dir, dev_grad = _angle_deviations(seg, i, j)
    loose = np.radians(cues.angle_tolerance_deg) + _MAX_CONVERGENCE
    k = np.flatnonzero((dev_dir <= loose) & (dev_grad <= loose))
    if k.size == 0:
        return Candidates()
    p = _pair_tests(seg, i[k], j[k], r_map, fx, cues, dev_dir[k], dev_grad[k])
    p = p.take(np.flatnonzero(p.passed))
    if not len(p.i):
        return Candidates()
    return _candidates(seg, p)


def _candidates(seg: Segments, p: _Pairs) -> Candidates:
    """Candidates of pairs that passed: scored (step 6), their ends, axis angles."""
    i, j = p.i, p.j
    coverage = p.overlap / np.maximum(seg.length[i], seg.length[j])
    strength = 0.5 * (seg.strength[i] + seg.strength[j])
    score = coverage * strength * np.minimum(p.overlap / p.w_exp, 10.0)
    ends = np.stack([p.centre - p.axis * p.overlap[:, None] / 2,
                     p.centre + p.axis * p.overlap[:, None] / 2], 1)
    return Candidates(p.centre, ends, np.mod(np.arctan2(p.axis[:, 1], p.axis[:, 0]), np.pi),
                      score, p.width, p.w_exp, p.r_c)


#: The interior band keeps this many pixels off each side (the sides' own edge pixels,
#: rounded to the grid, would otherwise fall in it on narrow bodies).
_SIDE_MARGIN_PX = 1.5


def _interior_ok(edges: NDArray, cand: Candidates, cues: Cues, samples: int = 9) -> NDArray:
    """Candidates whose band between the sides (the inner 60 % of the width, but no
    nearer a side than ``_SIDE_MARGIN_PX``, over the middle 80 % of the length) holds few
    edge pixels, sampled on a small grid."""
    t = np.linspace(-0.4, 0.4, samples)
    band = np.minimum(0.3, np.maximum(0.0, 0.5 - _SIDE_MARGIN_PX / np.maximum(cand.width, 1e-9)))
    s = np.linspace(-1.0, 1.0, 5)[None, :] * band[:, None]  # (N, 5) fractions of the width
    axis = np.stack([np.cos(cand.axis_angle), np.sin(cand.axis_angle)], 1)
    normal = np.stack([-axis[:, 1], axis[:, 0]], 1)
    length = np.linalg.norm(cand.ends[:, 1] - cand.ends[:, 0], axis=1)
    pts = (cand.centre[:, None, None, :]
           + (t[None, :, None, None] * length[:, None, None, None]) * axis[:, None, None, :]
           + (s[:, None, :, None] * cand.width[:, None, None, None]) * normal[:, None, None, :])
    frac = _sample(edges, pts).reshape(len(cand), -1).mean(axis=1)
    return np.flatnonzero(frac <= cues.max_interior_edges)


#: What :func:`explain_miss` can name, in pipeline order: no straight side near the item,
#: sides too short (``min_side``) or too far (``max_range``), a pair test
#: (:data:`PAIR_TESTS`), the interior test, duplicate merging, or (a candidate was there)
#: its position or axis.
MISS_CAUSES = ("sides", "side_length", *PAIR_TESTS, "interior", "merged", "localisation")


def explain_miss(edges: ArrayLike, orientation: ArrayLike, range_m: ArrayLike, fx: float,
                 near: ArrayLike, *, magnitude: ArrayLike | None = None, cues: Cues,
                 segments: Segments | None = None) -> dict:
    """Which cue lost an object the recognizer missed.

    Runs :func:`find_ordnance`'s steps on the segments that lie on ``near`` (a mask
    around the object: at least half of a segment's length over it) and follows the
    pair that got furthest through the tests.

    Parameters
    ----------
    edges, orientation, range_m, fx, magnitude, cues, segments
        As for :func:`find_ordnance`.
    near : (H, W) array_like of bool
        Where the object's sides may lie (its mask, grown by a few pixels).

    Returns
    -------
    dict
        ``cause``: one of :data:`MISS_CAUSES` (the first test the furthest pair failed;
        ``"merged"`` or ``"localisation"`` when a pair passed them all); ``segments``:
        the number of segments on ``near``; ``pairs``: pairs among them.

    Examples
    --------
    A bar too wide for the sought body at this range fails the width test:

    >>> from rangescale import detect_edges
    >>> img = np.full((120, 200), 0.6); img[50:70, 60:120] = 0.2
    >>> res = detect_edges(img, 1.0)
    >>> r = np.full(img.shape, 700 * 0.23 / 8)
    >>> near = np.zeros(img.shape, bool); near[45:75, 55:125] = True
    >>> explain_miss(res.edges, res.orientation, r, 700.0, near, magnitude=res.magnitude,
    ...              cues=Cues.small_bomb())["cause"]
    'width'
    """
    e = _edge_map(edges)
    zone = _edge_map(near, "near")
    if zone.shape != e.shape:
        raise ValueError(f"`near` must have the shape of `edges` {e.shape}, got {zone.shape}")
    r_map = _real_array(range_m, "range_m")
    fx = positive(fx, "fx")
    if segments is None:
        segments = merge_collinear(extract_segments(e, orientation, magnitude))
    seg = segments
    t = np.linspace(-0.5, 0.5, 7)
    if len(seg):
        pts = seg.centre[:, None, :] + (t[None, :, None] * seg.length[:, None, None]
                                        * seg.direction[:, None, :])
        seg = seg.take(_sample(zone, pts).mean(axis=1) >= 0.5)
    out = {"segments": len(seg), "pairs": 0}
    if len(seg) < 2:
        return {"cause": "sides", **out}
    seg_r = _sample(r_map, seg.centre)
    keep = (seg.length >= cues.min_side * fx * cues.diameter / seg_r) & (seg_r <= cues.max_range)
    seg = seg.take(keep)
    if len(seg) < 2:
        return {"cause": "side_length", **out}
    i, j = np.triu_indices(len(seg), 1)
    out["pairs"] = len(i)
    p = _pair_tests(seg, i, j, r_map, fx, cues, *_angle_deviations(seg, i, j))
    passed = np.stack([p.tests[n] for n in PAIR_TESTS], 1)
    # Per pair, how many tests it passes before the first it fails.
    reached = np.where(passed.all(1), len(PAIR_TESTS), np.argmin(passed, axis=1))
    if reached.max() < len(PAIR_TESTS):
        return {"cause": PAIR_TESTS[int(reached.max())], **out}
    cand = _candidates(seg, p.take(np.flatnonzero(reached == len(PAIR_TESTS))))
    if not _interior_ok(e, cand, cues).size:
        return {"cause": "interior", **out}
    return {"cause": "merged", **out}


def merge_duplicates(cand: Candidates, cues: Cues) -> Candidates:
    """Keep the best of each group of candidates describing one object.

    Greedy, best first: a candidate is dropped when a better one already kept lies
    within ``max(merge_distance * expected_width, length / 2)`` of it (both of the kept
    one) and their axes differ by at most twice ``angle_tolerance_deg``.

    Parameters
    ----------
    cand : Candidates
    cues : Cues

    Returns
    -------
    Candidates
        The kept candidates, best first.

    See Also
    --------
    find_ordnance : merges its own candidates so.
    Candidates.concatenate : pool several methods' candidates first.

    Examples
    --------
    >>> c = Candidates(np.array([[10.0, 10.0]]), np.array([[[0.0, 10.0], [20.0, 10.0]]]),
    ...                np.zeros(1), np.ones(1), np.full(1, 8.0), np.full(1, 8.0),
    ...                np.full(1, 20.0))
    >>> len(merge_duplicates(Candidates.concatenate([c, c]), Cues.small_bomb()))
    1
    """
    if not isinstance(cand, Candidates):
        raise TypeError(f"`cand` must be Candidates, got {type(cand).__name__}")
    if not isinstance(cues, Cues):
        raise TypeError(f"`cues` must be a Cues, got {type(cues).__name__}")
    if not len(cand):
        return cand
    order = np.argsort(-cand.score, kind="stable")
    cand = cand.take(order)
    tol = np.radians(cues.angle_tolerance_deg) * 2
    length = np.linalg.norm(cand.ends[:, 1] - cand.ends[:, 0], axis=1)
    kept: list[int] = []
    for n in range(len(cand)):
        if kept:
            k = np.asarray(kept)
            d = np.linalg.norm(cand.centre[k] - cand.centre[n], axis=1)
            reach = np.maximum(cues.merge_distance * cand.expected_width[k], 0.5 * length[k])
            da = np.abs(np.angle(np.exp(2j * (cand.axis_angle[k] - cand.axis_angle[n])))) / 2
            if np.any((d <= reach) & (da <= tol)):
                continue
        kept.append(n)
    return cand.take(np.asarray(kept, dtype=np.intp))
