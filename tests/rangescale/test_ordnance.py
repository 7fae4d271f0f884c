"""Recognition on clean rendered frames (ground-truth range: this tests the cues)."""

import numpy as np
import pytest

from harness.scoring import score_frame
from rangescale import detect_edges, fill_holes, scale_from_range
from rangescale.ordnance import Candidates, Cues, find_ordnance, merge_duplicates
from rangescale.segments import extract_segments, merge_collinear
from scenes import NoiseSpec, ObjectSpec, SceneSpec
from scenes.meshes import ORDNANCE_PRESETS
from scenes.render import render

BOMB = ORDNANCE_PRESETS["small_bomb"]
CUES = Cues(length=BOMB.length, diameter=BOMB.diameter)


def _recognise(frame):
    r = fill_holes(frame.range, np.isfinite(frame.range))
    sigma = scale_from_range(r, frame.rig["fx"] * 0.2 * BOMB.diameter).sigma
    res = detect_edges(frame.left, sigma)
    return find_ordnance(res.edges, res.orientation, r, frame.rig["fx"],
                         magnitude=res.magnitude, cues=CUES)


@pytest.mark.parametrize(("range_m", "yaw"), [(6.0, 80.0), (18.0, 100.0)])
def test_finds_a_clean_item_near_and_far(range_m, yaw):
    obj = ObjectSpec("ordnance", BOMB.length, BOMB.diameter, range_m, 5.0, yaw, "small_bomb")
    frame = render(SceneSpec("ordnance", 21, noise=NoiseSpec(0.002, 0.0, 0.5), objects=(obj,)))
    cand = _recognise(frame)
    s = score_frame(cand, frame.instance, frame.records, frame.rig["fx"])
    assert s.true_positives == 1, (range_m, len(cand))
    assert s.false_positives <= 1


def test_rejects_a_boulder():
    rock = ObjectSpec("rock", 1.0, 0.6, 7.0, 0.0, 90.0)
    frame = render(SceneSpec("ordnance", 22, noise=NoiseSpec(0.002, 0.0, 0.5), objects=(rock,)))
    cand = _recognise(frame)
    mask = frame.instance == 2
    on_rock = mask[np.clip(np.rint(cand.centre[:, 1]).astype(int), 0, 499),
                   np.clip(np.rint(cand.centre[:, 0]).astype(int), 0, 749)]
    assert not on_rock.any()


def test_synthetic_bar_is_one_candidate_and_duplicates_merge():
    img = np.full((200, 300), 0.6)
    # A dark bar 8 x 60 px: at fx = 700 a 0.23 m x 1.9 m body seen broadside at 20 m.
    img[96:104, 60:120] = 0.2
    res = detect_edges(img, 1.0)
    r = np.full(img.shape, 700 * 0.23 / 8.0)
    cand = find_ordnance(res.edges, res.orientation, r, 700.0, cues=CUES)
    assert len(cand) == 1
    assert np.allclose(cand.centre[0], [90, 99.5], atol=2)
    assert abs(np.degrees(cand.axis_angle[0]) % 180) < 3 or abs(
        np.degrees(cand.axis_angle[0]) % 180 - 180) < 3
    twice = merge_duplicates(Candidates.concatenate([cand, cand]), CUES)
    assert len(twice) == 1
    # Too wide for its range, or too long: no candidate.
    assert not len(find_ordnance(res.edges, res.orientation, r * 3, 700.0, cues=CUES))
    img[96:104, 60:240] = 0.2
    res = detect_edges(img, 1.0)
    assert not len(find_ordnance(res.edges, res.orientation, r, 700.0, cues=CUES))


def test_segments_of_a_rectangle_and_merging():
    img = np.zeros((100, 200))
    img[40:60, 30:170] = 1
    res = detect_edges(img, 1.0)
    seg = merge_collinear(extract_segments(res.edges, res.orientation, res.magnitude))
    long = seg.take(seg.length > 100)
    assert len(long) == 2
    assert sorted(np.round(long.centre[:, 1]).tolist()) == [39, 60]
    normals = sorted(np.round(np.degrees(long.normal_angle)).tolist())
    assert normals == [-90, 90]


def test_bad_input():
    e = np.zeros((10, 10), bool)
    with pytest.raises(ValueError, match="range_m"):
        find_ordnance(e, np.zeros((10, 10)), np.full((10, 10), np.nan), 700.0)
    with pytest.raises(ValueError, match="shape"):
        find_ordnance(e, np.zeros((10, 10)), np.ones((5, 5)), 700.0)
    with pytest.raises(ValueError, match="width_tolerance"):
        Cues(width_tolerance=(2.0, 1.0))
