import dataclasses

import numpy as np
import pytest

from rangescale import canny, detect_edges
from rangescale.chains import link_edges
from rangescale.salience import chain_salience


def _covered_once(edges, chains):
    pix = list(zip(chains.rows.tolist(), chains.cols.tolist(), strict=True))
    return len(pix) == len(set(pix)) == int(edges.sum()) and all(edges[r, c] for r, c in pix)


def test_chains_cover_every_edge_pixel_once(camera_image):
    for sigma in (1.0, 2.0, 4.0):
        e = canny(camera_image, sigma)
        chains = link_edges(e)
        assert _covered_once(e, chains)
        for k in np.flatnonzero(~chains.junction):  # paths are ordered: unit steps
            p = chains.xy(int(k))
            if len(p) > 1:
                assert np.abs(np.diff(p, axis=0)).max() == 1


def test_chains_split_at_a_junction():
    e = np.zeros((30, 30), bool)
    e[15, 2:28] = True  # a horizontal line ...
    e[2:15, 14] = True  # ... and a vertical one meeting it: a T
    chains = link_edges(e)
    assert _covered_once(e, chains)
    assert chains.junction.sum() == 1
    assert sorted(chains.sizes[~chains.junction].tolist()) == [12, 13, 13]


def test_straight_line_world_length():
    e = np.zeros((100, 300), bool)
    e[50, 20:230] = True  # 210 px
    chains = link_edges(e)
    s = chain_salience(chains, np.ones(e.shape), np.zeros(e.shape), np.full(e.shape, 10.0),
                       700.0)
    assert s.length_px[0] == pytest.approx(210.0)
    assert s.length_m[0] == pytest.approx(210.0 * 10.0 / 700.0)
    assert s.curvature_px[0] == 0.0
    diag = np.eye(60, dtype=bool)
    s = chain_salience(link_edges(diag), np.ones(diag.shape), np.zeros(diag.shape),
                       np.full(diag.shape, 7.0), 700.0)
    assert s.length_px[0] == pytest.approx(59 * np.sqrt(2) + 1)


def test_circle_is_less_straight_than_a_line_and_range_normalises():
    yy, xx = np.mgrid[:200, :300]
    disc = (np.hypot(yy - 100, xx - 100) < 40).astype(float)
    bar = ((yy > 90) & (yy < 110) & (xx > 160) & (xx < 290)).astype(float)
    res = detect_edges(disc + bar, 1.0)
    chains = link_edges(res.edges)
    near = chain_salience(chains, res.magnitude, res.orientation, np.full(disc.shape, 5.0),
                          700.0)
    far = chain_salience(chains, res.magnitude, res.orientation, np.full(disc.shape, 20.0),
                         700.0)
    on_circle = np.array([np.hypot(*(chains.xy(k).mean(0) - [100, 100])) < 45
                          for k in range(len(chains))])
    long = chains.sizes > 40
    assert np.nanmin(near.curvature_px[on_circle & long]) > np.nanmax(
        near.curvature_px[~on_circle & long])
    # Same image edges farther away: the same pixel curvature is a smaller world curvature.
    ok = on_circle & long
    np.testing.assert_allclose(far.curvature_m[ok], near.curvature_m[ok] / 4, rtol=1e-9)
    np.testing.assert_allclose(far.length_m[ok], near.length_m[ok] * 4, rtol=1e-9)


def test_empty_and_bad_input():
    chains = link_edges(np.zeros((5, 5), bool))
    assert len(chains) == 0
    with pytest.raises(ValueError, match="2-D"):
        link_edges(np.zeros(5, bool))
    e = np.zeros((5, 5), bool)
    e[2, 1:4] = True
    with pytest.raises(ValueError, match="range_m"):
        chain_salience(link_edges(e), np.ones((5, 5)), np.zeros((5, 5)),
                       np.full((5, 5), np.nan), 700.0)


def test_chain_points_are_x_y_and_salience_is_a_frozen_table():
    e = np.zeros((40, 60), bool)
    e[30, 5:45] = True  # row 30, columns 5-44
    chains = link_edges(e)
    p = chains.xy(0)
    assert (p[:, 1] == 30).all()
    assert sorted(p[:, 0].tolist()) == list(range(5, 45))
    assert np.abs(np.diff(p[:, 0])).max() == 1  # ordered end to end
    s = chain_salience(chains, np.full(e.shape, 2.0), np.zeros(e.shape),
                       np.full(e.shape, 14.0), 700.0)
    assert len(s) == len(chains) == 1
    assert s.strength_px[0] == pytest.approx(2.0 * 40)
    assert s.range_m[0] == 14.0
    assert list(s.to_dict()) == ["length_px", "length_m", "strength_px", "strength_m",
                                 "curvature_px", "curvature_m", "range_m"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.length_px = np.zeros(1)
    with pytest.raises(ValueError, match="fx"):
        chain_salience(chains, np.ones(e.shape), np.zeros(e.shape), np.ones(e.shape), -1.0)
