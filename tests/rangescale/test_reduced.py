"""Bank levels on reduced grids: within the stated tolerance of the full-grid filter, exact
where they must be (the spline's algebra, the rows of a run, the step calibration)."""

import math

import numpy as np
import pytest
from skimage import color, data

from rangescale import ScaleBank, gaussian_gradient
from rangescale.scale import (
    REDUCED_MIN_RATIO,
    REDUCED_TOLERANCE,
    _bspline5,
    _bspline5_inverse,
    _filter_levels,
    _filter_reduced,
    _reduced,
    filter_at,
    grid_step,
    level_response,
)

BORDERS = (0, 1, 2, 4)


def _images():
    rng = np.random.default_rng(5)
    checker = ((np.indices((120, 170)) // 7).sum(axis=0) % 2).astype(np.float32)
    impulse = np.zeros((101, 121), np.float32)
    impulse[50, 61] = 1
    return {"camera": data.camera()[::2, ::2] / 255.0,
            "astronaut": color.rgb2gray(data.astronaut())[::2, ::2],
            "noise": rng.random((97, 131)), "checker": checker, "impulse": impulse}


def _step(kind: str, sigma: float) -> float:
    return 1.0 if kind == "smooth" else 1.0 / (sigma * math.sqrt(2 * math.pi))


def test_grid_step_keeps_sigma_at_least_the_ratio_wide():
    for s in (0.5, 2.0, 3.99, 4.0, 7.9, 8.0, 17.2, 100.0):
        h = grid_step(s)
        assert h & (h - 1) == 0  # a power of two
        assert h == 1 or s / h >= REDUCED_MIN_RATIO
        assert s / (2 * h) < REDUCED_MIN_RATIO
    assert [grid_step(s) for s in ScaleBank(2.15, 4).sigmas] == [1, 2, 4, 8]


def test_spline_prefilter_inverts_the_sampled_spline():
    p = _bspline5_inverse()
    n = len(p) // 2
    b = {k: _bspline5(k) for k in range(-2, 3)}
    assert [b[k] * 120 for k in range(-2, 3)] == pytest.approx([1, 26, 66, 26, 1], abs=1e-12)
    for m in range(-n + 2, n - 1):
        conv = math.fsum(b[k] * p[m - k + n] for k in range(-2, 3))
        assert conv == pytest.approx(1.0 if m == 0 else 0.0, abs=1e-12)
    # The spline's weights at each phase sum to one (constants are reproduced).
    for h in (2, 4, 8):
        w = _reduced(4.0 * h / 2, h).weights.astype(np.float64)
        np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-6)


@pytest.mark.parametrize("sigma", [4.0, 4.29, 6.0, 8.59, 17.17, 40.0])
def test_reduced_levels_are_the_full_grid_filter_within_tolerance(sigma):
    # The bound, as a fraction of the image's range times the response to a unit step;
    # measured worst 4.6e-4 (astronaut, sigma 8.59) over these images, borders and kinds.
    worst = 0.0
    for name, im in _images().items():
        im = np.ascontiguousarray(im, np.float32)
        span = float(im.max() - im.min())
        for kind in ("smooth", "dx", "dy"):
            for border in BORDERS:
                got = level_response(im, sigma, kind, border)
                want = filter_at(im, sigma, kind, border)
                err = np.abs(got - want).max() / (span * _step(kind, sigma))
                assert err <= REDUCED_TOLERANCE, (name, kind, border, err)
                worst = max(worst, err)
    assert worst > 1e-6  # the reduced grid is in use: not the full filter by accident


def test_derivative_answers_a_step_as_the_full_grid_does():
    # The coarse derivative is calibrated on a step through a pixel centre: sigma * dx
    # at the step is 1 / sqrt(2 pi) at every scale, to the tolerance.
    img = np.zeros((64, 200), np.float32)
    img[:, 101:] = 1.0
    img[:, 100] = 0.5
    for s in (4.0, 5.0, 8.59, 17.17):
        for col in (100, 101):  # on a node of the grid and between nodes
            sh = np.roll(img, col - 100, axis=1)
            r = s * level_response(sh, s, "dx")[32, col]
            assert r * math.sqrt(2 * math.pi) == pytest.approx(1.0, abs=2e-3)


def test_a_run_of_rows_is_those_rows_of_the_whole_image():
    # The grid's nodes are fixed to the image, not to the run: a run's rows are bit for
    # bit the whole image's, wherever the run starts.
    im = np.ascontiguousarray(_images()["camera"], np.float32)
    whole = level_response(im, 8.59, "dx", 1)
    for lo, hi in ((0, 3), (5, 6), (37, 90), (im.shape[0] - 2, im.shape[0])):
        out = np.empty((hi - lo, im.shape[1]), np.float32)
        _filter_reduced(im, 8.59, ("dx",), lo, hi, 1, [out])
        np.testing.assert_array_equal(out, whole[lo:hi])


def test_levels_share_one_smoothing_pass_per_run():
    # Several kinds from one pass over the image are each kind's own result.
    im = np.ascontiguousarray(_images()["noise"], np.float32)
    outs = [np.empty(im.shape, np.float32) for _ in range(3)]
    _filter_reduced(im, 9.0, ("smooth", "dx", "dy"), 0, im.shape[0], 4, outs)
    for kind, got in zip(("smooth", "dx", "dy"), outs, strict=True):
        np.testing.assert_array_equal(got, level_response(im, 9.0, kind, 4))


def test_bank_on_the_full_grid_when_asked(camera_image):
    img = camera_image[:120, :150]
    bank = ScaleBank(1.0, 4)
    need = np.ones((4, img.shape[0]), bool)
    exact, slot = _filter_levels(img, need, ("dx",), bank, 1, reduced=False)
    exact = exact.copy()  # the stack is a workspace array, reused by the next call
    for n, s in enumerate(bank.sigmas):
        np.testing.assert_array_equal(exact[0, slot[n]], filter_at(img, s, "dx"))
    reduced, _ = _filter_levels(img, need, ("dx",), bank, 1)
    assert not np.array_equal(reduced[0, 2], exact[0, 2])  # sigma 4: reduced
    np.testing.assert_array_equal(reduced[0, 1], exact[0, 1])  # sigma 2: full grid


def test_interpolated_gradient_stays_within_tolerance_of_the_full_grid(camera_image):
    # What the detector sees: the interpolated, normalised gradient over a varying map.
    img = camera_image[:200, :240]
    sig = np.tile(np.linspace(1.0, 17.0, 200, dtype=np.float32)[:, None], (1, 240))
    bank = ScaleBank(1.0, 5)
    g = gaussian_gradient(img, sig, bank=bank)
    w = bank.level_weights(sig)
    for kind, got in (("dx", g.x), ("dy", g.y)):
        ref = np.zeros(img.shape, np.float64)
        for n, s in enumerate(bank.sigmas):
            ref += w[n] * s * filter_at(img, s, kind).astype(np.float64)
        # Normalised responses: a unit step gives 1 / sqrt(2 pi); the weights' absolute
        # sum is at most 1.25 (the parabola's overshoot).
        assert np.abs(got - ref).max() <= 1.25 * REDUCED_TOLERANCE / math.sqrt(2 * math.pi)
