"""Property tests (hypothesis, derandomized): valid input never crashes and gives finite
output of the right shape and dtype; invalid scalars raise with the argument's name."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from rangescale import (
    ScaleBank,
    ScaleMap,
    canny,
    detect_edges,
    difference_of_gaussians,
    gaussian_gradient,
    lindeberg_scale,
    marr_hildreth,
    scale_from_range,
    smooth,
)
from rangescale._validate import SIGMA_MAX, SIGMA_MIN, sigma_bound
from rangescale.baselines import baseline_edges

FAST = settings(derandomize=True, max_examples=25, deadline=None, database=None)

shapes = st.tuples(st.integers(3, 14), st.integers(3, 14))


@st.composite
def images(draw):
    shape = draw(shapes)
    dtype = draw(st.sampled_from([np.uint8, np.float32, np.float64]))
    if dtype == np.uint8:
        elements = st.integers(0, 255)
    else:
        elements = st.floats(-2, 2, width=32 if dtype == np.float32 else 64)
    return draw(hnp.arrays(dtype, shape, elements=elements))


@st.composite
def image_and_sigma(draw):
    img = draw(images())
    if draw(st.booleans()):  # constant, anywhere in the bounds for this image
        sigma = draw(st.floats(SIGMA_MIN, sigma_bound(img.shape)))
    else:  # per-pixel map: any finite positive values (clamped to the bank)
        sigma = draw(hnp.arrays(np.float32, img.shape, elements=st.floats(0.0625, 50, width=32)))
    return img, sigma


bad_sigmas = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 0.29, 1e-3, 1e9,
                              "2", None, 1 + 1j, True, [1.0, 2.0]])


@FAST
@given(image_and_sigma())
def test_filters_are_finite_and_keep_shape(case):
    img, sigma = case
    s = smooth(img, sigma)
    g = gaussian_gradient(img, sigma)
    assert s.shape == g.x.shape == g.y.shape == img.shape
    assert s.dtype == g.x.dtype == np.float32
    assert np.isfinite(s).all() and np.isfinite(g.x).all() and np.isfinite(g.y).all()


@FAST
@given(image_and_sigma(), st.booleans())
def test_canny_is_finite_and_boolean(case, quantiles):
    img, sigma = case
    res = detect_edges(img, sigma, 0.5 if quantiles else None, 0.8 if quantiles else None,
                       use_quantiles=quantiles)
    assert res.edges.shape == img.shape and res.edges.dtype == bool
    assert np.isfinite(res.magnitude).all()
    assert np.isfinite([res.low_threshold, res.high_threshold]).all()
    assert 0 <= res.low_threshold <= res.high_threshold
    np.testing.assert_array_equal(canny(img, sigma, 0.5 if quantiles else None,
                                        0.8 if quantiles else None, use_quantiles=quantiles),
                                  res.edges)


@FAST
@given(hnp.arrays(np.float64, shapes, elements=st.floats(allow_nan=True, allow_infinity=True,
                                                         width=64)),
       st.floats(1e-3, 1e6))
def test_scale_from_range_any_range_map(r, K):
    if not (np.isfinite(r) & (r > 0)).any():
        with pytest.raises(ValueError, match="range_m"):
            scale_from_range(r, K)
        return
    sm = scale_from_range(r, K)
    assert isinstance(sm, ScaleMap)
    assert sm.sigma.shape == r.shape and sm.sigma.dtype == np.float32
    assert np.isfinite(sm.sigma).all()
    assert sm.sigma.min() >= 1.0 and sm.sigma.max() <= 4.0
    assert sm.n_below + sm.n_above <= sm.valid.sum()
    img = np.zeros(r.shape)
    np.testing.assert_array_equal(canny(img, sm), canny(img, sm.sigma))


@FAST
@given(st.floats(SIGMA_MIN, 8.0), st.integers(3, 6), st.floats(1.05, 3.0))
def test_valid_banks_and_lindeberg(sigma0, levels, ratio):
    if sigma0 * ratio ** (levels - 1) > SIGMA_MAX:
        return
    bank = ScaleBank(sigma0, levels, ratio)
    assert len(bank.sigmas) == levels and bank.sigma_min == pytest.approx(sigma0)
    img = np.random.default_rng(levels).random((12, 10))
    s = lindeberg_scale(img, bank=bank)
    assert s.shape == img.shape and s.dtype == np.float32 and np.isfinite(s).all()
    assert s.min() >= np.float32(bank.sigma_min) and s.max() <= np.float32(bank.sigma_max)
    w = bank.level_weights(s)
    np.testing.assert_allclose(w.sum(axis=0), 1.0, atol=1e-4)


@FAST
@given(images(), st.floats(SIGMA_MIN, 3.0))
def test_baselines_are_finite(img, sigma):
    e = marr_hildreth(img, sigma)
    assert e.shape == img.shape and e.dtype == bool
    d = difference_of_gaussians(img, sigma)
    assert d.shape == img.shape and np.isfinite(d).all()
    for op in ("sobel", "log"):
        assert baseline_edges(img, op).shape == img.shape


@FAST
@given(bad_sigmas)
def test_bad_constant_sigma_is_refused_by_name(sigma):
    img = np.zeros((8, 8))
    for fn in (smooth, gaussian_gradient, canny, detect_edges, marr_hildreth,
               difference_of_gaussians):
        with pytest.raises((ValueError, TypeError), match="sigma"):
            fn(img, sigma)


@FAST
@given(st.sampled_from([math.nan, math.inf, -5.0, 0.0, "40", None, 1j, [40.0]]))
def test_bad_K_is_refused_by_name(K):
    with pytest.raises((ValueError, TypeError), match="`K`"):
        scale_from_range(np.ones((4, 4)), K)


@FAST
@given(st.sampled_from([("sigma0", 0.01), ("sigma0", math.nan), ("sigma0", "1"),
                        ("sigma0", 2000.0), ("levels", 2), ("levels", 33), ("levels", 3.5),
                        ("levels", "3"), ("ratio", 1.0), ("ratio", 0.5), ("ratio", math.inf),
                        ("ratio", None)]))
def test_bad_bank_is_refused_by_name(case):
    name, value = case
    with pytest.raises((ValueError, TypeError), match=name):
        ScaleBank(**{name: value})


@FAST
@given(st.sampled_from([-0.1, 1.5, math.nan, "0.5", None]))
def test_bad_gamma_is_refused_by_name(gamma):
    with pytest.raises((ValueError, TypeError), match="gamma"):
        lindeberg_scale(np.zeros((8, 8)), gamma=gamma)


@pytest.mark.parametrize(("kwargs", "err", "match"), [
    ({"low_threshold": "0.1"}, TypeError, "low_threshold"),
    ({"high_threshold": math.nan}, ValueError, "high_threshold"),
    ({"use_quantiles": "False"}, TypeError, "use_quantiles"),
    ({"high_quantile": 1.5}, ValueError, "high_quantile"),
    ({"bank": (1, 2, 4)}, TypeError, "bank"),
    ({"sigma": np.full((8, 8), 2.0 + 0j)}, TypeError, "sigma"),
    ({"sigma": np.full((8, 8), np.nan)}, ValueError, "sigma"),
])
def test_bad_arguments_name_themselves(kwargs, err, match):
    args = {"image": np.zeros((8, 8))} | kwargs
    with pytest.raises(err, match=match):
        detect_edges(**args)


def test_bank_scale_at_the_bounds_is_well_defined():
    # The old failure: canny(img, 0.02) gave NaN thresholds and no edges.
    img = np.zeros((12, 12))
    img[:, 6:] = 1
    res = detect_edges(img, SIGMA_MIN)
    assert np.isfinite([res.low_threshold, res.high_threshold]).all()
    assert res.edges.any()
    with pytest.raises(ValueError, match=r"between 0\.3 and 16 "):  # the floor, 12 < 16
        canny(img, 16.5)
    wide = np.zeros((12, 40))
    with pytest.raises(ValueError, match=r"between 0\.3 and 40 "):
        canny(wide, 40.5)
