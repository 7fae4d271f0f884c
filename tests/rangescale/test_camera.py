import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rangescale.camera import (
    PinholeCamera,
    StereoRig,
    disparity_from_range,
    range_from_disparity,
)

FAST = settings(derandomize=True, max_examples=30, deadline=None)
GOOD = {"fx": 700.0, "fy": 690.0, "cx": 374.5, "cy": 249.5, "width": 750, "height": 500}
BAD_NUMBERS = [float("nan"), float("inf"), -float("inf")]


@pytest.mark.parametrize("name", ["fx", "fy", "cx", "cy", "width", "height"])
@pytest.mark.parametrize("value", BAD_NUMBERS)
def test_non_finite_intrinsics_are_refused(name, value):
    with pytest.raises(ValueError, match=f"`{name}`"):
        PinholeCamera(**{**GOOD, name: value})


@pytest.mark.parametrize(("name", "value", "error"), [
    ("fx", 0.0, ValueError), ("fy", -700.0, ValueError), ("fx", "700", TypeError),
    ("cx", None, TypeError), ("width", 0, ValueError), ("height", -5, ValueError),
    ("width", 750.5, TypeError), ("height", "500", TypeError), ("cy", True, TypeError),
])
def test_bad_intrinsics_name_the_argument(name, value, error):
    with pytest.raises(error, match=f"`{name}`"):
        PinholeCamera(**{**GOOD, name: value})


def test_values_are_normalised_and_negative_principal_point_is_allowed():
    cam = PinholeCamera(**{**GOOD, "cx": -3, "width": 750.0, "height": np.int64(500)})
    assert cam.cx == -3.0 and isinstance(cam.cx, float)
    assert cam.shape == (500, 750) and all(type(s) is int for s in cam.shape)


@pytest.mark.parametrize("baseline", [0.0, -0.3, float("nan"), float("inf")])
def test_rig_refuses_bad_baseline(baseline):
    with pytest.raises(ValueError, match="`baseline`"):
        StereoRig(PinholeCamera(**GOOD), baseline)
    with pytest.raises(TypeError, match="`camera`"):
        StereoRig(GOOD, 0.3)
    with pytest.raises(TypeError, match="`baseline`"):
        StereoRig(PinholeCamera(**GOOD), "0.3")


def test_invalid_disparities_give_nan_range():
    rig = StereoRig(PinholeCamera(100.0, 100.0, 2.0, 0.0, 5, 1), 0.5)
    d = np.array([[np.inf, -np.inf, 0.0, -2.0, np.nan]])
    assert np.isnan(range_from_disparity(d, rig)).all()
    r = range_from_disparity(np.array([[10.0, 20, 50, 5, 1]]), rig)
    assert r[0, 2] == pytest.approx(100 * 0.5 / 50)  # the principal point: R = Z
    assert np.isnan(disparity_from_range(np.array([[np.inf, 0, -1, np.nan, 1]]), rig)[0, :4]).all()
    with pytest.raises(ValueError, match="shape"):
        range_from_disparity(np.ones((2, 5)), rig)
    with pytest.raises(TypeError, match="`rig`"):
        range_from_disparity(np.ones((1, 5)), rig.camera)


@FAST
@given(fx=st.floats(50, 2000), fy=st.floats(50, 2000), cx=st.floats(-50, 100),
       cy=st.floats(-50, 100), w=st.integers(1, 40), h=st.integers(1, 30),
       baseline=st.floats(0.01, 2.0), seed=st.integers(0, 1000))
def test_range_disparity_round_trip(fx, fy, cx, cy, w, h, baseline, seed):
    rig = StereoRig(PinholeCamera(fx, fy, cx, cy, w, h), baseline)
    d = np.random.default_rng(seed).uniform(0.5, 200, (h, w))
    r = range_from_disparity(d, rig)
    assert r.shape == (h, w) and r.dtype == np.float64 and (r > 0).all()
    # Range along the ray is never shorter than the planar depth.
    assert (r >= rig.disparity_to_depth(d) * (1 - 1e-12)).all()
    np.testing.assert_allclose(disparity_from_range(r, rig), d, rtol=1e-9)
