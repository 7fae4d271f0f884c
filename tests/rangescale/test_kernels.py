"""The compiled loops against the numpy / OpenCV code they stand for: bit for bit against
numpy formulas (whose arithmetic is the same on every CPU), and within a stated tolerance
against OpenCV (whose AVX2 and SSE code round differently)."""

import cv2
import numba
import numpy as np
import pytest

from rangescale import ScaleBank, detect_edges, gaussian_gradient, scale_from_range
from rangescale import _kernels as K
from rangescale.edges import _quantile, hysteresis, nonmax_suppression
from rangescale.scale import _filter_levels, _row_runs, level_response


@numba.njit
def _bilinear_points(m, x, y, out):
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            out[i, j] = K._bilinear(m, x[i, j], y[i, j])


def _fma(a, b, c):
    # One rounding of a * b + c, through float64: the product of two float32 is exact
    # there, and the sum's double rounding differs from a single one about once in 2**29.
    return (a.astype(np.float64) * b + c).astype(np.float32)


def _remap(m, x, y):
    # cv2.remap(m, x, y, INTER_LINEAR, borderMode=BORDER_REPLICATE) in numpy, with the
    # FMA order of OpenCV's AVX2 code (the order the library's kernels follow).
    h, w = m.shape
    fx, fy = np.floor(x), np.floor(y)
    x0 = np.clip(fx.astype(np.int64), 0, w - 1)
    x1 = np.clip(fx.astype(np.int64) + 1, 0, w - 1)
    y0 = np.clip(fy.astype(np.int64), 0, h - 1)
    y1 = np.clip(fy.astype(np.int64) + 1, 0, h - 1)
    a, b = x - fx, y - fy
    p00, p01, p10, p11 = m[y0, x0], m[y0, x1], m[y1, x0], m[y1, x1]
    v0 = _fma(a, p01 - p00, p00)
    v1 = _fma(a, p11 - p10, p10)
    return _fma(b, v1 - v0, v0)


@pytest.mark.parametrize("shape", [(3, 3), (7, 31), (40, 97), (64, 130)])
def test_bilinear_step_is_the_remap_formula(rng, shape):
    # Points inside and past the border, exactly on pixels too.
    h, w = shape
    for scale in (1e-3, 1.0, 1e3):
        m = (rng.random(shape) * scale).astype(np.float32)
        x = (rng.random(shape) * (w + 2) - 1.5).astype(np.float32)
        y = (rng.random(shape) * (h + 2) - 1.5).astype(np.float32)
        x[0, : min(w, 4)] = [0, w - 1, 0.5, w - 1.0][: min(w, 4)]  # exactly on pixels
        out = np.empty(shape, np.float32)
        _bilinear_points(m, x, y, out)
        np.testing.assert_array_equal(out, _remap(m, x, y))
        # OpenCV itself: the same to a few float32 ulps whatever its SIMD level.
        ref = cv2.remap(m, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        np.testing.assert_allclose(out, ref, rtol=1e-6, atol=4e-7 * scale)


def _remap_suppression(gx, gy, mag, mask=None):
    # The previous implementation written out: unit gradient, two full remaps.
    h, w = mag.shape
    norm = np.sqrt(gx * gx + gy * gy)
    inv = np.zeros_like(norm)
    np.divide(np.float32(1), norm, out=inv, where=norm > 0)
    ux, uy = gx * inv, gy * inv
    cols = np.arange(w, dtype=np.float32)[None, :]
    rows = np.arange(h, dtype=np.float32)[:, None]
    fwd = _remap(mag, cols + ux, rows + uy)
    bwd = _remap(mag, cols - ux, rows - uy)
    keep = (mag >= fwd) & (mag > bwd) & (mag > 0)
    keep[[0, -1], :] = keep[:, [0, -1]] = False
    return keep if mask is None else keep & mask


@pytest.mark.parametrize("sigma", [1.0, 2.0, "ramp"])
def test_suppression_equals_the_remap_formulation(camera_image, rng, sigma):
    img = camera_image[:300, :410]
    if sigma == "ramp":
        r = np.tile(np.linspace(25.0, 4.0, img.shape[0], dtype=np.float32)[:, None],
                    (1, img.shape[1]))
        sigma = scale_from_range(r, 16.0).sigma
    res = detect_edges(img, sigma)
    mask = rng.random(img.shape) > 0.3
    for m in (None, mask):
        np.testing.assert_array_equal(nonmax_suppression(res.gx, res.gy, res.magnitude, m),
                                      _remap_suppression(res.gx, res.gy, res.magnitude, m))
    # A strength map that is not the gradient's norm (the unit vector is then recomputed).
    sq = res.magnitude ** 2
    np.testing.assert_array_equal(nonmax_suppression(res.gx, res.gy, sq),
                                  _remap_suppression(res.gx, res.gy, sq))


def test_tiny_images_have_no_edges_and_do_not_fail(rng):
    for shape in ((1, 1), (1, 9), (2, 2), (3, 3), (4, 5), (5, 4)):
        img = rng.random(shape)
        res = detect_edges(img, np.full(shape, 1.5))
        assert res.edges.shape == shape
        assert not res.edges[[0, -1], :].any() and not res.edges[:, [0, -1]].any()


def test_quantile_is_numpys_with_masks_negatives_and_ties(rng):
    for n in (1, 2, 9, 64, 65, 1000, 70001):
        for values in (rng.standard_normal(n), rng.integers(0, 4, n),
                       np.exp(rng.normal(0, 8, n)), np.full(n, 0.25)):
            v = values.astype(np.float32)
            mask = rng.random(n) > 0.4
            for q in (0.0, 0.1, 0.2, 0.5, 0.7, 0.999, 1.0):
                assert _quantile(v, q) == float(np.quantile(v, q)), (n, q)
                expect = float(np.quantile(v[mask], q)) if mask.any() else 0.0
                assert _quantile(v, q, mask) == expect, (n, q, "mask")


def test_adaptive_thresholds_are_quantiles_over_the_mask(camera_image, rng):
    mask = rng.random(camera_image.shape) > 0.5
    res = detect_edges(camera_image, 2.0, mask=mask)
    assert res.high_threshold == float(np.quantile(res.magnitude[mask], 0.7))


def test_hysteresis_keeps_weak_chains_touching_strong_pixels():
    v = np.zeros((6, 9), np.float32)
    v[1, 1:4] = [0.9, 0.5, 0.5]  # strong end, weak chain
    v[2, 4] = 0.5  # diagonal neighbour of the chain: linked
    v[4, 1:8] = 0.5  # weak only: dropped
    v[4, 0] = 0.9  # a strong border pixel links the weak row
    out = hysteresis(v, 0.4, 0.8)
    assert out[1, 1:4].all() and out[2, 4]
    assert out[4, :8].all() and not out[4, 8]
    assert out.sum() == 12
    assert out.flags.c_contiguous


def test_filters_on_row_runs_are_the_whole_image_filters(camera_image):
    img = camera_image[:200, :180]
    bank = ScaleBank()
    need = np.zeros((3, 200), bool)
    need[0] = True
    need[1, 20:30] = need[1, 150:152] = True  # two runs, far apart
    need[2, 0:3] = need[2, 40:41] = need[2, 197:] = True  # at both borders
    stack, slot = _filter_levels(img, need, ("dx", "dy"), bank, cv2.BORDER_REPLICATE)
    for n, s in enumerate(bank.sigmas):
        for c, kind in enumerate(("dx", "dy")):
            # sigma 4 comes from its reduced grid, whose nodes do not move with the runs.
            full = level_response(img, s, kind)
            rows = need[n]
            np.testing.assert_array_equal(stack[c, slot[n], rows], full[rows])


def test_row_runs_merge_close_runs():
    need = np.zeros(40, bool)
    need[[2, 3, 4, 8, 30]] = True
    assert _row_runs(need, 2) == [(2, 5), (8, 9), (30, 31)]
    assert _row_runs(need, 3) == [(2, 9), (30, 31)]
    assert _row_runs(np.zeros(5, bool), 2) == []


def test_rows_at_the_bank_ends_need_one_level():
    # Rows clamped to sigma_min or sigma_max weigh on one level only; rows between on
    # all three. Those rows alone are filtered at the other levels.
    sig = np.ones((6, 5), np.float32)
    sig[2] = 1.5
    sig[4:] = 9.0  # clamped to 4
    bank = ScaleBank()
    _, need = bank._log_index(np.clip(sig, 1, 4))
    assert need.T.tolist() == [[True, False, False], [True, False, False],
                               [True, True, True], [True, False, False],
                               [False, False, True], [False, False, True]]


def test_gradient_with_partly_needed_levels_equals_the_plain_formula(camera_image):
    # Far rows below the bank (level 0 only), a band at the top scale (level 2 only) and
    # a ramp between: the row-limited filtering must not change a single value.
    img = camera_image[:240, :200]
    sig = np.tile(np.linspace(0.5, 6.0, 240, dtype=np.float32)[:, None], (1, 200))
    sig[100:110] = 4.0
    for bank in (ScaleBank(), ScaleBank(0.7, 5, np.sqrt(2))):
        g = gaussian_gradient(img, sig, bank=bank)
        s = np.clip(sig, bank.sigma_min, bank.sigma_max)
        w = bank.level_weights(s)
        for kind, got in (("dx", g.x), ("dy", g.y)):
            ref = np.zeros(img.shape, np.float32)
            for n, s_n in enumerate(bank.sigmas):
                ref += (w[n] * np.float32(s_n)) * level_response(img, s_n, kind)
            np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("bank", [ScaleBank(), ScaleBank(2.15, 4), ScaleBank(0.7, 6, np.sqrt(2))])
def test_fused_clamp_and_log_index_equal_the_separate_passes(bank):
    # One pass (clip, logarithm, snap, rows per level) with the bits of the three.
    rng = np.random.default_rng(11)
    sig = np.exp(rng.uniform(np.log(0.2), np.log(40.0), (60, 75))).astype(np.float32)
    sig[:5] = np.float32(bank.sigmas[1])  # exactly at a bank scale: one-hot rows
    sig[5:8] = np.float32(bank.sigmas[-1]) * 3  # clamped to the top
    sig[8, :] = np.float32(bank.sigmas[1]) * np.float32(1.000001)  # snapped
    clamped_ref = np.clip(sig, np.float32(bank.sigma_min), np.float32(bank.sigma_max))
    zf_ref, need_ref = bank._log_index(clamped_ref)
    clamped, zf = np.empty_like(sig), np.empty_like(sig)
    need = np.empty((bank.levels, sig.shape[0]), bool)
    K.clamp_log_index(sig, np.float32(bank.sigma_min), np.float32(bank.sigma_max),
                      np.float32(bank.sigma0), np.float32(np.log(bank.ratio)), bank.levels,
                      clamped, zf, need)
    np.testing.assert_array_equal(clamped, clamped_ref)
    np.testing.assert_array_equal(zf, zf_ref)
    np.testing.assert_array_equal(need, need_ref)
    assert not need[:, :5].all() and need.any(axis=1).all()


@pytest.mark.parametrize("kind", ["smooth", "zeros", "ties", "constant", "two-valued"])
def test_sampled_quantile_bracket_is_exact_or_falls_back(kind):
    # Large maps take the quantile from one pass after a sample; whether the bracket
    # holds the rank or not (all values equal, a few values), the result is numpy's.
    rng = np.random.default_rng(8)
    v = {"smooth": np.abs(rng.standard_normal((300, 260))) ** 3,
         "zeros": np.where(rng.random((300, 260)) < 0.8, 0.0, rng.random((300, 260))),
         "ties": rng.integers(0, 5, (300, 260)).astype(float),
         "constant": np.full((300, 260), 0.25),
         "two-valued": np.where(rng.random((300, 260)) < 0.7, 0.1, 0.9)}[kind]
    v = v.astype(np.float32)
    assert v.size >= 1 << 16  # large enough for the sampled path
    hist, buf = np.empty(65536, np.int32), np.empty(v.size // 8 + 1, np.int64)
    bits = v.reshape(-1).view(np.uint32)
    answered = 0
    for q in (0.0, 0.05, 0.5, 0.7, 0.93, 1.0):
        assert _quantile(v, q) == float(np.quantile(v, q)), q
        rank = min(int(np.floor((v.size - 1) * q)), v.size - 2)
        found, k_lo, k_hi = K.order_stats_bracket(bits, rank, hist, buf)
        if found:
            answered += 1
            srt = np.sort(v.reshape(-1))
            assert (K.key_to_float(k_lo), K.key_to_float(k_hi)) == (srt[rank], srt[rank + 1])
    # The bracket answers smooth data (its ends open); a constant map holds every value
    # in one bin, more than the bracket may gather, and falls back every time.
    if kind == "smooth":
        assert answered == 6
    elif kind == "constant":
        assert answered == 0
