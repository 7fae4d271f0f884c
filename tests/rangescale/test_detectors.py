"""The built-in detectors' threshold rules: adaptive (a quantile of the frame) or absolute."""

import numpy as np
import pytest

from rangescale import ScaleBank, detect_edges, scale_from_range
from rangescale.detectors import constant_scale, lindeberg, variable_scale


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(3)
    img = (0.5 + 0.03 * rng.standard_normal((60, 90))).astype(np.float32)
    img[20:32, 10:80] -= 0.3
    rows = np.linspace(4.0, 30.0, 60)[::-1]
    return img, np.repeat(rows[:, None], 90, 1).astype(np.float32)


def test_absolute_rule_is_the_given_threshold_on_the_normalised_magnitude(scene):
    img, r = scene
    bank = ScaleBank(1.0, 4, 2.0)
    res = variable_scale(img, r, fx=700.0, diameter=0.23, bank=bank, high_threshold=0.05,
                         low_ratio=0.3)
    sigma = scale_from_range(r, 700.0 * 0.25 * 0.23, bank=bank)
    direct = detect_edges(img, sigma, bank=bank, high_threshold=0.05, low_threshold=0.015)
    assert np.array_equal(res.edges, direct.edges) and res.edges.sum() > 20
    assert res.high_threshold == pytest.approx(0.05) and res.low_threshold == pytest.approx(0.015)
    # Unlike a quantile, it does not move when the frame gains texture elsewhere.
    busy = img.copy()
    busy[40:, :] += 0.2 * np.random.default_rng(4).standard_normal((20, 90)).astype(np.float32)
    a = constant_scale(busy, r, fx=700.0, sigma=2.0, high_threshold=0.05)
    q = constant_scale(busy, r, fx=700.0, sigma=2.0)
    assert a.high_threshold == pytest.approx(0.05) and q.high_threshold != pytest.approx(
        constant_scale(img, r, fx=700.0, sigma=2.0).high_threshold)


@pytest.mark.parametrize("detector", [constant_scale, variable_scale, lindeberg])
def test_both_rules_at_once_are_refused(scene, detector):
    img, r = scene
    kw = {"sigma": 2.0} if detector is constant_scale else (
        {"diameter": 0.23} if detector is variable_scale else {})
    with pytest.raises(ValueError, match=r"high_quantile.*high_threshold"):
        detector(img, r, fx=700.0, high_quantile=0.8, high_threshold=0.05, **kw)


@pytest.mark.parametrize("rule", [{}, {"high_threshold": 0.05, "low_ratio": 0.3}])
@pytest.mark.parametrize("dtype", [np.float32, np.uint8])
def test_lindeberg_filters_once_and_equals_its_two_public_steps(scene, rule, dtype):
    # The detector shares the level responses between the scale selection and the edges;
    # the result is that of the public functions called one after the other.
    from rangescale import lindeberg_scale

    img, r = scene
    im = (img * 255).astype(np.uint8) if dtype == np.uint8 else img
    bank = ScaleBank(1.5, 4)  # levels on the full grid and on reduced ones
    res = lindeberg(im, r, fx=700.0, bank=bank, **rule)
    direct = detect_edges(im, lindeberg_scale(im, bank=bank), bank=bank, **rule)
    for field in ("edges", "magnitude", "gx", "gy", "sigma"):
        np.testing.assert_array_equal(getattr(res, field), getattr(direct, field))
    assert res.high_threshold == direct.high_threshold and res.edges.sum() > 20
