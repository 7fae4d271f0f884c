"""The compiled filters: the arithmetic order they document, bit for bit; scipy's
correlation within float32 rounding; OpenCV's border conventions; no dependence on where
the arrays lie in memory."""

import cv2
import numpy as np
import pytest
from scipy import ndimage as ndi

from rangescale import _filters as F
from rangescale.scale import _kernels, correlate_separable, hypot, laplacian_of_gaussian

MODES = {0: "constant", 1: "nearest", 2: "reflect", 4: "mirror"}


def _fma(a, b, c):
    # One rounding of a * b + c via float64 (exact product; the sum's double rounding
    # differs from a single rounding about once in 2**29).
    return (np.float64(a) * np.asarray(b, np.float64) + c).astype(np.float32)


def _pad(x, r, border, axis):
    n = x.shape[axis]
    idx = np.array([_source(p - r, n, border) for p in range(n + 2 * r)])
    taken = np.take(x, np.maximum(idx, 0), axis=axis)
    shape = [1, 1]
    shape[axis] = -1
    return np.where(idx.reshape(shape) >= 0, taken, np.float32(0))


def _source(p, n, border):
    if 0 <= p < n:
        return p
    if border == 0:
        return -1
    if border == 1 or n == 1:
        return 0 if p < 0 else n - 1
    while p < 0 or p >= n:
        p = (-p - 1 if p < 0 else 2 * n - p - 1) if border == 2 else (
            -p if p < 0 else 2 * n - p - 2)
    return p


def _line_ref(x, k, border, axis):
    # The documented order: centre tap, then the pairs at +-s for s = 1..r, one FMA each.
    r = k.size // 2
    p = _pad(x, r, border, axis)
    n = x.shape[axis]

    def tap(t):
        return np.take(p, np.arange(t, t + n), axis=axis)

    out = k[r] * tap(r)
    sym = F.symmetry(k)
    for s in range(1, r + 1):
        if sym == F.SYMMETRIC:
            out = _fma(k[r + s], tap(r + s) + tap(r - s), out)
        elif sym == F.ANTISYMMETRIC:
            out = _fma(k[r + s], tap(r + s) - tap(r - s), out)
        else:
            out = _fma(k[r - s], tap(r - s), _fma(k[r + s], tap(r + s), out))
    return out


@pytest.mark.parametrize("border", sorted(MODES))
@pytest.mark.parametrize("kind", ["symmetric", "antisymmetric", "general"])
def test_separable_filter_is_its_documented_arithmetic(rng, border, kind):
    x = rng.random((23, 37), dtype=np.float32)
    g, dg = _kernels(2.0)
    kx = {"symmetric": g, "antisymmetric": dg,
          "general": rng.standard_normal(9).astype(np.float32)}[kind]
    ky = g if kind != "general" else rng.standard_normal(5).astype(np.float32)
    got = correlate_separable(x, kx, ky, border)
    ref = _line_ref(_line_ref(x, kx, border, 1), ky, border, 0)
    np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("border", sorted(MODES))
@pytest.mark.parametrize("sigma", [0.3, 1.0, 2.0, 17.2])
def test_separable_filter_agrees_with_scipy(rng, border, sigma):
    # Including kernels longer than the image (17.2 px: 139 taps on 31 rows), where the
    # reflections repeat.
    x = rng.random((31, 160), dtype=np.float32)
    g, dg = _kernels(sigma)
    got = correlate_separable(x, dg, g, border)
    x64 = x.astype(np.float64)
    ref = ndi.correlate1d(ndi.correlate1d(x64, dg.astype(np.float64), axis=1,
                                          mode=MODES[border]),
                          g.astype(np.float64), axis=0, mode=MODES[border])
    np.testing.assert_allclose(got, ref, rtol=0, atol=2e-7)


@pytest.mark.parametrize("border", sorted(MODES))
def test_separable_filter_agrees_with_opencv(rng, border):
    x = rng.random((64, 130), dtype=np.float32)
    g, dg = _kernels(1.5)
    ref = cv2.sepFilter2D(x, cv2.CV_32F, dg, g, borderType=border)
    np.testing.assert_allclose(correlate_separable(x, dg, g, border), ref, rtol=0, atol=1e-7)


def test_results_do_not_depend_on_memory_alignment(rng):
    # OpenCV's cv2.magnitude (IPP) gave two answers for one input by where its output
    # lay; these filters must not.
    x = rng.random((40, 75), dtype=np.float32)
    g, dg = _kernels(2.0)
    want = correlate_separable(x, dg, g)
    want_h = hypot(x, x[::-1].copy())
    for offset in range(1, 8):
        buf = np.empty(x.size + 8, np.float32)
        xs = buf[offset:offset + x.size].reshape(x.shape)
        xs[:] = x
        dst = np.empty(x.size + 8, np.float32)[offset:offset + x.size].reshape(x.shape)
        np.testing.assert_array_equal(correlate_separable(xs, dg, g, dst=dst), want)
        np.testing.assert_array_equal(hypot(xs, x[::-1].copy()), want_h)


def test_hypot_and_laplacian_are_the_numpy_formulas(rng):
    gx = rng.standard_normal((50, 61)).astype(np.float32)
    gy = rng.standard_normal((50, 61)).astype(np.float32)
    np.testing.assert_array_equal(hypot(gx, gy), np.sqrt(gx * gx + gy * gy))
    out = gx.copy()
    hypot(out, gy, out=out)  # in place, as detect_edges does
    np.testing.assert_array_equal(out, np.sqrt(gx * gx + gy * gy))
    x = rng.random((20, 33), dtype=np.float32)
    lap = np.empty_like(x)
    F.laplacian(x, lap)
    p = np.pad(x, 1, mode="edge")
    ref = ((p[:-2, 1:-1] + p[2:, 1:-1]) + (p[1:-1, :-2] + p[1:-1, 2:])) - np.float32(4) * x
    np.testing.assert_array_equal(lap, ref)


def test_laplacian_of_gaussian_of_a_quadratic_is_its_laplacian():
    # Smoothing keeps a quadratic's second derivatives; the 5-point stencil is exact on
    # it: x**2 + 2 y**2 has Laplacian 6 away from the border.
    yy, xx = np.mgrid[0:40, 0:40].astype(np.float32)
    img = (xx - 20) ** 2 / 100 + 2 * (yy - 20) ** 2 / 100
    log = laplacian_of_gaussian(img.astype(np.float32), 1.0)
    np.testing.assert_allclose(log[10:30, 10:30], 0.06, rtol=1e-4)


def test_symmetry_is_exact():
    g, dg = _kernels(2.0)
    assert F.symmetry(g) == F.SYMMETRIC and F.symmetry(dg) == F.ANTISYMMETRIC
    assert F.symmetry(np.array([1, 2, 1.0000001], np.float32)) == F.GENERAL
    assert F.symmetry(np.array([1, 2], np.float32)) == F.GENERAL  # even length


@pytest.mark.parametrize("border", sorted(MODES))
@pytest.mark.parametrize("shape", [(1, 3), (7, 9), (41, 57)])
@pytest.mark.parametrize("sigma", [0.3, 1.0, 2.15])
def test_gradient_pass_is_the_two_separable_filters(rng, border, shape, sigma):
    # One pass for dx and dy together: the bits of the two separable calls.
    x = rng.random(shape, dtype=np.float32)
    g, dg = _kernels(sigma)
    tg, tdg, gx, gy = (np.empty(shape, np.float32) for _ in range(4))
    F.sep_gradient(x, g, dg, border, tg, tdg, gx, gy)
    np.testing.assert_array_equal(gx, correlate_separable(x, dg, g, border))
    np.testing.assert_array_equal(gy, correlate_separable(x, g, dg, border))
