import numpy as np

from harness.scoring import MatchTolerance, score_frame
from rangescale.ordnance import Candidates


def _cands(rows):
    """rows: (x, y, axis_deg)"""
    rows = np.asarray(rows, float).reshape(-1, 3)
    c = rows[:, :2]
    a = np.radians(rows[:, 2])
    d = np.stack([np.cos(a), np.sin(a)], 1) * 10
    return Candidates(c, np.stack([c - d, c + d], 1), np.mod(a, np.pi), np.arange(len(c))[::-1]
                      .astype(float), np.full(len(c), 8.0), np.full(len(c), 8.0),
                      np.full(len(c), 10.0))


def _scene():
    inst = np.zeros((100, 200), np.int16)
    inst[40:48, 50:150] = 2  # a horizontal body, 100 x 8 px
    inst[80:86, 10:40] = 3
    recs = [{"id": 2, "kind": "ordnance", "axis_px": [[50, 44], [150, 44]], "diameter": 0.2,
             "range_m": 17.5},
            {"id": 3, "kind": "ordnance", "axis_px": [[10, 83], [40, 83]], "diameter": 0.2,
             "range_m": 23.3},
            {"id": 1000, "kind": "clutter"}]
    return inst, recs


def test_counts_on_hand_made_candidates():
    inst, recs = _scene()
    # Correct on object 2; a duplicate on object 2; wrong axis on object 3; one far away.
    cands = _cands([(100, 44, 0), (120, 45, 2), (25, 83, 90), (180, 10, 0)])
    s = score_frame(cands, inst, recs, fx=700.0)
    assert s.matched == [True, False]
    assert s.correct.tolist() == [True, True, False, False]
    assert (s.true_positives, s.false_negatives, s.false_positives) == (1, 1, 2)


def test_mask_growth_and_empty():
    inst, recs = _scene()
    near = _cands([(100, 50, 0)])  # 3 px below the mask: inside the grown mask
    far = _cands([(100, 56, 0)])
    assert score_frame(near, inst, recs, 700.0).true_positives == 1
    assert score_frame(far, inst, recs, 700.0).true_positives == 0
    tight = MatchTolerance(grow_px=0.0, grow_fraction=0.0)
    assert score_frame(near, inst, recs, 700.0, tight).true_positives == 0
    empty = score_frame(Candidates(), inst, recs, 700.0)
    assert (empty.false_negatives, empty.false_positives) == (2, 0)


def test_end_on_objects_skip_the_axis_test():
    inst = np.zeros((60, 60), np.int16)
    inst[20:40, 20:40] = 2  # seen end-on: projected axis shorter than twice its width
    recs = [{"id": 2, "kind": "ordnance", "axis_px": [[30, 25], [30, 35]], "diameter": 0.23,
             "range_m": 8.0}]
    assert score_frame(_cands([(30, 30, 45)]), inst, recs, 700.0).true_positives == 1
