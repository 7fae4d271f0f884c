"""Edge linking: edge pixels into ordered 8-connected chains, split at junctions.

Vectorised with scipy's sparse graphs: the pixel adjacency graph is built from shifted
masks (a diagonal link is dropped where a 4-neighbour already joins the two pixels, so a
staircase is a path, not a tangle of junctions); pixels with more than two neighbours are
junctions and are cut out; what remains are simple paths and cycles, ordered by one
depth-first traversal (``scipy.sparse.csgraph.depth_first_order``) from a virtual root
linked to one end of each. Connected junction pixels form chains of their own, so the
chains cover every edge pixel exactly once.

Points are (x, y) = (column, row), as everywhere in :mod:`rangescale.recognition`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, depth_first_order

from rangescale.segments import _edge_map

_STEPS = ((0, 1), (1, 0), (1, 1), (1, -1))  # half of the 8-neighbourhood


@dataclass(frozen=True)
class Chains:
    """Edge chains, concatenated: chain ``k`` is ``slice(start[k], start[k + 1])``.

    Attributes
    ----------
    rows, cols : (P,) int
        Pixel coordinates in chain order (``cols`` is x, ``rows`` is y).
    start : (K + 1,) int
        Offsets of the chains in ``rows`` / ``cols``.
    junction : (K,) bool
        Whether the chain is a cluster of junction pixels rather than a path.
    """

    rows: NDArray[np.intp]
    cols: NDArray[np.intp]
    start: NDArray[np.intp]
    junction: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.start) - 1

    @property
    def sizes(self) -> NDArray[np.intp]:
        return np.diff(self.start)

    @property
    def label(self) -> NDArray[np.intp]:
        """Chain index of every pixel, in chain order."""
        return np.repeat(np.arange(len(self)), self.sizes)

    def xy(self, k: int) -> NDArray[np.intp]:
        """(n, 2) ordered (x, y) = (column, row) of the pixels of chain ``k``."""
        s = slice(self.start[k], self.start[k + 1])
        return np.stack([self.cols[s], self.rows[s]], 1)

    def sample(self, image: ArrayLike) -> NDArray:
        """Values of ``image`` along the chains (in chain order)."""
        return np.asarray(image)[self.rows, self.cols]


def _adjacency(edges: NDArray[np.bool_], index: NDArray[np.intp]):
    h, w = edges.shape
    a_list, b_list = [], []
    for dr, dc in _STEPS:
        r0, r1 = max(0, -dr), h - max(0, dr)
        c0, c1 = max(0, -dc), w - max(0, dc)
        src = edges[r0:r1, c0:c1]
        dst = edges[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        link = src & dst
        if dr and dc:  # diagonal: only when no 4-neighbour path joins the two pixels
            via_row = edges[r0 + dr:r1 + dr, c0:c1]
            via_col = edges[r0:r1, c0 + dc:c1 + dc]
            link &= ~(via_row | via_col)
        rr, cc = np.nonzero(link)
        a_list.append(index[rr + r0, cc + c0])
        b_list.append(index[rr + r0 + dr, cc + c0 + dc])
    return np.concatenate(a_list), np.concatenate(b_list)


def link_edges(edges: ArrayLike) -> Chains:
    """Ordered 8-connected chains of an edge map, split at junctions.

    Parameters
    ----------
    edges : (H, W) array_like of bool

    Returns
    -------
    Chains
        Every edge pixel in exactly one chain; path chains are ordered end to end
        (cycles from their first pixel round).

    See Also
    --------
    rangescale.salience.chain_salience : length, strength and straightness per chain.
    skimage.measure.label : connected regions without order or junction splitting.

    Examples
    --------
    A T splits into three paths and the junction pixel:

    >>> e = np.zeros((7, 7), bool); e[5, :] = True; e[:5, 3] = True
    >>> chains = link_edges(e)
    >>> sorted(chains.sizes.tolist()), int(chains.junction.sum())
    ([1, 3, 3, 5], 1)
    >>> chains.xy(int(np.argmax(chains.junction))).tolist()
    [[3, 5]]
    """
    e = _edge_map(edges)
    rows, cols = np.nonzero(e)
    n = rows.size
    if n == 0:
        z = np.zeros(0, np.intp)
        return Chains(z, z, np.zeros(1, np.intp), np.zeros(0, bool))
    index = np.full(e.shape, -1, np.intp)
    index[rows, cols] = np.arange(n)
    a, b = _adjacency(e, index)
    degree = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    junction = degree > 2
    # Paths and cycles: links between non-junction pixels only.
    keep = ~junction[a] & ~junction[b]
    pa, pb = a[keep], b[keep]
    graph = coo_matrix((np.ones(pa.size), (pa, pb)), shape=(n, n)).tocsr()
    graph = graph + graph.T
    _n_comp, comp = connected_components(graph, directed=False)
    # Junction pixels: their own components (linked among themselves).
    ja, jb = a[junction[a] & junction[b]], b[junction[a] & junction[b]]
    jgraph = coo_matrix((np.ones(ja.size), (ja, jb)), shape=(n, n))
    _n_j, jcomp = connected_components(jgraph, directed=False)
    path_degree = np.asarray((graph > 0).sum(axis=1)).ravel()
    # One start per path component: an end (degree <= 1) if it has one, else its first
    # pixel (a cycle).
    is_path = ~junction
    order_key = np.where(path_degree <= 1, 0, 1)
    cand = np.flatnonzero(is_path)
    cand = cand[np.lexsort((cand, order_key[cand], comp[cand]))]
    first = cand[np.r_[True, comp[cand][1:] != comp[cand][:-1]]]
    root = n
    g = graph.tocoo()
    full = coo_matrix((np.r_[g.data, np.ones(first.size)],
                       (np.r_[g.row, np.full(first.size, root)], np.r_[g.col, first])),
                      shape=(n + 1, n + 1)).tocsr()
    order = depth_first_order(full, root, directed=True, return_predecessors=False)[1:]
    # depth_first_order visits components one after another; group by component.
    labels_path = comp[order]
    cut = np.r_[0, np.flatnonzero(labels_path[1:] != labels_path[:-1]) + 1, order.size]
    pieces = [order[cut[k]:cut[k + 1]] for k in range(cut.size - 1)]
    flags = [False] * len(pieces)
    jpix = np.flatnonzero(junction)
    if jpix.size:
        jpix = jpix[np.argsort(jcomp[jpix], kind="stable")]
        jl = jcomp[jpix]
        jcut = np.r_[0, np.flatnonzero(jl[1:] != jl[:-1]) + 1, jpix.size]
        pieces += [jpix[jcut[k]:jcut[k + 1]] for k in range(jcut.size - 1)]
        flags += [True] * (jcut.size - 1)
    ordered = np.concatenate(pieces)
    start = np.r_[0, np.cumsum([p.size for p in pieces])].astype(np.intp)
    return Chains(rows[ordered], cols[ordered], start, np.array(flags, bool))
