"""The disparity measures on arrays small enough to score by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.disparity_scores import disparity_scores, interpolate_background

NAN = np.nan


def test_d1_by_hand():
    # errors 0.5, 3.5 (> 3 px but 3.5 % of 100: not an outlier), 4 (> 3 px and 40 % of 10),
    # 3.0 (not > 3), 10 (> 3 px and 50 % of 20), and no estimate.
    truth = np.array([[10.0, 100.0, 10.0, 10.0, 20.0, 30.0]])
    est = np.array([[10.5, 103.5, 14.0, 7.0, 30.0, NAN]])
    fg = np.array([[False, False, True, True, True, True]])
    s = disparity_scores(est, truth, foreground=fg)["all"]
    assert s["d1_all"] == 2 / 5  # 14 vs 10 and 30 vs 20, of the 5 estimated pixels
    assert s["d1_fg"] == 2 / 3 and s["d1_bg"] == 0 / 2
    assert s["density"] == 5 / 6
    assert s["bad0.5"] == 4 / 5 and s["bad1"] == 4 / 5 and s["bad2"] == 4 / 5
    assert s["bad4"] == 1 / 5  # only the 10 px error exceeds 4 (4.0 does not)
    errors = [0.5, 3.5, 4.0, 3.0, 10.0]
    assert s["avgerr"] == pytest.approx(np.mean(errors), abs=1e-12)
    assert s["rms"] == pytest.approx(math.sqrt(np.mean(np.square(errors))), abs=1e-12)
    # a90: the smallest error that 90 % of the 5 (4.5, so 5) do not exceed.
    assert s["a90"] == 10.0


def test_regions_and_unknown_truth():
    truth = np.array([[1.0, 2.0], [np.inf, 4.0]])
    est = np.array([[1.0, 9.0], [5.0, 4.5]])
    noc = np.array([[True, False], [False, True]])
    s = disparity_scores(est, truth, noc=noc)
    assert s["all"]["pixels"] == 3 and s["noc"]["pixels"] == 2  # inf truth is unknown
    assert s["all"]["bad2"] == 1 / 3 and s["noc"]["bad2"] == 0
    assert s["noc"]["bad0.5"] == 0  # 0.5 is not above 0.5
    assert math.isnan(s["all"]["d1_fg"])  # no foreground given


def test_no_estimate_is_nan_not_zero():
    s = disparity_scores(np.full((2, 2), NAN), np.ones((2, 2)))["all"]
    assert s["density"] == 0 and math.isnan(s["bad2"]) and math.isnan(s["avgerr"])


def test_interpolation_fills_as_kitti_does():
    d = np.array([[NAN, 5.0, NAN, NAN, 2.0, NAN],
                  [NAN, NAN, NAN, NAN, NAN, NAN],
                  [1.0, NAN, 3.0, NAN, NAN, NAN],
                  [NAN, NAN, NAN, NAN, NAN, NAN]])
    f = interpolate_background(d)
    assert f[0].tolist() == [5, 5, 2, 2, 2, 2]  # the gap takes the smaller neighbour
    assert f[2].tolist() == [1, 1, 3, 3, 3, 3]
    assert f[1].tolist() == f[0].tolist()  # an empty row between: the row above
    assert f[3].tolist() == f[2].tolist()  # below the last row with values: the last's
    top = interpolate_background(d[1:])
    assert top[0].tolist() == [1, 1, 3, 3, 3, 3]  # above the first: the first's
    s = disparity_scores(d, np.full(d.shape, 2.0), interpolate=True)["all"]
    assert s["density"] == 4 / 24  # of the map as given
    assert s["pixels"] == 24 and s["bad2"] == sum((f > 4).ravel()) / 24


def test_bad_shapes_and_masks_are_refused():
    with pytest.raises(ValueError, match="one shape"):
        disparity_scores(np.ones((2, 3)), np.ones((3, 2)))
    with pytest.raises(ValueError, match="`noc`"):
        disparity_scores(np.ones((2, 2)), np.ones((2, 2)), noc=np.ones((2, 2)))
