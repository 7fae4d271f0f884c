"""stereo_match on photographs warped by a known disparity field, against OpenCV's block
matchers run on the same pairs in the same test."""

import cv2
import numpy as np
import pytest
from stereo_pairs import Layer, photo, photo_pair, warped_pair

from rangescale.stereo import stereo_match, stereo_metrics

N_DISP = 64
# Evaluation seeds; the checks were tuned on seed 1000 (development set).
PAIRS = [("camera", "astronaut", 0), ("coffee", "chelsea", 1), ("astronaut", "rocket", 2)]


def _u8(x):
    return (np.clip(x, 0, 1) * 255).astype(np.uint8)


def _opencv(matcher, left, right):
    d = matcher.compute(_u8(left), _u8(right)).astype(np.float32) / 16
    return np.where(d > 0, d, np.nan)


@pytest.fixture(scope="module", params=PAIRS, ids=lambda p: f"{p[0]}+{p[1]}")
def scored(request):
    left, right, gt, visible = photo_pair(*request.param[:2], seed=request.param[2])
    bm = cv2.StereoBM_create(numDisparities=N_DISP, blockSize=7)
    sgbm = cv2.StereoSGBM_create(0, N_DISP, 5, P1=8 * 25, P2=32 * 25, disp12MaxDiff=1,
                                 uniquenessRatio=10, speckleWindowSize=100, speckleRange=2)
    ours = stereo_match(left, right, N_DISP)
    fine = stereo_match(left, right, N_DISP, coarse_windows=())
    return {"ours": stereo_metrics(ours.values, gt, visible),
            "fine": stereo_metrics(fine.values, gt, visible), "fine_result": fine,
            "bm": stereo_metrics(_opencv(bm, left, right), gt, visible),
            "sgbm": stereo_metrics(_opencv(sgbm, left, right), gt, visible),
            "result": ours, "visible": visible, "gt": gt}


def test_fewer_bad_pixels_than_block_matching(scored):
    ours, bm = scored["ours"], scored["bm"]
    assert ours.bad2 <= bm.bad2, (ours, bm)
    assert ours.mae < bm.mae, (ours, bm)


def test_coverage_at_least_that_of_sgbm(scored):
    # The rule of the real-image pairs: at least SGBM's coverage, with no more bad
    # pixels than StereoBM (above). The full-resolution window alone cannot reach it
    # (its raw winners are right at fewer pixels than SGBM covers); the coarse
    # matchings must, and must not bring in more than a few % of bad pixels.
    ours, sgbm = scored["ours"], scored["sgbm"]
    assert ours.coverage >= sgbm.coverage, (ours, sgbm)
    fine = scored["fine"]
    assert fine.coverage < sgbm.coverage, (fine, sgbm)
    assert ours.bad2 <= fine.bad2 + 0.04, (ours, fine)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_texture_guard_beats_sgbm_near_the_depth_step(seed):
    # The pair where the default guard is at parity with SGBM (it wins on 3 of 10
    # noise draws): waiving the span test where the full-resolution window is textured
    # keeps the ring around the raised patch, with bad-2 still below StereoBM's.
    left, right, gt, visible = photo_pair("astronaut", "rocket", seed=seed)
    sgbm = cv2.StereoSGBM_create(0, N_DISP, 5, P1=8 * 25, P2=32 * 25, disp12MaxDiff=1,
                                 uniquenessRatio=10, speckleWindowSize=100, speckleRange=2)
    bm = cv2.StereoBM_create(numDisparities=N_DISP, blockSize=7)
    span = stereo_metrics(stereo_match(left, right, N_DISP).values, gt, visible)
    texture = stereo_metrics(stereo_match(left, right, N_DISP, coarse_guard="texture")
                             .values, gt, visible)
    ref = stereo_metrics(_opencv(sgbm, left, right), gt, visible)
    assert texture.coverage >= ref.coverage + 0.005, (texture, ref)
    assert texture.coverage >= span.coverage + 0.005, (texture, span)
    assert texture.bad2 <= stereo_metrics(_opencv(bm, left, right), gt, visible).bad2


def test_coarse_matchings_fill_only_rejected_pixels(scored):
    res, fine_only = scored["result"], scored["fine_result"]
    # Full-resolution values are kept as they are (before smoothing: compare validity).
    assert np.array_equal(res.valid & (res.source == 0), fine_only.valid)
    assert set(np.unique(res.source)) <= {-1, 0, 1, 2}
    assert np.array_equal(res.source >= 0, res.valid)
    # Coarse pixels are where the fine window rejected: flagged by some reason.
    coarse = res.source > 0
    flagged = np.any([r for r in res.reasons.values()], axis=0)
    assert coarse.any() and flagged[coarse].all()


def test_texture_test_follows_the_noise(scored):
    # The estimate of the sensor noise (sd 0.01) is high by what of the photograph itself
    # reaches the finest wavelet band, never low; and the texture test then rejects the
    # flat parts, not the whole image.
    res = scored["result"]
    assert 0.01 <= res.noise < 0.02
    assert 0.05 < res.reasons["texture"][scored["visible"]].mean() < 0.6


def test_photo_pair_ground_truth_is_exact_without_noise():
    left, right, gt, visible = photo_pair("camera", "astronaut", noise=0.0)
    h, w = left.shape
    v, u = np.mgrid[0:h, 0:w]
    x = (u - gt).astype(np.float32)
    back = cv2.remap(right, x, v.astype(np.float32), cv2.INTER_CUBIC)
    inner = visible & (x > 2) & (x < w - 3)
    # Away from layer borders (where cubic interpolation mixes two surfaces) the left
    # pixel is the right image at u - d.
    core = cv2.erode(inner.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert np.median(np.abs(back[core] - left[core])) < 0.01
    # Occluded pixels do not match: the right image shows the patch there.
    hidden = ~visible & (x >= 0)
    assert hidden.sum() > 1000
    assert np.median(np.abs(back[hidden] - left[hidden])) > 0.05


def test_occluded_band_has_the_width_of_the_disparity_jump():
    h, w = 120, 200
    layers = [Layer((5.0, 0.0, 0.0), "camera"),
              Layer((25.0, 0.0, 0.0), "astronaut", ("rect", 30, 90, 80, 140))]
    _, _, gt, visible = warped_pair(layers, (h, w), noise=0.0)
    band = ~visible[60, :80]
    # The patch (d = 25) covers, in the right image, the background (d = 5) that the left
    # camera sees over the 20 columns left of the patch.
    assert band[60:].all() and not band[5:60].any() and band[:5].all()
    assert np.all(gt[30:90, 80:140] == 25) and np.all(gt[:30] == 5)
    assert not visible[:, :5].any() and visible[:30, 5:].all()


def test_photo_names_are_checked():
    assert photo("coffee").dtype == np.float32
    with pytest.raises(ValueError, match="choose one of"):
        photo("lena")
