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
   tolerance, both pointing out of the body or both into it;
3. whose lines lie ``width_tolerance[0] * w`` to ``width_tolerance[1] * w`` apart, with
   ``w`` from the range at the candidate's centre (the middle of the overlap, halfway
   between the lines);
4. that overlap along their common axis over a length between ``min_aspect * w`` and
   ``(1 + length_tolerance) * fx L / R``, at a centre no farther than ``max_range``;
5. whose interior is nearly free of edges: of 9 x 5 samples over the middle 80% of the
   length and the inner 60% of the width, at most a fraction ``max_interior_edges`` fall
   on edge pixels (a painted body is smooth; clutter between two texture edges is not);
6. scored ``coverage * strength * min(overlap / w, 10)``: the overlap's share of the
   longer side, the two sides' mean gradient magnitude, and the aspect ratio of the
   overlap capped at 10 (longer bodies are not preferred without end);
7. duplicates merged, best first (:func:`merge_duplicates`).

Points are (x, y) = (column, row) pixel coordinates; axis angles are
``atan2(dy, dx)`` modulo pi.
"""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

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

    def __post_init__(self) -> None:
        for name in ("length", "diameter", "min_aspect", "max_range", "merge_distance"):
            positive(getattr(self, name), name)
        # Beyond 90 degrees "parallel within" means nothing (and cos() wraps round).
        positive(self.angle_tolerance_deg, "angle_tolerance_deg", maximum=90.0)
        for name in ("length_tolerance", "min_side"):
            positive(getattr(self, name), name, allow_zero=True)
        positive(self.max_interior_edges, "max_interior_edges", allow_zero=True, maximum=1.0)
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
                  segments: Segments | None = None) -> Candidates:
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
        are then not read.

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
    cand = cand.take(_interior_ok(e, cand, cues))
    return merge_duplicates(cand, cues)


def _pair_candidates(seg: Segments, ij: NDArray, r_map: NDArray, fx: float,
                     cues: Cues) -> Candidates:
    i, j = ij[:, 0], ij[:, 1]
    di, dj = seg.direction[i], seg.direction[j]
    cos_par = np.abs(np.sum(di * dj, axis=1))
    tol = np.radians(cues.angle_tolerance_deg)
    # Gradients antiparallel.
    dn = np.angle(np.exp(1j * (seg.normal_angle[i] - seg.normal_angle[j] - np.pi)))
    ok = (cos_par >= np.cos(tol)) & (np.abs(dn) <= tol)
    i, j, di, dj = i[ok], j[ok], di[ok], dj[ok]
    if i.size == 0:
        return Candidates()
    # Common axis: the mean direction (aligned), and its normal.
    dj = dj * np.sign(np.sum(di * dj, axis=1))[:, None]
    axis = di + dj
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    normal = np.stack([-axis[:, 1], axis[:, 0]], 1)
    ci, cj = seg.centre[i], seg.centre[j]
    sep = np.sum((cj - ci) * normal, axis=1)
    # Both gradients point out of the body, or both into it.
    ni = np.stack([np.cos(seg.normal_angle[i]), np.sin(seg.normal_angle[i])], 1)
    nj = np.stack([np.cos(seg.normal_angle[j]), np.sin(seg.normal_angle[j])], 1)
    out_i = np.sign(np.sum(ni * normal, axis=1)) * -np.sign(sep)
    out_j = np.sign(np.sum(nj * normal, axis=1)) * np.sign(sep)
    ok = out_i == out_j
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
    ok &= (width >= lo_w * w_exp) & (width <= hi_w * w_exp)
    ok &= overlap >= cues.min_aspect * w_exp
    ok &= overlap <= (1 + cues.length_tolerance) * fx * cues.length / r_c
    ok &= r_c <= cues.max_range
    if not ok.any():
        return Candidates()
    k = np.flatnonzero(ok)
    i, j = i[k], j[k]
    coverage = overlap[k] / np.maximum(seg.length[i], seg.length[j])
    strength = 0.5 * (seg.strength[i] + seg.strength[j])
    score = coverage * strength * np.minimum(overlap[k] / w_exp[k], 10.0)
    ends = np.stack([centre[k] - axis[k] * overlap[k, None] / 2,
                     centre[k] + axis[k] * overlap[k, None] / 2], 1)
    return Candidates(centre[k], ends, np.mod(np.arctan2(axis[k, 1], axis[k, 0]), np.pi),
                      score, width[k], w_exp[k], r_c[k])


def _interior_ok(edges: NDArray, cand: Candidates, cues: Cues, samples: int = 9) -> NDArray:
    """Candidates whose band between the sides (inner 60% of the width, the middle 80% of
    the length) holds few edge pixels, sampled on a small grid."""
    t = np.linspace(-0.4, 0.4, samples)
    s = np.linspace(-0.3, 0.3, 5)
    axis = np.stack([np.cos(cand.axis_angle), np.sin(cand.axis_angle)], 1)
    normal = np.stack([-axis[:, 1], axis[:, 0]], 1)
    length = np.linalg.norm(cand.ends[:, 1] - cand.ends[:, 0], axis=1)
    pts = (cand.centre[:, None, None, :]
           + (t[None, :, None, None] * length[:, None, None, None]) * axis[:, None, None, :]
           + (s[None, None, :, None] * cand.width[:, None, None, None]) * normal[:, None, None, :])
    frac = _sample(edges, pts).reshape(len(cand), -1).mean(axis=1)
    return np.flatnonzero(frac <= cues.max_interior_edges)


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
