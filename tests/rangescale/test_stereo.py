import os
import subprocess
import sys

import cv2
import numpy as np
import pytest
from stereo_pairs import ground_pair, layered_pair

from rangescale import PinholeCamera, StereoRig, disparity_from_range, range_from_disparity
from rangescale import _stereo_kernels as _kernels
from rangescale.holes import fill_holes
from rangescale.stereo import (
    _any2,
    _match,
    _slant_biased,
    _Slopes,
    _slopes_at,
    _texture_offsets,
    _upsample2,
    stereo_match,
    stereo_metrics,
)
from tests.limits import PROCESS_S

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


def _cost_volume(L, R, d_lo, d_hi, win):
    """Window SSD for every disparity, the slow way: (D, H, W), inf where u < d."""
    w = L.shape[1]
    out = []
    for d in range(d_lo, d_hi + 1):
        shifted = np.pad(R, ((0, 0), (d, 0)), mode="edge")[:, :w]  # R(u - d)
        c = cv2.boxFilter((L - shifted) ** 2, cv2.CV_64F, (win, win), normalize=False,
                          borderType=cv2.BORDER_REPLICATE)
        c[:, :d] = np.inf
        out.append(c)
    return np.stack(out)


@pytest.mark.parametrize(("d_lo", "d_hi", "win"), [(0, 12, 5), (3, 20, 7), (1, 9, 9)])
def test_compiled_scan_agrees_with_a_cost_volume(d_lo, d_hi, win):
    # Random LoG-like images: no ties, so both winners are unique.
    rng = np.random.default_rng(d_hi)
    L = rng.normal(size=(37, 53)).astype(np.float32)
    R = rng.normal(size=(37, 53)).astype(np.float32)
    vol = _cost_volume(L, R, d_lo, d_hi, win)
    m = _match(L, R, d_lo, d_hi, win, 1.0)
    found = np.isfinite(vol).any(axis=0)
    np.testing.assert_array_equal(m.found, found)
    # Costs keep 15 mantissa bits or more (index bits cleared): the winner is the
    # volume's, or a near-tie within that precision (about one pixel in a thousand).
    ref = np.min(vol, axis=0)
    np.testing.assert_allclose(m.best[found], ref[found], rtol=2**-14)
    ours = np.take_along_axis(vol, np.clip(m.best_d - d_lo, 0, None)[None], 0)[0]
    assert (ours[found] <= ref[found] * (1 + 2**-14)).all()
    assert (m.best_d[found] == d_lo + np.argmin(vol, axis=0)[found]).mean() > 0.99
    # The right image's winner at x is the left cost at x + d, minimised over d.
    n_d, h, w = vol.shape
    right = np.full((n_d, h, w), np.inf)
    for k in range(n_d):
        d = d_lo + k
        right[k, :, :w - d] = vol[k, :, d:]
    best_r = d_lo + np.argmin(right, axis=0)
    # lr_ok follows it: |disp - d_right(u - rint(disp))| <= 1.5.
    cols = np.arange(w)[None, :]
    target = np.clip(cols - np.rint(m.disp).astype(int), 0, w - 1)
    back = np.take_along_axis(np.where(np.isfinite(right).any(0), best_r, -1), target, 1)
    expect = found & (back >= 0) & (np.abs(m.disp - back) <= 1.5)
    np.testing.assert_array_equal(m.lr_ok, expect)


def test_coarse_matchings_are_off_with_an_empty_tuple(pair):
    left, right, _, _ = pair
    fine = stereo_match(left, right, MAX_D, coarse_windows=())
    both = stereo_match(left, right, MAX_D)
    assert (fine.source <= 0).all() and np.array_equal(fine.source >= 0, fine.valid)
    # Coarse matching only adds pixels; the reasons are those of the fine window.
    assert (both.valid >= fine.valid).all()
    for key in fine.reasons:
        np.testing.assert_array_equal(both.reasons[key], fine.reasons[key])


@pytest.mark.slow
def test_cold_compile_cache_works(tmp_path):
    """Slow (about 6 s on two cores): compiles every kernel into an empty cache."""
    code = ("import numpy as np; from rangescale.stereo import stereo_match; "
            "a = np.random.default_rng(0).random((60, 90)).astype(np.float32); "
            "r = stereo_match(a, np.roll(a, -4, axis=1), 12); "
            "print(float(np.nanmedian(r.values)))")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True, timeout=PROCESS_S)
    assert float(out.stdout) == pytest.approx(4.0, abs=0.1)
    assert any(tmp_path.rglob("*.nbi"))  # the cache was written


def test_shifted_window_ssd_agrees_with_numpy_interpolation():
    # The coarse matchings' occlusion test: one subpixel shift for the whole window,
    # the right image interpolated linearly with its border repeated (np.interp).
    rng = np.random.default_rng(5)
    L, R = rng.normal(size=(2, 30, 45)).astype(np.float32)
    d = rng.uniform(0, 15, L.shape).astype(np.float32)
    where = rng.random(L.shape) < 0.3
    got = _kernels.shifted_ssd(L, R, d, where, 7)
    assert np.isinf(got[~where]).all()
    cols = np.arange(L.shape[1])
    for i, x in zip(*np.nonzero(where), strict=True):
        rows = range(max(i - 3, 0), min(i + 4, L.shape[0]))
        xs = np.arange(max(x - 3, 0), min(x + 4, L.shape[1]))
        shifted = np.stack([np.interp(xs - d[i, x], cols, R[r]) for r in rows])
        want = np.mean((L[rows.start:rows.stop, xs] - shifted) ** 2)
        assert got[i, x] == pytest.approx(want, rel=1e-5)


@pytest.mark.parametrize("seed", [0, 1])
def test_coarse_fill_refuses_a_steep_slant_whose_texture_fades(seed):
    # Far ground: disparity falls 0.1 px per row towards the top, where the texture
    # fades out. A coarse window there takes the disparity of the textured rows below
    # its centre (before the slant test it filled some 1,700-1,900 pixels there, about
    # 1,000 of them more than 1 px off). Beside it, a textureless band in the middle,
    # where the texture above and below balance: filled, to within 1 px.
    left, right, gt = ground_pair(seed, gv=0.1, gap=(135, 145))
    res = stereo_match(left, right, MAX_D)
    coarse = res.source >= 1
    assert (np.abs(res.values[coarse] - gt[coarse]) <= 1).all()
    assert coarse[135:145].sum() > 300
    assert not coarse[:100].any()  # the fading far ground
    assert (res.source == 0).sum() > 30_000  # the textured ground is matched


@pytest.mark.parametrize("gv", [0.0, 0.02])
def test_coarse_fill_keeps_a_gentle_slant_whose_texture_fades(gv):
    # The same fade on a nearly fronto-parallel surface (a wall, the photo pairs'
    # planes): the texture's offset hardly biases the window, and it is filled.
    left, right, gt = ground_pair(0, a=10.0, gv=gv)
    res = stereo_match(left, right, MAX_D)
    coarse = res.source >= 1
    assert coarse.sum() > 1000
    assert (np.abs(res.values[coarse] - gt[coarse]) <= 1).all()


def test_slopes_of_a_plane_and_not_across_a_step():
    h, w = 60, 80
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    plane = (5 + 0.3 * u - 0.15 * v).astype(np.float32)
    valid = np.ones((h, w), bool)
    gu, gv = _Slopes(plane, valid).over(21)
    assert gu.shape == (15, 20)  # one per 4 px tile
    np.testing.assert_allclose(gu, 0.3, atol=1e-5)
    np.testing.assert_allclose(gv, -0.15, atol=1e-5)
    # A 20 px step down the middle: the differences across it do not count.
    stepped = plane + np.where(u >= 40, 20, 0).astype(np.float32)
    gu, gv = _Slopes(stepped, valid).over(21)
    np.testing.assert_allclose(gu, 0.3, atol=1e-5)
    # Invalid (NaN) pixels and too few differences give 0, not NaN.
    sparse = np.zeros((h, w), bool)
    sparse[10, 10:14] = True
    gu, gv = _Slopes(np.where(sparse, plane, np.nan), sparse).over(21)
    assert (gu == 0).all() and (gv == 0).all()
    # The box: ceil(13 / 4) = 4 tiles either side for size 27. A lone patch of slope
    # 0.5 in tile columns 9-10 (48 differences) is seen whole from column 13, not at
    # all from column 15.
    patch = np.zeros((h, w), bool)
    patch[28:36, 36:44] = True
    ramp = np.where(patch, 0.5 * u, np.nan).astype(np.float32)
    gu, _ = _Slopes(ramp, patch).over(27)
    assert gu[8, 13] == pytest.approx(0.5) and gu[8, 15] == 0 and gu[3, 13] == 0


def test_slope_tiles_agree_with_numpy():
    rng = np.random.default_rng(2)
    values = np.cumsum(rng.normal(0, 0.4, (37, 45)), axis=1).astype(np.float32)
    valid = rng.random(values.shape) < 0.8
    n_u, s_u, n_v, s_v = _kernels.slope_blocks(values, valid, 4)
    for axis, (n, s) in ((1, (n_u, s_u)), (0, (n_v, s_v))):
        a = np.moveaxis(values, axis, -1)
        m = np.moveaxis(valid, axis, -1)
        same = np.zeros(a.shape, bool)
        same[..., 1:-1] = (m[..., :-2] & m[..., 1:-1] & m[..., 2:]
                           & (np.abs(a[..., 2:] - a[..., 1:-1]) < 1)
                           & (np.abs(a[..., 1:-1] - a[..., :-2]) < 1))
        diff = np.zeros(a.shape)
        diff[..., 1:-1] = (a[..., 2:].astype(np.float64) - a[..., :-2]) / 2
        same, diff = np.moveaxis(same, -1, axis), np.moveaxis(diff, -1, axis)
        for bi in range(n.shape[0]):
            for bj in range(n.shape[1]):
                tile = (slice(4 * bi, 4 * bi + 4), slice(4 * bj, 4 * bj + 4))
                assert n[bi, bj] == same[tile].sum()
                # The kernel takes the differences in float32.
                assert s[bi, bj] == pytest.approx(np.where(same, diff, 0)[tile].sum(),
                                                  abs=1e-5)


def test_texture_offsets_agree_with_a_direct_sum():
    rng = np.random.default_rng(4)
    image = rng.normal(size=(23, 31)).astype(np.float32)
    image[8:, :] *= 0.05  # texture mostly in the top rows: windows lower down lean up
    mu, mv = _texture_offsets(image, 7)
    padded = np.pad(image, 1, mode="edge")
    gx = (padded[1:-1, 2:] - padded[1:-1, :-2]) / 2
    weight = gx.astype(np.float64) ** 2
    h, w = image.shape
    for i in range(h):
        for x in range(w):
            # The border repeated: a pixel outside stands at its nearest inside one.
            rows = np.clip(np.arange(i - 3, i + 4), 0, h - 1)
            cols = np.clip(np.arange(x - 3, x + 4), 0, w - 1)
            wt = weight[np.ix_(rows, cols)]
            assert mv[i, x] == pytest.approx((wt * rows[:, None]).sum() / wt.sum() - i,
                                             abs=1e-3)
            assert mu[i, x] == pytest.approx((wt * cols[None, :]).sum() / wt.sum() - x,
                                             abs=1e-3)
    assert mv[9, 15] < -2  # rows 6 and 7 carry the texture: its centroid sits above


def test_far_counts_agree_with_a_direct_count():
    rng = np.random.default_rng(7)
    winners = rng.integers(-1, 12, (19, 23)).astype(np.int32)
    where = rng.random(winners.shape) < 0.5
    n, far = _kernels.far_counts(winners, 7, 2.5, 2, where)
    h, w = winners.shape
    for y in range(h):
        for x in range(w):
            if not where[y, x]:
                assert n[y, x] == far[y, x] == 0
                continue
            rows = [r for r in range(y - 2, y + 3, 2) if 0 <= r < h]
            cols = [c for c in range(x - 2, x + 3, 2) if 0 <= c < w]
            seen = winners[np.ix_(rows, cols)]
            seen = seen[seen >= 0]
            assert n[y, x] == seen.size
            assert far[y, x] == np.count_nonzero(np.abs(seen - winners[y, x]) > 2.5)


def test_slant_test_follows_its_formula():
    # Texture only in the left third of a half-resolution image, so windows to its
    # right lean left (mu < 0); a plane whose disparity rises 0.05 px per px along
    # the rows. Refused: |0.05 * 2 mu| > 0.5 (mu in half-resolution px). The border
    # test stays off (0.05 * 7 < 1 px).
    rng = np.random.default_rng(1)
    hh, wh, cw = 40, 60, 7
    lh = np.zeros((hh, wh), np.float32)
    lh[:, :20] = rng.normal(size=(hh, 20))
    u = np.mgrid[0:2 * hh, 0:2 * wh][1].astype(np.float32)
    everywhere = np.ones((2 * hh, 2 * wh), bool)
    mu, _ = _texture_offsets(lh, cw)
    got = _slant_biased(_Slopes(0.05 * u, everywhere), lh, cw, everywhere)
    bias = _upsample2(np.abs(0.05 * 2 * mu), 2 * hh, 2 * wh)
    clear = np.abs(bias - 0.5) > 1e-4  # the float32 slopes differ from 0.05 by 1e-7
    assert (bias > 0.5).any() and not (bias > 0.5).all()
    np.testing.assert_array_equal(got[clear], (bias > 0.5)[clear])
    # Texture in the top third, the plane sloping down the rows: the other axis (the
    # weights stay those of the horizontal gradient, so it is no mere transpose).
    _, mv = _texture_offsets(lh.T.copy(), cw)
    got = _slant_biased(_Slopes((0.05 * u).T.copy(), everywhere.T), lh.T.copy(), cw,
                        everywhere.T)
    bias = _upsample2(np.abs(0.05 * 2 * mv), 2 * wh, 2 * hh)
    clear = np.abs(bias - 0.5) > 1e-4
    assert (bias > 0.5).any() and not (bias > 0.5).all()
    np.testing.assert_array_equal(got[clear], (bias > 0.5)[clear])
    # 0.2 px per px: 1.4 px across the half-width refuses every window that leaves the
    # image (half-resolution rows or columns within 3 of the border), flat texture or not.
    flat = np.full((hh, wh), 1.0, np.float32)
    got = _slant_biased(_Slopes(0.2 * u, everywhere), flat, cw, everywhere)
    inner = np.zeros((hh, wh), bool)
    inner[3:-3, 3:-3] = True
    np.testing.assert_array_equal(got, _upsample2(~inner, 2 * hh, 2 * wh))
    assert not _slant_biased(_Slopes(0.1 * u, everywhere), flat, cw, everywhere).any()


@pytest.mark.parametrize("shape", [(10, 14), (11, 15), (1, 1), (7, 2)])
def test_any2_is_the_block_mapping_of_upsample2(shape):
    h, w = shape
    hh, wh = -(-h // 2), -(-w // 2)
    rng = np.random.default_rng(h * w)
    mask = rng.random(shape) < 0.2
    got = _any2(mask, hh, wh)
    for i in range(hh):
        for j in range(wh):
            assert got[i, j] == mask[2 * i:2 * i + 2, 2 * j:2 * j + 2].any()
    # Every True pixel maps into a True block.
    assert (_upsample2(got, h, w) >= mask).all()


def test_slopes_at_a_pixel_are_the_mean_over_its_box():
    # A kink: flat left of column 60, 0.1 px per px right of it. The mean slope over a
    # box is 0.1 times the share of it right of the kink; the tiles make the box up to
    # 3 px wider on each side, 0.1 * 6 / 57 at most.
    h, w, cw = 50, 140, 7
    u = np.mgrid[0:h, 0:w][1].astype(np.float32)
    d = (0.1 * np.maximum(u - 60, 0)).astype(np.float32)
    iy, ix = np.nonzero(np.ones((h, w), bool))
    gu, gv = _slopes_at(_Slopes(d, np.ones((h, w), bool)), iy, ix, cw)
    half = (8 * cw + 1) // 2
    diffs = np.zeros(w)
    diffs[1:-1] = (d[0, 2:] - d[0, :-2]) / 2
    want = np.array([diffs[max(x - half, 1):min(x + half + 1, w - 1)].mean() for x in ix])
    np.testing.assert_allclose(gu, want, atol=0.1 * 6 / 57)
    assert np.abs(gv).max() < 1e-6
    assert gu.min() == 0 and gu.max() == pytest.approx(0.1)
