"""The recognition API: what it exports, and one point convention across its results."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import rangescale
from rangescale import recognition


def test_recognition_exports_are_the_package_exports():
    assert set(recognition.__all__) <= set(rangescale.__all__)
    for name in recognition.__all__:
        assert getattr(rangescale, name) is getattr(recognition, name)
    for name in rangescale.__all__:
        assert hasattr(rangescale, name), name


@pytest.mark.parametrize("cls", [rangescale.Segments, rangescale.Candidates,
                                 rangescale.Cues, rangescale.Chains, rangescale.Salience,
                                 rangescale.Foerstner, rangescale.Corners])
def test_results_are_frozen_dataclasses(cls):
    assert dataclasses.is_dataclass(cls)
    assert cls.__dataclass_params__.frozen


def test_one_point_convention_across_corners_segments_chains_and_candidates():
    # A dark bar in the lower right of a wide image: rows 150-157, columns 500-559,
    # so x (column) and y (row) cannot be confused.
    img = np.full((200, 640), 0.6)
    img[150:158, 500:560] = 0.2
    res = rangescale.detect_edges(img, 1.0)
    range_m = np.full(img.shape, 700 * 0.23 / 8)
    cand = rangescale.find_ordnance(res.edges, res.orientation, range_m, 700.0,
                                    magnitude=res.magnitude, cues=rangescale.Cues.small_bomb())
    assert len(cand) == 1
    np.testing.assert_allclose(cand.centre[0], [529.5, 153.5], atol=1.0)
    assert np.all((cand.ends[0, :, 0] > 495) & (cand.ends[0, :, 0] < 565))
    seg = rangescale.extract_segments(res.edges, res.orientation)
    long = seg.take(seg.length > 40)
    assert len(long) >= 2
    assert np.all(np.abs(long.centre[:, 1] - 153.5) < 6)  # y is the row
    assert np.all(np.abs(long.centre[:, 0] - 529.5) < 6)  # x is the column
    chains = rangescale.link_edges(res.edges)
    xy = np.concatenate([chains.xy(k) for k in range(len(chains))])
    assert res.edges[xy[:, 1], xy[:, 0]].all()
    corners = rangescale.detect_corners(img, 1.0)
    assert sorted(map(tuple, corners.xy.tolist())) == [(500, 150), (500, 157), (559, 150),
                                                       (559, 157)]


@pytest.mark.parametrize("grouped", [False, True])
def test_pair_search_matches_query_ball_point(grouped):
    from scipy.spatial import cKDTree

    from rangescale.segments import _pairs_within

    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 300, (2000, 2))
    pts[:200] = np.round(pts[:200])  # integer positions: distances equal to the radius
    reach = np.where(rng.random(2000) < 0.95, rng.uniform(3, 12, 2000),
                     rng.uniform(12, 120, 2000))
    reach[:200] = np.round(reach[:200])
    hits = cKDTree(pts).query_ball_point(pts, reach)
    want = {(a, b) for a, h in enumerate(hits) for b in h if a != b}
    if not grouped:
        a, b = _pairs_within(pts, reach)
        assert list(zip(a.tolist(), b.tolist(), strict=True)) == sorted(want)
        return
    g_count = 12
    group = rng.integers(0, g_count, 2000)
    a, b = _pairs_within(pts, reach, group=group, n_groups=g_count)
    got = set(zip(a.tolist(), b.tolist(), strict=True))
    near = {(i, j) for i, j in want if (group[i] - group[j]) % g_count in (0, 1, g_count - 1)}
    assert near <= got <= want  # every pair of neighbouring groups; nothing out of reach
