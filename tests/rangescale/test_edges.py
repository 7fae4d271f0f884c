import cv2
import numpy as np
import pytest
from scipy import ndimage as ndi
from skimage import data, feature
from skimage.filters import apply_hysteresis_threshold

from rangescale import ScaleBank, canny, detect_edges, scale_from_range
from rangescale.edges import hysteresis


def f_measure(pred, gt, tol=1.0):
    """Symmetric F with a distance tolerance (not one-to-one; enough for agreement)."""
    if not pred.any() or not gt.any():
        return float(pred.any() == gt.any())
    d_gt = ndi.distance_transform_edt(~gt)
    d_pred = ndi.distance_transform_edt(~pred)
    p = np.mean(d_gt[pred] <= tol)
    r = np.mean(d_pred[gt] <= tol)
    return 2 * p * r / (p + r) if p + r else 0.0


def _grey(name):
    img = getattr(data, name)()
    if img.ndim == 3:
        img = (255 * np.dot(img[..., :3] / 255.0, [0.2125, 0.7154, 0.0721])).astype(np.uint8)
    return img


@pytest.mark.parametrize("name", ["camera", "coins", "moon", "astronaut"])
@pytest.mark.parametrize("sigma", [2.0, 3.0])
def test_agrees_with_skimage_canny(name, sigma):
    img = _grey(name)
    ours = canny(img, sigma, 0.8, 0.9, use_quantiles=True)
    theirs = feature.canny(img, sigma, 0.8, 0.9, use_quantiles=True)
    f = f_measure(ours, theirs)
    assert f >= 0.9, f"{name} sigma={sigma}: F={f:.3f}"


@pytest.mark.parametrize("name", ["camera", "coins", "moon"])
@pytest.mark.parametrize("sigma", [1.0, 1.5, 2.0])
def test_agrees_with_skimage_canny_at_its_effective_scale(name, sigma):
    # scikit-image differentiates the smoothed image with Sobel masks, whose [1, 2, 1] / 4
    # smoothing adds variance 1/2: its canny(sigma) is a Gaussian derivative at
    # sqrt(sigma**2 + 1/2). At small sigma that difference dominates (F = 0.89 at 1.0).
    img = _grey(name)
    ours = canny(img, np.sqrt(sigma**2 + 0.5), 0.8, 0.9, use_quantiles=True)
    theirs = feature.canny(img, sigma, 0.8, 0.9, use_quantiles=True)
    f = f_measure(ours, theirs)
    assert f >= 0.95, f"{name} sigma={sigma}: F={f:.3f}"


def test_step_edge_is_one_pixel_wide_at_every_scale():
    img = np.zeros((40, 60))
    img[:, 30:] = 1.0
    for s in (1.0, 2.0, 4.0, np.full(img.shape, 2.0)):
        e = canny(img, s)
        cols = np.flatnonzero(e.any(axis=0))
        assert cols.tolist() == [29], cols
    # Columns 29 and 30 tie exactly on the full grid (the suppression keeps the first);
    # at sigma 3 the bank's level 4 comes from a grid of every other pixel, which is not
    # symmetric about 29.5, and breaks the tie by 1e-5 either way.
    cols = np.flatnonzero(canny(img, np.full(img.shape, 3.0)).any(axis=0))
    assert cols.tolist() in ([29], [30]), cols


def test_hysteresis_equals_scipy_labelling(rng):
    # Canny links 8-connected pixels, as skimage.feature.canny does;
    # skimage.filters.apply_hysteresis_threshold links 4-connected ones, so it is checked
    # on 4-separable input and the 8-connected rule against scipy's labelling.
    values = rng.random((120, 90)).astype(np.float32) * (rng.random((120, 90)) > 0.5)
    for low, high in ((0.2, 0.9), (0.5, 0.5), (0.0, 0.99)):
        labels, n = ndi.label(values > low, np.ones((3, 3)))
        good = np.zeros(n + 1, bool)
        good[labels[values > high]] = True
        good[0] = False
        np.testing.assert_array_equal(hysteresis(values, low, high), good[labels])
    blocks = np.kron(rng.random((12, 9)), np.ones((4, 4))).astype(np.float32)
    blocks[::4, :] = 0
    blocks[:, ::4] = 0  # 4-pixel blocks with 1-pixel gaps: 4- and 8-connectivity agree
    np.testing.assert_array_equal(hysteresis(blocks, 0.3, 0.8),
                                  apply_hysteresis_threshold(blocks, 0.3, 0.8))


def test_adaptive_thresholds_follow_the_rule(camera_image):
    res = detect_edges(camera_image, 2.0)
    assert res.high_threshold == pytest.approx(np.quantile(res.magnitude, 0.7), rel=1e-6)
    assert res.low_threshold == pytest.approx(0.4 * res.high_threshold)
    res = detect_edges(camera_image, 2.0, high_quantile=0.9, low_ratio=0.5)
    assert res.high_threshold == pytest.approx(np.quantile(res.magnitude, 0.9), rel=1e-6)
    only_high = detect_edges(camera_image, 2.0, high_threshold=0.05)
    assert only_high.low_threshold == pytest.approx(0.02)


def test_uint8_and_float_give_the_same_edges():
    u8 = data.camera()[::2, ::2]
    f = u8.astype(np.float64) / 255
    np.testing.assert_array_equal(canny(u8, 2.0), canny(f, 2.0))
    np.testing.assert_array_equal(canny(u8, 2.0, 5, 10), canny(f, 2.0, 5 / 255, 10 / 255))
    np.testing.assert_array_equal(canny(u8, 1.5, 0.5, 0.8, use_quantiles=True),
                                  canny(f, 1.5, 0.5, 0.8, use_quantiles=True))


def test_mask_full_equals_none_and_restricts(camera_image):
    img = camera_image[::2, ::2]
    np.testing.assert_array_equal(canny(img, 2.0), canny(img, 2.0, mask=np.ones(img.shape)))
    half = np.zeros(img.shape, bool)
    half[:, : img.shape[1] // 2] = True
    assert not canny(img, 2.0, mask=half)[:, img.shape[1] // 2:].any()


def test_transpose_invariance(camera_image):
    img = camera_image[100:300, 50:350]
    np.testing.assert_array_equal(canny(img.T, 2.0, 0.7, 0.9, use_quantiles=True),
                                  canny(img, 2.0, 0.7, 0.9, use_quantiles=True).T)


def test_constant_image_has_no_edges():
    for img in (np.zeros((30, 30)), np.full((30, 30), 0.3)):
        with np.errstate(all="raise"):
            res = detect_edges(img, np.full(img.shape, 2.0))
        assert not res.edges.any()
        assert np.isfinite(res.magnitude).all()


def test_scale_covariance_under_shrink_with_doubled_range():
    # A scene at range R seen at half the resolution is the same scene at range 2R: with
    # sigma = K / R the shrunk image's edges are the original's, shrunk.
    img = data.camera().astype(np.float32) / 255
    small = cv2.resize(img, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    r = np.tile(np.linspace(2.0, 4.0, img.shape[0], dtype=np.float32)[:, None], (1, img.shape[1]))
    r_small = 2 * cv2.resize(r, small.shape[::-1], interpolation=cv2.INTER_AREA)
    bank = ScaleBank(1.0, 4, 2.0)
    big = canny(img, scale_from_range(r, 16.0, bank=bank).sigma, 0.75, 0.9, use_quantiles=True,
                bank=bank)
    shrunk = canny(small, scale_from_range(r_small, 16.0, bank=bank).sigma, 0.75, 0.9,
                   use_quantiles=True, bank=bank)
    down = cv2.resize(big.astype(np.uint8), small.shape[::-1],
                      interpolation=cv2.INTER_AREA) > 0
    f = f_measure(shrunk, down, tol=1.0)
    assert f >= 0.8, f"F={f:.3f}"


@pytest.mark.parametrize(("kwargs", "err", "match"), [
    ({"image": np.zeros((3, 3, 3))}, ValueError, "2-dimensional"),
    ({"image": np.zeros((0, 3))}, ValueError, "empty"),
    ({"image": np.array([[np.nan, 0], [0, 0]])}, ValueError, "NaN"),
    ({"sigma": -2.0}, ValueError, "positive"),
    ({"sigma": np.ones((5, 5))}, ValueError, "shape"),
    ({"low_threshold": 0.5, "high_threshold": 0.2}, ValueError, "0.5 > 0.2"),
    ({"low_threshold": 0.1, "high_threshold": 1.5, "use_quantiles": True}, ValueError,
     "between 0 and 1"),
    ({"image": np.zeros((8, 8), np.uint64)}, TypeError, "64-bit"),
    ({"image": np.zeros((8, 8), object)}, TypeError, "dtype"),
    ({"mask": np.ones((2, 2))}, ValueError, "mask"),
    ({"mode": "wrap"}, ValueError, "mode"),
    ({"low_ratio": 0.0}, ValueError, "low_ratio"),
])
def test_bad_input(kwargs, err, match):
    args = {"image": np.zeros((8, 8))} | kwargs
    with pytest.raises(err, match=match):
        canny(**args)


def test_quantile_is_numpys_bit_for_bit(rng):
    from rangescale.edges import _quantile

    for n in (1, 2, 3, 10, 1001, 40000):
        v = rng.random(n).astype(np.float32) ** 3
        for q in (0.0, 0.1, 0.4, 0.5, 0.7, 0.95, 1.0):
            assert _quantile(v, q) == float(np.quantile(v, q)), (n, q)


def test_scale_map_is_accepted_as_sigma(camera_image):
    img = camera_image[::2, ::2]
    r = np.tile(np.linspace(25.0, 4.0, img.shape[0], dtype=np.float32)[:, None],
                (1, img.shape[1]))
    sm = scale_from_range(r, 16.0)
    a, b = detect_edges(img, sm), detect_edges(img, sm.sigma)
    np.testing.assert_array_equal(a.edges, b.edges)
    np.testing.assert_array_equal(a.sigma, sm.sigma)


def test_suppression_with_thresholds_equals_suppression_then_thresholds(camera_image):
    from rangescale.edges import _suppress, nonmax_suppression

    res = detect_edges(camera_image, 2.0)
    keep = nonmax_suppression(res.gx, res.gy, res.magnitude)
    weak, strong = _suppress(res.gx, res.gy, res.magnitude, None, res.low_threshold,
                             res.high_threshold, is_hypot=True)
    np.testing.assert_array_equal(weak, keep & (res.magnitude > res.low_threshold))
    np.testing.assert_array_equal(strong, keep & (res.magnitude > res.high_threshold))
    np.testing.assert_array_equal(res.edges, hysteresis(
        np.where(keep, res.magnitude, 0).astype(np.float32), res.low_threshold,
        res.high_threshold))
