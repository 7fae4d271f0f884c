import numpy as np
import pytest
from stereo_pairs import layered_pair

from rangescale import PinholeCamera, StereoRig, disparity_from_range, range_from_disparity
from rangescale.holes import fill_holes
from rangescale.stereo import stereo_match, stereo_metrics

MAX_D = 64


@pytest.fixture(scope="module")
def pair():
    return layered_pair(seed=3, flat=(150, 200, 200, 260))


@pytest.fixture(scope="module")
def result(pair):
    left, right, _, _ = pair
    return stereo_match(left, right, MAX_D)


def test_recovers_piecewise_and_slanted_disparity(pair, result):
    _, _, gt, visible = pair
    ok = result.valid & visible
    rms = float(np.sqrt(np.mean((result.values[ok] - gt[ok]) ** 2)))
    assert rms <= 0.25, rms
    # Coverage away from the occluded margin, the occlusion band and the flat patch.
    flat = np.zeros(gt.shape, bool)
    flat[150:200, 200:260] = True
    region = visible & ~flat
    region[:, :MAX_D] = False
    coverage = result.valid[region].mean()
    assert coverage >= 0.90, coverage
    assert not (result.valid & ~visible).any()


def test_subpixel_step_removes_most_of_the_integer_error(pair):
    left, right, gt, visible = pair
    raw = stereo_match(left, right, MAX_D, smooth=False)
    ok = raw.valid & visible
    integer = np.rint(raw.values[ok])
    rms_int = np.sqrt(np.mean((integer - gt[ok]) ** 2))
    rms_sub = np.sqrt(np.mean((raw.values[ok] - gt[ok]) ** 2))
    assert rms_int > 0.25  # the slanted plane has fractional disparities
    assert rms_sub < 0.4 * rms_int, (rms_sub, rms_int)


def test_occlusion_band_and_flat_patch_are_invalid(pair, result):
    _, _, _, visible = pair
    band = ~visible
    band[:, :MAX_D] = False  # the part put there on purpose: left of the box
    assert band.sum() > 500
    assert (~result.valid[band]).mean() >= 0.95
    assert not result.valid[156:194, 206:254].any()  # 6 px in: LoG and window reach
    assert result.reasons["texture"][160:190, 210:250].all()


def test_metrics_on_truth_and_on_shifted_truth(pair):
    _, _, gt, visible = pair
    perfect = stereo_metrics(np.where(visible, gt, np.nan), gt, visible)
    assert perfect.bad1 == 0 and perfect.mae == 0 and perfect.coverage == 1
    off = stereo_metrics(gt + 1.5, gt, visible)
    assert off.bad1 == 1 and off.bad2 == 0 and off.mae == pytest.approx(1.5)


def test_round_trip_and_range_is_along_the_ray():
    cam = PinholeCamera(700.0, 700.0, 374.5, 249.5, 750, 500)
    rig = StereoRig(cam, 0.3)
    d = np.random.default_rng(0).uniform(2, 100, cam.shape)
    r = range_from_disparity(d, rig)
    np.testing.assert_allclose(disparity_from_range(r, rig), d, rtol=1e-6)
    z = rig.disparity_to_depth(d)
    assert r[0, 0] > z[0, 0]  # corner ray is longer than the depth
    assert r[250, 375] == pytest.approx(z[250, 375], rel=1e-3)


def test_fill_nearest_equals_brute_force(rng):
    values = rng.uniform(1, 10, (23, 31))
    valid = rng.random(values.shape) < 0.2
    filled = fill_holes(values, valid)
    vr, vc = np.nonzero(valid)
    for r in range(values.shape[0]):
        for c in range(values.shape[1]):
            d2 = (vr - r) ** 2 + (vc - c) ** 2
            nearest = np.flatnonzero(d2 == d2.min())
            # Ties may go to any nearest pixel: the fill must be one of them.
            assert filled[r, c] in values[vr[nearest], vc[nearest]]


@pytest.mark.parametrize("method", ["nearest", "inpaint", "diffusion"])
def test_fill_keeps_valid_and_handles_extremes(method, rng):
    values = rng.uniform(1, 10, (40, 50))
    np.testing.assert_array_equal(fill_holes(values, method=method), values)
    holes = values.copy()
    holes[10:20, 10:30] = np.nan
    out = fill_holes(holes, method=method)
    ok = np.isfinite(holes)
    np.testing.assert_array_equal(out[ok], values[ok])
    assert np.isfinite(out).all() and out.min() >= 1 - 1e-6 and out.max() <= 10 + 1e-6
    with pytest.raises(ValueError, match="no valid pixel"):
        fill_holes(np.full((4, 4), np.nan), method=method)


def test_diffusion_fill_is_smooth_on_a_ramp():
    ramp = np.tile(np.linspace(5, 25, 80), (60, 1))
    holes = ramp.copy()
    holes[20:40, 30:50] = np.nan
    smooth_err = np.abs(fill_holes(holes, method="diffusion") - ramp).max()
    nearest_err = np.abs(fill_holes(holes, method="nearest") - ramp).max()
    assert smooth_err < 0.5 * nearest_err


def test_fill_unknown_method_lists_known():
    with pytest.raises(ValueError, match=r"diffusion.*inpaint.*nearest"):
        fill_holes(np.ones((3, 3)), method="magic")


@pytest.mark.parametrize(("args", "kwargs", "match"), [
    ((np.zeros((10, 20)), np.zeros((10, 21)), 5), {}, "same shape"),
    ((np.zeros((10, 20)), np.zeros((10, 20, 3)), 5), {}, "grey"),
    ((np.zeros((10, 20, 3)), np.zeros((10, 20, 3)), 5), {}, "grey"),
    ((np.zeros((10, 20)), np.zeros((10, 20)), 0), {}, "max_disparity"),
    ((np.zeros((10, 20)), np.zeros((10, 20)), 20), {}, "max_disparity"),
    ((np.zeros((10, 20)), np.zeros((10, 20)), 5), {"window": 4}, "odd"),
    ((np.full((10, 20), np.nan), np.zeros((10, 20)), 5), {}, "NaN"),
])
def test_stereo_bad_input(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        stereo_match(*args, **kwargs)
