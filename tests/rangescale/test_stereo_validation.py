"""Argument checks and property tests of stereo_match, stereo_metrics and the camera
helpers (hypothesis, derandomized, small)."""

import dataclasses

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rangescale.camera import PinholeCamera, StereoRig, range_from_disparity
from rangescale.stereo import Disparity, StereoMetrics, stereo_match, stereo_metrics

FAST = settings(derandomize=True, max_examples=25, deadline=None)
IMG = np.random.default_rng(7).random((24, 40)).astype(np.float32)


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"texture_threshold": float("nan")}, ValueError, "texture_threshold"),
    ({"texture_threshold": -0.5}, ValueError, "texture_threshold"),
    ({"texture_threshold": "high"}, TypeError, "texture_threshold"),
    ({"discontinuity": float("nan")}, ValueError, "discontinuity"),
    ({"discontinuity": 0.0}, ValueError, "discontinuity"),
    ({"discontinuity": -1}, ValueError, "discontinuity"),
    ({"window": 4}, ValueError, "window"),
    ({"window": 1}, ValueError, "window"),
    ({"window": 25}, ValueError, "window"),  # larger than the 24-row image
    ({"window": 10**9 + 1}, ValueError, "window"),
    ({"window": 7.5}, TypeError, "window"),
    ({"window": "7"}, TypeError, "window"),
    ({"max_disparity": "16"}, TypeError, "max_disparity"),
    ({"max_disparity": float("inf")}, ValueError, "max_disparity"),
    ({"max_disparity": float("nan")}, ValueError, "max_disparity"),
    ({"max_disparity": 0}, ValueError, "max_disparity"),
    ({"max_disparity": -3}, ValueError, "max_disparity"),
    ({"max_disparity": 40}, ValueError, "max_disparity"),  # as wide as the image
    ({"max_disparity": 16.5}, TypeError, "max_disparity"),
    ({"min_disparity": 16}, ValueError, "min_disparity"),
    ({"min_disparity": -1}, ValueError, "min_disparity"),
    ({"log_sigma": 0}, ValueError, "log_sigma"),
    ({"lr_tolerance": float("inf")}, ValueError, "lr_tolerance"),
    ({"coarse_windows": (4,)}, ValueError, "coarse_windows"),
    ({"coarse_windows": (15, 1)}, ValueError, "coarse_windows"),
    ({"coarse_windows": (15.5,)}, TypeError, "coarse_windows"),
    ({"coarse_windows": 15}, TypeError, "coarse_windows"),
    ({"coarse_windows": "15"}, TypeError, "coarse_windows"),
    ({"coarse_windows": None}, TypeError, "coarse_windows"),
    ({"coarse_guard": "spam"}, ValueError, "coarse_guard"),
    ({"coarse_guard": "Span"}, ValueError, "coarse_guard"),
    ({"coarse_guard": None}, TypeError, "coarse_guard"),
    ({"coarse_guard": 1}, TypeError, "coarse_guard"),
])
def test_bad_scalars_name_the_argument(kwargs, error, match):
    args = {"max_disparity": 16, **kwargs}
    with pytest.raises(error, match=match) as info:
        stereo_match(IMG, IMG, **args)
    assert "\n" not in str(info.value)


def test_huge_window_is_a_one_line_error_not_a_crash():
    with pytest.raises(ValueError, match=r"`window` must be at most 24, got 1000000001"):
        stereo_match(IMG, IMG, 16, window=10**9 + 1)


@pytest.mark.parametrize(("left", "right", "match"), [
    (IMG, IMG[:, :-1], "same shape"),
    (IMG, IMG[:-1], "same shape"),
    (IMG, np.stack([IMG] * 3, -1), "grey"),
    (IMG.astype(complex), IMG, "complex"),
])
def test_bad_images(left, right, match):
    with pytest.raises((ValueError, TypeError), match=match):
        stereo_match(left, right, 16)


@FAST
@given(h=st.integers(8, 30), w=st.integers(12, 48), data=st.data())
def test_any_valid_call_gives_the_documented_result(h, w, data):
    seed = data.draw(st.integers(0, 2**16))
    window = data.draw(st.sampled_from([k for k in (3, 5, 7, 9) if k <= min(h, w)]))
    d_hi = data.draw(st.integers(1, w - 1))
    d_lo = data.draw(st.integers(0, d_hi - 1))
    shift = data.draw(st.integers(0, d_hi))
    rng = np.random.default_rng(seed)
    base = rng.random((h, w + shift)).astype(np.float32)
    left, right = base[:, :w], base[:, shift:]  # right(u - shift) = left(u)
    res = stereo_match(left, right, d_hi, window=window, min_disparity=d_lo,
                       smooth=data.draw(st.booleans()))
    assert isinstance(res, Disparity)
    assert res.values.shape == res.valid.shape == res.cost.shape == (h, w)
    assert res.values.dtype == res.cost.dtype == np.float32 and res.valid.dtype == bool
    assert np.isfinite(res.values[res.valid]).all() and np.isnan(res.values[~res.valid]).all()
    v = res.values[res.valid]
    assert ((v >= d_lo - 0.5) & (v <= d_hi + 0.5)).all()
    assert set(res.reasons) == {"margin", "texture", "lr_check", "boundary", "discontinuity"}
    assert 0 <= res.coverage <= 1 and res.noise >= 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.values = None


@FAST
@given(shift=st.integers(2, 12), seed=st.integers(0, 1000))
def test_a_shifted_random_texture_is_matched_exactly(shift, seed):
    # Smoothed like a photograph's texture: pixel-level white noise is, to the noise
    # estimate, indistinguishable from sensor noise.
    base = cv2.GaussianBlur(np.random.default_rng(seed).random((40, 90)).astype(np.float32),
                            (0, 0), 1.0)
    left, right = base[:, :70], base[:, shift:shift + 70]
    res = stereo_match(left, right, 16)
    # A pure shift, right(u - shift) = left(u): every accepted pixel has it.
    assert res.coverage > 0.6
    # The parabola through an asymmetric cost curve leaves some subpixel bias. Within a
    # window of the left edge the right image's border enters the costs, and a pixel
    # may settle 1 px off, inside the left-right tolerance; windows that reach past the
    # other borders see repeated rows and columns. Only the rest is exact.
    inner = np.zeros_like(res.valid)
    inner[3:-3, shift + 4:-3] = res.valid[3:-3, shift + 4:-3]
    np.testing.assert_array_equal(np.rint(res.values[inner]), shift)
    assert np.median(np.abs(res.values[res.valid] - shift)) < 0.1
    assert (np.abs(res.values[res.valid] - shift) <= 1.5).all()


def test_constant_images_give_no_disparity_and_no_warnings():
    with np.errstate(all="raise"):
        res = stereo_match(np.full((20, 30), 0.5), np.full((20, 30), 0.5), 8)
    assert not res.valid.any()


def test_metrics_are_a_frozen_dataclass_with_as_dict():
    gt = np.tile(np.arange(10.0), (5, 1))
    m = stereo_metrics(gt + 0.5, gt, np.ones(gt.shape, bool))
    assert isinstance(m, StereoMetrics)
    assert m.as_dict() == {"bad1": 0.0, "bad2": 0.0, "mae": 0.5, "rmse": 0.5, "coverage": 1.0}
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.bad2 = 1.0
    rig = StereoRig(PinholeCamera(100.0, 100.0, 4.5, 2.0, 10, 5), 0.5)
    r_gt = range_from_disparity(np.where(gt > 0, gt, np.nan), rig)
    m = stereo_metrics(gt, gt, gt > 0, rig=rig, filled_range=r_gt * 1.1)
    assert m.range_rel_error == pytest.approx(0.1)
    assert set(m.as_dict()) == {"bad1", "bad2", "mae", "rmse", "coverage", "range_rel_error"}


def test_metrics_with_nothing_valid_are_nan_not_warnings():
    gt = np.ones((4, 4))
    with np.errstate(all="raise"):
        m = stereo_metrics(np.full((4, 4), np.nan), gt, np.ones((4, 4), bool))
    assert m.coverage == 0 and np.isnan(m.mae) and np.isnan(m.bad1) and np.isnan(m.bad2)
    with pytest.raises(ValueError, match="valid"):
        stereo_metrics(gt, gt, gt > 0, valid=np.ones((3, 4), bool))
