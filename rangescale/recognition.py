"""The recognizer's public pieces, in one place.

Ordnance of known size is recognised from an edge map, its gradients and a range map
(paper section 8; the cues are listed in :mod:`rangescale.ordnance`):

1. :func:`extract_segments` groups edge pixels of one gradient direction into straight
   :class:`Segments`; :func:`merge_collinear` joins the pieces of one line;
2. :func:`find_ordnance` pairs segments at the width the body of :class:`Cues` has at
   their range and returns :class:`Candidates`, best first;
3. :func:`merge_duplicates` keeps the best of candidates that describe one object (also
   across methods, after :meth:`Candidates.concatenate`).

Edge salience (paper section 6) works on the same edge maps: :func:`link_edges` orders
edge pixels into :class:`Chains`, and :func:`chain_salience` measures each chain's
length, strength and straightness in the image and in the world (:class:`Salience`).

Conventions
-----------
Points are (x, y) = (column, row) pixel coordinates, as in OpenCV and
:class:`rangescale.PinholeCamera`; an image is sampled at them as ``image[y, x]``.
Directions are angles ``atan2(dy, dx)`` in radians: gradient directions (which keep
their polarity, dark to light) in (-pi, pi], axis directions modulo pi. Results are
frozen dataclasses of numpy arrays.

Examples
--------
>>> import numpy as np
>>> from rangescale import detect_edges
>>> from rangescale.recognition import Cues, find_ordnance
>>> img = np.full((120, 200), 0.6); img[56:64, 60:120] = 0.2   # a dark 8 x 60 px bar
>>> res = detect_edges(img, 1.0)
>>> range_m = np.full(img.shape, 700 * 0.23 / 8)   # where a 0.23 m body is 8 px wide
>>> cand = find_ordnance(res.edges, res.orientation, range_m, 700.0,
...                      magnitude=res.magnitude, cues=Cues.small_bomb())
>>> len(cand), float(cand.expected_width[0])
(1, 8.0)
"""

from rangescale.chains import Chains, link_edges
from rangescale.ordnance import (
    SMALL_BOMB_SIZE,
    Candidates,
    Cues,
    find_ordnance,
    merge_duplicates,
)
from rangescale.salience import Salience, chain_salience
from rangescale.segments import Segments, extract_segments, merge_collinear

__all__ = [
    "SMALL_BOMB_SIZE",
    "Candidates",
    "Chains",
    "Cues",
    "Salience",
    "Segments",
    "chain_salience",
    "extract_segments",
    "find_ordnance",
    "link_edges",
    "merge_collinear",
    "merge_duplicates",
]
