"""Edge maps against ground truth: the BSDS500 boundary benchmark protocol, and Pratt's FOM.

Predicted and ground-truth edge pixels are matched one to one within a distance tolerance,
maximising the number of matches and, among maximal matchings, minimising total distance.
The pairs within the tolerance form a sparse bipartite graph; it is split into connected
components (``scipy.sparse.csgraph.connected_components``) and each is solved exactly by
``scipy.optimize.linear_sum_assignment`` on a dense cost matrix in which a missing pair
costs more than any set of real ones, so that the optimum first matches as many pixels as
possible, then the nearest ones. Deterministic: no random tie-breaking.

Against a single annotation only the size of that matching enters the counts
(``cntR = cntP``), and :func:`match_count` finds it by one Hopcroft-Karp run on the whole
graph (``scipy.sparse.csgraph.maximum_bipartite_matching``), 0.2x the time of the
assignments (27 ms against 121 ms for a 750x500 map at 2 px) with identical counts; which
pixels are matched, and so the distances, matter only for the union over several
annotators, where :func:`edge_counts` still runs :func:`match_edges`.

ODS, OIS and AP follow the official MATLAB ``boundaryBench`` (``collect_eval_bdry``):
thresholds ``linspace(1/(K+1), 1-1/(K+1), K)``, ``pb >= t``, thinning (``bwmorph thin``,
here ``skimage.morphology.thin``, the same Lam-Lee-Suen algorithm), counts per annotator.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage as ndi
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix, csr_array
from scipy.sparse.csgraph import connected_components, maximum_bipartite_matching
from skimage.morphology import thin


def _offsets(radius: float) -> tuple[NDArray, NDArray, NDArray]:
    r = int(np.floor(radius))
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    d = np.hypot(dy, dx)
    keep = d <= radius
    return dy[keep], dx[keep], d[keep]


def match_edges(pred: ArrayLike, gt: ArrayLike, max_dist: float,
                ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """One-to-one matching of edge pixels within ``max_dist`` pixels.

    Returns the matched pixels of ``pred`` and of ``gt`` as boolean maps.
    """
    p, g = _check_pair(pred, gt, max_dist)
    mp, mg = np.zeros_like(p), np.zeros_like(g)
    pr, pc = np.nonzero(p)
    gr, gc = np.nonzero(g)
    if pr.size == 0 or gr.size == 0:
        return mp, mg
    h, w = p.shape
    gid = np.full(p.shape, -1, np.int64)
    gid[gr, gc] = np.arange(gr.size)
    rows, cols, dists = [], [], []
    for dy, dx, d in zip(*_offsets(max_dist), strict=True):
        r, c = pr + dy, pc + dx
        ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        j = np.full(pr.size, -1, np.int64)
        j[ok] = gid[r[ok], c[ok]]
        hit = j >= 0
        rows.append(np.flatnonzero(hit))
        cols.append(j[hit])
        dists.append(np.full(np.count_nonzero(hit), d))
    i = np.concatenate(rows)
    j = np.concatenate(cols)
    d = np.concatenate(dists)
    if i.size == 0:
        return mp, mg
    # Only pixels with a candidate partner take part; the others stay unmatched.
    ui, i = np.unique(i, return_inverse=True)
    uj, j = np.unique(j, return_inverse=True)
    n_p, n_g = ui.size, uj.size
    graph = coo_matrix((np.ones(i.size), (i, n_p + j)), shape=(n_p + n_g, n_p + n_g))
    n_comp, label = connected_components(graph, directed=False)
    comp_p, comp_g = label[:n_p], label[n_p:]
    size_p = np.bincount(comp_p, minlength=n_comp)
    size_g = np.bincount(comp_g, minlength=n_comp)
    comp = comp_p[i]
    # Components with one pixel on a side (most of them): its nearest partner, vectorised.
    simple = (size_p[comp] == 1) | (size_g[comp] == 1)
    if simple.any():
        k = np.flatnonzero(simple)
        k = k[np.lexsort((d[k], comp[k]))]
        first = k[np.r_[True, comp[k][1:] != comp[k][:-1]]]
        mp[pr[ui[i[first]]], pc[ui[i[first]]]] = True
        mg[gr[uj[j[first]]], gc[uj[j[first]]]] = True
    hard = np.flatnonzero(~simple)
    if hard.size:
        order = hard[np.argsort(comp[hard], kind="stable")]
        i, j, d, comp = i[order], j[order], d[order], comp[order]
        cuts = np.flatnonzero(np.r_[True, comp[1:] != comp[:-1], True])
        p_of = _members(comp_p, n_comp)
        g_of = _members(comp_g, n_comp)
        for lo, hi in itertools.pairwise(cuts):
            ps, gs = p_of[comp[lo]], g_of[comp[lo]]
            # Dense assignment on the component: a real pair costs its distance, a
            # non-pair more than any set of real ones, so cardinality comes first.
            big = (max_dist + 1.0) * (min(ps.size, gs.size) + 1)
            cost = np.full((ps.size, gs.size), big)
            cost[np.searchsorted(ps, i[lo:hi]), np.searchsorted(gs, j[lo:hi])] = d[lo:hi]
            r, c = linear_sum_assignment(cost)
            real = cost[r, c] < big
            mp[pr[ui[ps[r[real]]]], pc[ui[ps[r[real]]]]] = True
            mg[gr[uj[gs[c[real]]]], gc[uj[gs[c[real]]]]] = True
    return mp, mg


def match_count(pred: ArrayLike, gt: ArrayLike, max_dist: float) -> int:
    """The number of pairs in a maximum one-to-one matching of edge pixels within
    ``max_dist`` pixels: the size of :func:`match_edges`' matching, found faster.

    :func:`match_edges` maximises the number of matches first and only then minimises
    their total distance, so its matching has exactly this many pairs; against one
    annotation that number is all the counts need (``cntR = cntP``). The distances only
    decide *which* pixels are matched, which matters for the union over several
    annotations. One Hopcroft-Karp run
    (``scipy.sparse.csgraph.maximum_bipartite_matching``) on the sparse graph of pairs
    within the tolerance, instead of an assignment problem per connected component.

    Examples
    --------
    >>> gt = np.zeros((5, 12), bool); gt[2, [2, 4]] = True
    >>> pred = np.zeros_like(gt); pred[2, [3, 5]] = True
    >>> match_count(pred, gt, 1.5)
    2
    """
    p, g = _check_pair(pred, gt, max_dist)
    # Hopcroft-Karp's work grows with the rows: the smaller side goes there. The
    # neighbourhood is symmetric, so either side may look for partners in the other.
    rows_map, cols_map = (p, g) if np.count_nonzero(p) <= np.count_nonzero(g) else (g, p)
    h, w = p.shape
    r = int(np.floor(max_dist))
    width = w + 2 * r
    rows_at = np.flatnonzero(rows_map)
    cols_at = np.flatnonzero(cols_map)
    if rows_at.size == 0 or cols_at.size == 0:
        return 0

    def padded(flat: NDArray) -> NDArray:  # flat index in the image padded by r
        return (flat // w + r) * width + flat % w + r

    col_id = np.full((h + 2 * r) * width, -1, np.int32)  # padded: no bounds checks
    col_id[padded(cols_at)] = np.arange(cols_at.size, dtype=np.int32)
    dy, dx, _ = _offsets(max_dist)
    # (n_rows, n_offsets) partner ids, read row by row: the CSR order.
    cand = col_id[padded(rows_at)[:, None] + (dy * width + dx)[None, :]]
    hit = cand >= 0
    indptr = np.zeros(rows_at.size + 1, np.int32)
    np.cumsum(np.count_nonzero(hit, axis=1), out=indptr[1:])
    graph = csr_array((np.ones(int(indptr[-1]), np.int8), cand[hit], indptr),
                      shape=(rows_at.size, cols_at.size))
    return int(np.count_nonzero(maximum_bipartite_matching(graph, perm_type="column") >= 0))


def _check_pair(pred: ArrayLike, gt: ArrayLike, max_dist: float,
                ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    p = np.asarray(pred, dtype=bool)
    g = np.asarray(gt, dtype=bool)
    if p.shape != g.shape or p.ndim != 2:
        raise ValueError(f"`pred` and `gt` must be 2-D of one shape, got {p.shape}, {g.shape}")
    if isinstance(max_dist, bool) or not isinstance(max_dist, int | float | np.integer
                                                     | np.floating):
        raise TypeError(f"`max_dist` must be a real number, got {max_dist!r}")
    if not (np.isfinite(max_dist) and max_dist >= 0):
        raise ValueError(f"`max_dist` must be non-negative, got {max_dist!r}")
    return p, g


def _members(label: NDArray, n: int) -> list[NDArray]:
    """Sorted member indices of each label."""
    order = np.argsort(label, kind="stable")
    bounds = np.searchsorted(label[order], np.arange(n + 1))
    return [order[bounds[k]:bounds[k + 1]] for k in range(n)]


def fmeasure(r: float | NDArray, p: float | NDArray):
    """``2 P R / (P + R)``, 0 where both are 0 (no NaN)."""
    r, p = np.asarray(r, float), np.asarray(p, float)
    s = p + r
    return np.where(s > 0, 2 * p * r / np.where(s > 0, s, 1), 0.0)


@dataclass(frozen=True)
class Counts:
    """Matched ground-truth pixels, ground-truth pixels, matched predictions, predictions."""

    cntR: int
    sumR: int
    cntP: int
    sumP: int

    @property
    def recall(self) -> float:
        return self.cntR / self.sumR if self.sumR else 0.0

    @property
    def precision(self) -> float:
        return self.cntP / self.sumP if self.sumP else 0.0

    @property
    def f(self) -> float:
        return float(fmeasure(self.recall, self.precision))


def edge_counts(pred: ArrayLike, gts: list[ArrayLike] | ArrayLike, max_dist: float) -> Counts:
    """BSDS counts of one binary prediction against one or several annotations."""
    p = np.asarray(pred, dtype=bool)
    gts = [gts] if np.ndim(gts) == 2 else list(gts)
    if len(gts) == 1:  # one annotation: the matching's size is all that counts
        g = np.asarray(gts[0], dtype=bool)
        n = match_count(p, g, max_dist)
        return Counts(n, int(g.sum()), n, int(p.sum()))
    cntR = sumR = 0
    matched_pred = np.zeros_like(p)
    for g in gts:
        g = np.asarray(g, dtype=bool)
        mp, mg = match_edges(p, g, max_dist)
        cntR += int(mg.sum())
        sumR += int(g.sum())
        matched_pred |= mp
    return Counts(cntR, sumR, int(matched_pred.sum()), int(p.sum()))


def precision_recall(pred: ArrayLike, gt: ArrayLike, max_dist: float = 2.0) -> dict[str, float]:
    """Precision, recall and F of a binary edge map (one-to-one matching)."""
    c = edge_counts(pred, gt, max_dist)
    return {"precision": c.precision, "recall": c.recall, "f": c.f}


def pratt_fom(pred: ArrayLike, gt: ArrayLike, alpha: float = 1.0 / 9.0) -> float:
    """Pratt's figure of merit ``sum_pred 1 / (1 + alpha d**2) / max(N_gt, N_pred)``,
    ``d`` the distance to the nearest ground-truth pixel; 1 for identical maps, 0 when
    either is empty (and both empty gives 1)."""
    p = np.asarray(pred, dtype=bool)
    g = np.asarray(gt, dtype=bool)
    n = max(int(p.sum()), int(g.sum()))
    if n == 0:
        return 1.0
    if not g.any() or not p.any():
        return 0.0
    d = ndi.distance_transform_edt(~g)[p]
    return float(np.sum(1.0 / (1.0 + alpha * d**2)) / n)


def thresholds(k: int) -> NDArray[np.float64]:
    """The benchmark's ``linspace(1/(K+1), 1-1/(K+1), K)``."""
    return np.linspace(1.0 / (k + 1), 1.0 - 1.0 / (k + 1), k)


def image_counts(pb: ArrayLike, gts: list[ArrayLike], *, n_thresholds: int = 99,
                 max_dist_fraction: float = 0.0075, thin_maps: bool = True) -> NDArray:
    """Counts ``(K, 4)`` = cntR, sumR, cntP, sumP per threshold for one soft map."""
    pb = np.asarray(pb, dtype=np.float64)
    max_dist = max_dist_fraction * float(np.hypot(*pb.shape))
    out = np.zeros((n_thresholds, 4), np.int64)
    for k, t in enumerate(thresholds(n_thresholds)):
        b = pb >= t
        if thin_maps and b.any():
            b = thin(b)
        c = edge_counts(b, gts, max_dist)
        out[k] = (c.cntR, c.sumR, c.cntP, c.sumP)
    return out


def _max_f(t, r, p):
    best = (t[0], r[0], p[0], float(fmeasure(r[0], p[0])))
    d = np.linspace(0, 1, 100)
    for i in range(1, len(t)):
        tt = t[i] * d + t[i - 1] * (1 - d)
        rr = r[i] * d + r[i - 1] * (1 - d)
        pp = p[i] * d + p[i - 1] * (1 - d)
        ff = fmeasure(rr, pp)
        k = int(np.argmax(ff))
        if ff[k] > best[3]:
            best = (tt[k], rr[k], pp[k], float(ff[k]))
    return best


def _rp(c: NDArray) -> tuple[NDArray, NDArray]:
    cntR, sumR, cntP, sumP = (c[..., i].astype(float) for i in range(4))
    return cntR / (sumR + (sumR == 0)), cntP / (sumP + (sumP == 0))


def benchmark(counts: list[NDArray], n_thresholds: int) -> dict[str, float]:
    """ODS, OIS and AP from per-image counts (each ``(K, 4)``), as ``collect_eval_bdry``.

    Returns ``ods_t``, ``ods_r``, ``ods_p``, ``ods`` (F), ``ois_r``, ``ois_p``, ``ois``, ``ap``.
    """
    t = thresholds(n_thresholds)
    total = np.sum(counts, axis=0)
    best_img = np.zeros(4, np.int64)
    for c in counts:
        r, p = _rp(c)
        best_img += c[int(np.argmax(fmeasure(r, p)))]
    R, P = _rp(total)
    ods_t, ods_r, ods_p, ods_f = _max_f(t, R, P)
    r_max, p_max = _rp(best_img)
    ru, idx = np.unique(R, return_index=True)
    pu = P[idx]
    ri = np.linspace(0, 1, 101)
    ap = 0.0
    if ru.size > 1:
        pi = np.interp(ri, ru, pu, left=np.nan, right=np.nan)
        ap = float(np.nansum(pi) * 0.01)
    return {"ods_t": float(ods_t), "ods_r": float(ods_r), "ods_p": float(ods_p),
            "ods": ods_f, "ois_r": float(r_max), "ois_p": float(p_max),
            "ois": float(fmeasure(r_max, p_max)), "ap": ap}
