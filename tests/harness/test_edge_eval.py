from pathlib import Path

import numpy as np
import pytest

from harness.edge_eval import (
    benchmark,
    edge_counts,
    image_counts,
    match_count,
    match_edges,
    pratt_fom,
    precision_recall,
)

# The official MATLAB numbers on five BSDS500 images, vendored with their MIT licence
# (tests/data/bsds500_bench/README.md says where they come from).
FIXTURE = Path(__file__).parents[1] / "data" / "bsds500_bench"


def _circle(shape=(120, 160), centre=(60, 80), r=40):
    yy, xx = np.mgrid[: shape[0], : shape[1]]
    d = np.hypot(yy - centre[0], xx - centre[1])
    return np.abs(d - r) < 0.5


def test_identical_maps_score_one():
    e = _circle()
    assert precision_recall(e, e, 2.0) == {"precision": 1.0, "recall": 1.0, "f": 1.0}
    assert pratt_fom(e, e) == 1.0


def test_shift_inside_and_outside_tolerance():
    e = np.zeros((60, 80), bool)
    e[5:55, 20] = e[5:55, 50] = True
    assert precision_recall(np.roll(e, 2, axis=1), e, 2.0)["f"] == 1.0
    assert precision_recall(np.roll(e, 3, axis=1), e, 2.0)["f"] == 0.0
    circle = _circle()
    assert precision_recall(np.roll(circle, 1, axis=0), circle, 1.5)["f"] == 1.0
    assert 0 < pratt_fom(np.roll(e, 3, axis=1), e) < 1


def test_matching_is_one_to_one():
    gt = np.zeros((10, 10), bool)
    gt[5, 5] = True
    pred = np.zeros_like(gt)
    pred[5, 4] = pred[5, 6] = True  # two predictions, one true pixel
    mp, mg = match_edges(pred, gt, 2.0)
    assert mp.sum() == 1 and mg.sum() == 1
    c = edge_counts(pred, gt, 2.0)
    assert (c.cntP, c.sumP, c.cntR, c.sumR) == (1, 2, 1, 1)


def test_matching_maximises_matches_then_minimises_distance():
    # Greedy nearest-first would pair p0 with g1 (distance 1) and leave g0 unmatched.
    gt = np.zeros((5, 12), bool)
    pred = np.zeros_like(gt)
    gt[2, 2] = gt[2, 4] = True
    pred[2, 3] = pred[2, 5] = True
    mp, mg = match_edges(pred, gt, 1.5)
    assert mp.sum() == 2 and mg.sum() == 2


def test_empty_maps_are_defined_without_warnings():
    e = _circle()
    z = np.zeros_like(e)
    with np.errstate(all="raise"):
        assert precision_recall(z, e) == {"precision": 0.0, "recall": 0.0, "f": 0.0}
        assert precision_recall(e, z) == {"precision": 0.0, "recall": 0.0, "f": 0.0}
        assert precision_recall(z, z)["f"] == 0.0
        assert pratt_fom(z, z) == 1.0 and pratt_fom(z, e) == 0.0


@pytest.mark.parametrize("max_dist", [0.0, 1.0, 1.5, 2.0, 3.0])
def test_match_count_is_the_size_of_the_optimal_matching(rng, max_dist):
    # The Hopcroft-Karp count against the per-component assignment of match_edges, on
    # sparse random maps (many contested pixels) and on a shifted, thinned circle.
    for density in (0.02, 0.1, 0.3):
        pred = rng.random((40, 60)) < density
        gt = rng.random((40, 60)) < density
        mp, mg = match_edges(pred, gt, max_dist)
        assert mp.sum() == mg.sum() == match_count(pred, gt, max_dist)
        assert match_count(gt, pred, max_dist) == mp.sum()  # symmetric
    circle = _circle()
    shifted = np.roll(circle, (1, 2), axis=(0, 1))
    assert match_count(shifted, circle, max_dist) == match_edges(shifted, circle,
                                                                 max_dist)[0].sum()


def test_one_annotation_counts_equal_the_matching(rng):
    pred = rng.random((50, 50)) < 0.1
    gt = rng.random((50, 50)) < 0.1
    c = edge_counts(pred, gt, 2.0)
    mp, mg = match_edges(pred, gt, 2.0)
    assert (c.cntR, c.sumR, c.cntP, c.sumP) == (mg.sum(), gt.sum(), mp.sum(), pred.sum())
    # Two copies of one annotation: recall counts double, precision's union does not.
    c2 = edge_counts(pred, [gt, gt], 2.0)
    assert (c2.cntR, c2.sumR, c2.cntP, c2.sumP) == (2 * c.cntR, 2 * c.sumR, c.cntP, c.sumP)


@pytest.mark.parametrize(("kwargs", "err", "match"), [
    ({"gt": np.zeros((5, 6), bool)}, ValueError, "shape"),
    ({"max_dist": -1.0}, ValueError, "max_dist"),
    ({"max_dist": np.nan}, ValueError, "max_dist"),
    ({"max_dist": "2"}, TypeError, "max_dist"),
])
def test_bad_input(kwargs, err, match):
    args = {"pred": np.zeros((5, 5), bool), "gt": np.zeros((5, 5), bool), "max_dist": 2.0}
    args |= kwargs
    for fn in (match_edges, match_count):
        with pytest.raises(err, match=match):
            fn(**args)


def test_reproduces_the_official_bsds_numbers():
    # Fails, not skips, without the fixture: it is the only external check of the matcher.
    import cv2
    import scipy.io

    assert FIXTURE.is_dir(), f"BSDS fixture not found at {FIXTURE}"
    counts = []
    for name in ("2018", "3063", "5096", "6046", "8068"):
        m = scipy.io.loadmat(FIXTURE / "groundTruth" / f"{name}.mat")
        gts = [m["groundTruth"][0, k]["Boundaries"][0, 0]
               for k in range(m["groundTruth"].shape[1])]
        pb = cv2.imread(str(FIXTURE / "png" / f"{name}.png"), cv2.IMREAD_GRAYSCALE) / 255.0
        counts.append(image_counts(pb, gts, n_thresholds=5))
    got = benchmark(counts, 5)
    # The MATLAB matcher breaks ties at random (noise of about 1e-4); ours is within 9e-5.
    for key, ref in (("ods", 0.704628), ("ois", 0.708698), ("ap", 0.307627)):
        assert abs(got[key] - ref) <= 1e-4, (key, got[key], ref)
