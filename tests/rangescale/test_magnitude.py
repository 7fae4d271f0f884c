"""What the detectors find does not depend on the image's scale (issue 22): the same
edges, corners and disparities at any magnitude within the documented bounds
(``rangescale._validate.IMAGE_MIN`` to ``IMAGE_MAX``), magnitudes scaled with it, and a
clear error beyond them, never NaN or an empty result."""

from __future__ import annotations

import numpy as np
import pytest

import rangescale as rs

#: The documented bounds of an image's largest |value| (rangescale._validate).
IMAGE_MIN, IMAGE_MAX = 2.0**-60, 2.0**60
_RNG = np.random.default_rng(22)
# A textured image with structure: blocks of random grey, lightly blurred, plus noise.
_BLOCKS = np.kron(_RNG.random((6, 10)), np.ones((8, 8)))
IMG = (0.8 * _BLOCKS + 0.05 * _RNG.random(_BLOCKS.shape)).astype(np.float32)
_WIDE = _RNG.random((40, 96)).astype(np.float32)
LEFT, RIGHT = _WIDE[:, :-6], _WIDE[:, 6:]  # LEFT(u) = RIGHT(u - 6): disparity 6

# Powers of two scale float32 exactly; powers of ten do not, so those are compared loosely.
EXACT = [2.0**-55, 2.0**-30, 2.0**-12, 2.0**12, 2.0**30, 2.0**55]
LOOSE = [1e-16, 1e-9, 1e-5, 1e5, 1e9, 1e16]


@pytest.mark.parametrize("s", EXACT, ids=lambda s: f"2^{int(np.log2(s))}")
def test_edges_are_the_same_at_every_power_of_two(s):
    ref = rs.detect_edges(IMG, 1.5)
    got = rs.detect_edges(IMG * np.float32(s), 1.5)
    assert ref.edges.sum() > 50
    assert np.array_equal(got.edges, ref.edges)
    assert np.array_equal(got.magnitude, ref.magnitude * np.float32(s))
    assert got.high_threshold == pytest.approx(ref.high_threshold * s, rel=1e-6)


@pytest.mark.parametrize("s", LOOSE, ids=lambda s: f"{s:g}")
def test_edges_corners_and_disparity_do_not_depend_on_the_scale(s):
    e0, e1 = rs.detect_edges(IMG, 1.5), rs.detect_edges(IMG * np.float32(s), 1.5)
    assert np.isfinite(e1.magnitude).all()
    assert (e0.edges != e1.edges).mean() < 0.002
    np.testing.assert_allclose(e1.magnitude, e0.magnitude * s, rtol=1e-4, atol=1e-6 * s)
    c0, c1 = rs.detect_corners(IMG, 1.5), rs.detect_corners(IMG * np.float32(s), 1.5)
    assert len(c0) > 5
    assert {tuple(p) for p in c1.xy.tolist()} == {tuple(p) for p in c0.xy.tolist()}
    np.testing.assert_allclose(c1.w, c0.w * s**2, rtol=1e-3)
    d0 = rs.stereo_match(LEFT, RIGHT, 10)
    d1 = rs.stereo_match(LEFT * np.float32(s), RIGHT * np.float32(s), 10)
    assert d0.valid.mean() > 0.3
    assert (d0.valid != d1.valid).mean() < 0.01
    both = d0.valid & d1.valid
    np.testing.assert_allclose(d1.values[both], d0.values[both], atol=1e-3)
    assert d1.noise == pytest.approx(d0.noise * s, rel=1e-3, abs=1e-12 * s)


@pytest.mark.parametrize("s", EXACT, ids=lambda s: f"2^{int(np.log2(s))}")
def test_corners_and_disparity_are_exact_at_powers_of_two(s):
    c0, c1 = rs.detect_corners(IMG, 1.5), rs.detect_corners(IMG * np.float32(s), 1.5)
    assert np.array_equal(c1.xy, c0.xy)
    assert np.array_equal(c1.w, c0.w * np.float32(s * s))
    d0 = rs.stereo_match(LEFT, RIGHT, 10)
    d1 = rs.stereo_match(LEFT * np.float32(s), RIGHT * np.float32(s), 10)
    assert np.array_equal(d1.values, d0.values, equal_nan=True)


@pytest.mark.parametrize("s", [IMAGE_MAX * 4, 1e30, IMAGE_MIN / 4, 1e-30],
                         ids=["4x-max", "1e30", "min/4", "1e-30"])
def test_beyond_the_bounds_is_a_clear_error(s):
    with pytest.raises(ValueError, match=r"`image` peaks at"):
        rs.detect_edges(IMG * np.float32(s), 1.5)
    with pytest.raises(ValueError, match=r"`image` peaks at"):
        rs.detect_corners(IMG * np.float32(s), 1.5)
    with pytest.raises(ValueError, match=r"`left` peaks at"):
        rs.stereo_match(LEFT * np.float32(s), RIGHT, 10)


def test_an_all_zero_image_is_not_refused():
    res = rs.detect_edges(np.zeros((8, 8), np.float32), 1.0)
    assert not res.edges.any() and np.isfinite(res.magnitude).all()
