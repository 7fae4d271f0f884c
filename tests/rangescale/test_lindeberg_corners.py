import math

import numpy as np
import pytest
from scipy import ndimage as ndi

from rangescale import ScaleBank, canny, detect_corners, foerstner, lindeberg_scale
from rangescale.scale import gaussian_kernels


@pytest.mark.parametrize("sigma_blur", [1.3, 1.6, 2.0, 2.5, 2.8])
def test_lindeberg_selects_the_blur_scale(sigma_blur):
    img = np.zeros((64, 96))
    img[:, 48:] = 1.0
    img = ndi.gaussian_filter(img, sigma_blur)
    s = lindeberg_scale(img)
    t0, t = sigma_blur**2, float(s[32, 47]) ** 2
    assert abs(t - t0) <= 0.25 * t0, (t, t0)


def test_lindeberg_map_is_inside_the_bank_and_feeds_canny(camera_image):
    bank = ScaleBank(1.0, 4)
    s = lindeberg_scale(camera_image, bank=bank)
    assert s.shape == camera_image.shape
    assert s.min() >= bank.sigma_min and s.max() <= bank.sigma_max
    assert canny(camera_image, s, bank=bank).any()


def _select_reference(gx, gy, coef, bank):
    # The selection in numpy, as it was written before it was compiled.
    strength = np.stack([np.float32(c) * (x * x + y * y) for c, x, y in zip(coef, gx, gy,
                                                                              strict=True)])
    best = np.argmax(strength, axis=0)
    k = np.clip(best, 1, bank.levels - 2)
    e_m, e_0, e_p = (np.take_along_axis(strength, (k + o)[None], 0)[0] for o in (-1, 0, 1))
    curvature = e_m - 2 * e_0 + e_p
    concave = curvature < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(concave, (e_m - e_p) / (2 * np.where(concave, curvature, 1)), 0.0)
    z = np.where(concave, np.clip(z, -1.0, 1.0), best - k)
    sigma = np.array([np.float32(bank.sigma0 * math.exp(v * math.log(bank.ratio)))
                      for v in (k + z).ravel().tolist()], np.float32).reshape(k.shape)
    return np.clip(sigma, np.float32(bank.sigma_min), np.float32(bank.sigma_max))


@pytest.mark.parametrize("bank", [ScaleBank(), ScaleBank(2.15, 4), ScaleBank(0.8, 6, 1.5)])
def test_compiled_selection_is_the_numpy_formula(camera_image, bank):
    from rangescale import _kernels
    from rangescale.scale import _filter_levels

    img = camera_image[:90, :110]
    rng = np.random.default_rng(2)
    coef = rng.uniform(0.5, 2.0, bank.levels).astype(np.float32)
    stack, slot = _filter_levels(img, np.ones((bank.levels, 90), bool), ("dx", "dy"), bank, 1)
    stack[:, :, :3] = 0  # flat rows: every level ties, the first wins
    got = np.empty(img.shape, np.float32)
    _kernels.lindeberg_select(stack, slot, coef, bank.sigma0, math.log(bank.ratio),
                              np.float32(bank.sigma_min), np.float32(bank.sigma_max), got)
    want = _select_reference(stack[0, slot], stack[1, slot], coef, bank)
    np.testing.assert_array_equal(got, want)
    assert len(np.unique(got)) > 100  # vertices between levels, not only bank scales


def _correlate_replicate(img: np.ndarray, kx: np.ndarray, ky: np.ndarray) -> np.ndarray:
    """Separable correlation (kx along columns, ky along rows) with replicated borders,
    by explicit sums in float64: the hand computation the detector is checked against."""
    r = len(kx) // 2
    p = np.pad(img.astype(np.float64), r, mode="edge")
    h, w = img.shape
    rows = sum(float(kx[i]) * p[:, i:i + w] for i in range(len(kx)))
    return sum(float(ky[i]) * rows[i:i + h, :] for i in range(len(ky)))


def test_foerstner_w_and_q_match_a_hand_computation_of_n(rng):
    img = rng.random((9, 11))
    sigma = 1.0
    g, dg = (k.astype(np.float64) for k in gaussian_kernels(sigma))
    ix = sigma * _correlate_replicate(img, dg, g)
    iy = sigma * _correlate_replicate(img, g, dg)
    nxx, nxy, nyy = (_correlate_replicate(p, g, g) for p in (ix * ix, ix * iy, iy * iy))
    det, tr = nxx * nyy - nxy**2, nxx + nyy
    f = foerstner(img.astype(np.float32), sigma)
    np.testing.assert_allclose(f.w, 2 * det / tr, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(f.q, 4 * det / tr**2, rtol=1e-4, atol=1e-5)
    # The paper's w is twice scikit-image's det / tr on the same tensor.
    assert not np.allclose(f.w, det / tr, rtol=1e-2)
    # q in [0, 1] follows from the formula (N is positive semi-definite), no clipping:
    # the hand values, computed without any, lie there, and so do the detector's.
    q_hand = 4 * det / tr**2
    assert q_hand.min() > 0 and q_hand.max() <= 1 + 1e-12
    assert f.q.min() >= 0 and f.q.max() <= 1 + 1e-6


def test_foerstner_q_is_one_at_an_isotropic_point_and_zero_on_a_straight_edge():
    yy, xx = np.mgrid[:31, :31]
    blob = np.exp(-((xx - 15.0) ** 2 + (yy - 15.0) ** 2) / (2 * 3.0**2))
    f = foerstner(blob, 2.0)
    assert f.q[15, 15] == pytest.approx(1.0, abs=1e-4)  # Nxx = Nyy, Nxy = 0 by symmetry
    step = np.zeros((20, 20))
    step[:, 10:] = 1.0
    f = foerstner(step, 1.0)
    assert f.q[10, 9] == pytest.approx(0.0, abs=1e-6)  # rank one: one gradient direction
    assert f.w[10, 9] == pytest.approx(0.0, abs=1e-6)
    assert f.q.dtype == np.float32 and f.w.dtype == np.float32


def test_foerstner_square_corners_at_the_right_pixels():
    img = np.zeros((40, 46))
    img[10:30, 12:40] = 1.0  # rows 10-29, columns 12-39
    expected = [(12, 10), (12, 29), (39, 10), (39, 29)]  # (x, y)
    corners = detect_corners(img, 1.0)
    assert sorted(map(tuple, corners.xy.tolist())) == expected
    assert np.all(np.diff(corners.w) <= 0)  # strongest first
    assert np.all(corners.q >= 0.5)
    np.testing.assert_array_equal(corners.w, foerstner(img, 1.0).w[corners.xy[:, 1],
                                                                   corners.xy[:, 0]])
    corners = detect_corners(img, np.full(img.shape, 1.0))
    assert sorted(map(tuple, corners.xy.tolist())) == expected
    # Transposing the image swaps x and y.
    corners_t = detect_corners(img.T, 1.0)
    assert sorted(map(tuple, corners_t.xy[:, ::-1].tolist())) == expected


def test_foerstner_measures():
    img = np.zeros((40, 40))
    img[10:30, 10:30] = 1.0
    f = foerstner(img, 2.0)
    assert f.q[20, 10] < 0.05  # straight edge: one gradient direction
    assert f.q[11, 11] > 0.5  # corner: two directions
    blank = foerstner(np.zeros((16, 16)), 1.0)
    assert not blank.w.any() and not blank.q.any()
    assert len(detect_corners(np.zeros((16, 16)), 1.0)) == 0


def test_corner_bad_input():
    with pytest.raises(ValueError, match="q_min"):
        detect_corners(np.zeros((8, 8)), q_min=2)
    with pytest.raises(ValueError, match="min_distance"):
        detect_corners(np.zeros((8, 8)), min_distance=0)
    with pytest.raises(ValueError, match="window_sigma"):
        foerstner(np.zeros((8, 8)), window_sigma=-1)
    with pytest.raises(ValueError, match="w_min"):
        detect_corners(np.zeros((8, 8)), w_min=-1.0)
    with pytest.raises(TypeError, match="min_distance"):
        detect_corners(np.zeros((8, 8)), min_distance=2.5)
    with pytest.raises(ValueError, match="gamma"):
        lindeberg_scale(np.zeros((8, 8)), gamma=-1)


def test_corners_take_a_scale_map_as_canny_does():
    import rangescale as rs

    img = np.zeros((40, 40), np.float32)
    img[10:30, 10:30] = 1.0
    scale = rs.scale_from_range(np.full(img.shape, 10.0), K=20.0)  # sigma 2 everywhere
    a, b = rs.foerstner(img, scale), rs.foerstner(img, scale.sigma)
    assert np.array_equal(a.w, b.w) and np.array_equal(a.q, b.q)
    assert np.array_equal(rs.detect_corners(img, scale).xy, rs.detect_corners(img, 2.0).xy)


@pytest.mark.parametrize("power", [-55, 40])
def test_lindeberg_detector_does_not_depend_on_the_image_magnitude(power):
    # Filtered at a power-of-two scale near 1, as detect_edges is: the same edges, and
    # magnitudes scaled by exactly the image's factor.
    from rangescale.detectors import lindeberg

    rng = np.random.default_rng(5)
    img = ndi.gaussian_filter(rng.random((60, 90)), 1.5).astype(np.float32)
    ones = np.ones(img.shape, np.float32)
    a = lindeberg(img, ones, fx=700.0)
    b = lindeberg(img * np.float32(2.0**power), ones, fx=700.0)
    assert a.edges.any() and np.array_equal(a.edges, b.edges)
    assert np.array_equal(b.magnitude, a.magnitude * np.float32(2.0**power))
