import numpy as np
import pytest
from scipy import ndimage as ndi

from rangescale import ScaleBank, gaussian_gradient, scale_from_range, smooth
from rangescale import _kernels as _compiled
from rangescale.scale import REDUCED_TOLERANCE, filter_at, grid_step, level_response


def test_bank_scales_and_validation():
    assert ScaleBank().sigmas == (1.0, 2.0, 4.0)
    assert ScaleBank(0.8, 4, np.sqrt(2)).sigmas[-1] == pytest.approx(0.8 * 2**1.5)
    with pytest.raises(ValueError, match="levels"):
        ScaleBank(levels=2)
    with pytest.raises(ValueError, match="ratio"):
        ScaleBank(ratio=1.0)
    with pytest.raises(ValueError, match="sigma0"):
        ScaleBank(sigma0=-1)


@pytest.mark.parametrize("bank", [ScaleBank(), ScaleBank(0.5, 5, np.sqrt(2)), ScaleBank(1, 4, 3)])
def test_weights_reproduce_any_quadratic_in_log_sigma(bank):
    # The parabola through three levels is exact for F quadratic in z = log_ratio(sigma).
    sig = np.geomspace(bank.sigma_min, bank.sigma_max, 57).reshape(3, 19).astype(np.float32)
    w = bank.level_weights(sig)
    z = np.log(np.array(bank.sigmas)) / np.log(bank.ratio)
    f = 2.0 - 0.7 * z + 0.3 * z**2
    zs = np.log(sig) / np.log(bank.ratio)
    expect = 2.0 - 0.7 * zs + 0.3 * zs**2
    got = np.tensordot(f, w, axes=1)
    np.testing.assert_allclose(got, expect, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(w.sum(axis=0), 1.0, atol=1e-5)


def test_clamping_is_counted():
    bank = ScaleBank()
    sig, below, above = bank.clamp(np.array([[0.5, 1.0, 3.0, 9.0, 10.0]]))
    assert (below, above) == (1, 2)
    np.testing.assert_array_equal(sig, [[1, 1, 3, 4, 4]])


def test_scale_from_range_formula_invalid_and_counts():
    r = np.array([[2.0, 4.0, 8.0, np.nan], [0.0, -1.0, 1.0, 16.0]])
    out = scale_from_range(r, 8.0)
    np.testing.assert_allclose(out.sigma[0, :3], [4.0, 2.0, 1.0])
    assert out.valid.tolist() == [[True, True, True, False], [False, False, True, True]]
    assert out.sigma[0, 3] == 4.0  # invalid pixels smooth most
    assert (out.n_below, out.n_above) == (1, 1)  # 8/16 = 0.5 below, 8/1 = 8 above
    with pytest.raises(ValueError, match="no valid pixel"):
        scale_from_range(np.full((3, 3), np.nan), 8.0)
    with pytest.raises(ValueError, match="`K`"):
        scale_from_range(r, 0.0)


def test_constant_sigma_matches_scipy(camera_image):
    img = camera_image[:200, :200]
    for s in (1.0, 2.5):
        np.testing.assert_allclose(smooth(img, s), ndi.gaussian_filter(img.astype(np.float64), s,
                                                                      mode="nearest"),
                                   atol=2e-5)
    # scipy's derivative kernels have unit ramp slope; ours unit step response (see
    # gaussian_kernels), which differ by 1.3% at sigma 2.5 and 0.5% at 4.
    for s, tol in ((2.5, 0.015), (4.0, 0.006)):
        g = gaussian_gradient(img, s, normalized=False)
        ref = ndi.gaussian_filter(img.astype(np.float64), s, order=(0, 1), mode="nearest")
        assert np.linalg.norm(g.x - ref) / np.linalg.norm(ref) < tol


def _rel(a, b, center=True):
    ref = b - b.mean() if center else b
    return float(np.linalg.norm(a - b) / np.linalg.norm(ref))


def test_interpolation_accuracy_table(camera_image):
    img = camera_image
    rows, worst = [], {}
    for ratio, levels in ((2.0, 3), (np.sqrt(2), 5)):
        bank = ScaleBank(1.0, levels, ratio)
        worst[ratio] = (0.0, 0.0)
        for s in (1.2, 1.41, 1.7, 2.5, 2.83, 3.4):
            full = np.full(img.shape, s, np.float32)
            e_s = _rel(smooth(img, full, bank=bank), smooth(img, s))
            gi, ge = gaussian_gradient(img, full, bank=bank), gaussian_gradient(img, s)
            e_d = float(np.sqrt(np.sum((gi.x - ge.x) ** 2 + (gi.y - ge.y) ** 2)
                                / np.sum(ge.x**2 + ge.y**2)))
            rows.append(f"ratio={ratio:.3f} sigma={s:.2f} smooth={e_s:.4f} deriv={e_d:.4f}")
            worst[ratio] = (max(worst[ratio][0], e_s), max(worst[ratio][1], e_d))
    table = "\n".join(rows)
    assert worst[2.0][0] <= 0.015, table
    assert worst[2.0][1] <= 0.10, table
    assert worst[np.sqrt(2)][1] <= 0.5 * worst[2.0][1], table


def test_bank_scales_are_exact(camera_image):
    # At a bank scale the map's response is that level's alone: the constant-scale filter
    # exactly on the full grid (1, 2), within the reduced grid's tolerance above (4).
    img = camera_image[:128, :160]
    for s in ScaleBank().sigmas:
        full = np.full(img.shape, s, np.float32)
        a, b = gaussian_gradient(img, full), gaussian_gradient(img, s)
        pairs = ((smooth(img, full), smooth(img, s), 1.0), (a.x, b.x, 1 / np.sqrt(2 * np.pi)),
                 (a.y, b.y, 1 / np.sqrt(2 * np.pi)))
        for got, want, step in pairs:
            if grid_step(s) == 1:
                np.testing.assert_array_equal(got, want)
            else:
                assert not np.array_equal(got, want)
                assert np.abs(got - want).max() <= REDUCED_TOLERANCE * step


def test_normalised_step_response_is_scale_free():
    # An ideal step through the centre of column 64, area-sampled (0.5 on the edge).
    img = np.zeros((64, 129), np.float32)
    img[:, 65:] = 1.0
    img[:, 64] = 0.5
    peaks = [gaussian_gradient(img, s).x[32].max() for s in (1.0, 2.0, 4.0)]
    np.testing.assert_allclose(peaks, 1 / np.sqrt(2 * np.pi), rtol=0.03)
    varying = np.tile(np.linspace(1.0, 4.0, 64, dtype=np.float32)[:, None], (1, 129))
    g = gaussian_gradient(img, varying)
    np.testing.assert_allclose(g.x.max(axis=1), 1 / np.sqrt(2 * np.pi), rtol=0.03)


def test_filter_kernels_are_normalised():
    ramp = np.tile(np.arange(64, dtype=np.float32), (8, 1))
    np.testing.assert_allclose(filter_at(ramp, 2.0, "smooth")[:, 16:-16], ramp[:, 16:-16],
                               rtol=1e-5)
    # Derivative kernels answer a step with the continuous 1 / (sigma sqrt(2 pi)) ...
    step = np.zeros((8, 65), np.float32)
    step[:, 33:], step[:, 32] = 1.0, 0.5
    for s in (0.7, 1.0, 3.0):
        assert filter_at(step, s, "dx")[4, 32] == pytest.approx(1 / (s * np.sqrt(2 * np.pi)),
                                                                rel=1e-5)
    # ... and a ramp with a slope that tends to 1 as the sampling improves.
    slopes = [float(filter_at(ramp, s, "dx")[4, 32]) for s in (1.0, 2.0, 4.0)]
    assert slopes == sorted(slopes, reverse=True)
    assert 1.0 < slopes[-1] < 1.01


@pytest.mark.parametrize(("image", "sigma", "err", "match"), [
    (np.zeros((4, 4, 3)), 1.0, ValueError, "2-dimensional"),
    (np.zeros((0, 4)), 1.0, ValueError, "empty"),
    (np.full((4, 4), np.nan), 1.0, ValueError, "NaN"),
    (np.zeros((4, 4)), -1.0, ValueError, "positive"),
    (np.zeros((4, 4)), np.ones((3, 4)), ValueError, "shape"),
    (np.zeros((4, 4), np.int64), 1.0, TypeError, "64-bit"),
    (np.zeros((4, 4), complex), 1.0, TypeError, "complex"),
    (np.zeros((4, 4)), "big", TypeError, "sigma"),
])
def test_bad_input(image, sigma, err, match):
    with pytest.raises(err, match=match):
        smooth(image, sigma)
    with pytest.raises(err, match=match):
        gaussian_gradient(image, sigma)


def _reference_responses(img, sigma, bank, kind):
    # The interpolation written out plainly (full arrays, no blocks): sum over levels of
    # lagrange weight * sigma_n * response, in float32 as the paper's formula reads.
    s = np.clip(sigma.astype(np.float32), bank.sigma_min, bank.sigma_max)
    # The logarithm is the library's own (test_log_is_numpys_within_an_ulp checks it).
    zf = np.empty_like(s)
    _compiled.log_ratio_of(s, np.float32(bank.sigma0), np.float32(np.log(bank.ratio)), zf)
    snapped = np.rint(zf)
    zf = np.where(np.abs(zf - snapped) < 1e-5, snapped, zf)
    k = np.clip(snapped, 1, bank.levels - 2)
    z = zf - k
    lag = {-1: 0.5 * z * (z - 1), 0: 1 - z * z, 1: 0.5 * z * (z + 1)}
    out = np.zeros(img.shape, np.float32)
    for n, s_n in enumerate(bank.sigmas):
        w = np.zeros(img.shape, np.float32)
        for off, lw in lag.items():
            w += np.where(k + off == n, lw, np.float32(0))
        out += (w * np.float32(s_n)) * level_response(img, s_n, kind)
    return out


def test_log_is_numpys_within_an_ulp():
    # The compiled logarithm that picks the bank's levels, against numpy's in float64.
    rng = np.random.default_rng(3)
    x = np.exp(rng.uniform(np.log(0.3), np.log(1024.0), (200, 500))).astype(np.float32)
    x[0, :6] = [1.0, 2.0, 0.5, 1024.0, np.sqrt(2), np.nextafter(np.sqrt(2), 2)]
    out = np.empty_like(x)
    _compiled.log_ratio_of(x, np.float32(1.0), np.float32(1.0), out)
    ref = np.log(x.astype(np.float64))
    ulp = np.abs(out - ref) / np.spacing(np.abs(ref).astype(np.float32))
    assert ulp.max() <= 1.0
    assert out[0, 0] == 0 and out[0, 1] == np.float32(np.log(2.0))
    # The ratio's logarithm divides it, so that ratio 2 gives log2 exactly at powers of 2.
    _compiled.log_ratio_of(x[:1, :4], np.float32(1.0), np.float32(np.log(2.0)), out[:1, :4])
    assert out[0, :4].tolist() == [0.0, 1.0, -1.0, 10.0]


@pytest.mark.parametrize("bank", [ScaleBank(), ScaleBank(0.5, 6, np.sqrt(2))])
def test_blocked_interpolation_equals_the_plain_formula(camera_image, bank):
    # Row blocks, reused buffers and the level skipping must not change a single value.
    img = camera_image[:300, :260]
    rng = np.random.default_rng(7)
    sigma = np.exp(rng.uniform(np.log(0.4), np.log(9.0), img.shape)).astype(np.float32)
    sigma[:40] = 2.0  # exactly at a bank scale for part of the image
    g = gaussian_gradient(img, sigma, bank=bank)
    np.testing.assert_array_equal(g.x, _reference_responses(img, sigma, bank, "dx"))
    np.testing.assert_array_equal(g.y, _reference_responses(img, sigma, bank, "dy"))


def test_results_are_frozen_dataclasses():
    import dataclasses

    sm = scale_from_range(np.full((4, 5), 8.0), 16.0)
    g = gaussian_gradient(np.zeros((4, 5)), sm)
    for obj, names in ((sm, ["sigma", "valid", "n_below", "n_above"]),
                       (g, ["x", "y", "sigma"])):
        assert dataclasses.is_dataclass(obj) and not isinstance(obj, tuple)
        assert [f.name for f in dataclasses.fields(obj)] == names
        with pytest.raises(dataclasses.FrozenInstanceError):
            obj.sigma = 1.0
    np.testing.assert_array_equal(g.sigma, sm.sigma)  # a ScaleMap is taken as its sigma


@pytest.mark.parametrize(("range_m", "K", "err", "match"), [
    (np.ones((4, 4), complex), 8.0, TypeError, "range_m"),
    (np.ones((4, 4, 2)), 8.0, ValueError, "range_m"),
    (np.ones((4, 4)), "40", TypeError, "`K`"),
    (np.ones((4, 4)), np.inf, ValueError, "`K`"),
])
def test_scale_from_range_bad_input(range_m, K, err, match):
    with pytest.raises(err, match=match):
        scale_from_range(range_m, K)
