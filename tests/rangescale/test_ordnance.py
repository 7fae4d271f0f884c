"""The recognizer on scenes drawn with numpy / OpenCV (no renderer needed).

A scene is a textured background with a range map (constant, or a ground plane seen by a
tilted camera) and dark bodies drawn at the apparent size ``fx * D / R`` by
``fx * L / R`` pixels that a body of the small-bomb preset has at its range.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from scipy import ndimage as ndi

from rangescale import detect_edges, scale_from_range
from rangescale.ordnance import SMALL_BOMB_SIZE, Candidates, Cues, find_ordnance, merge_duplicates
from rangescale.segments import extract_segments, merge_collinear

FX = 700.0
SHAPE = (500, 750)
CX, CY = 375.0, 250.0
LENGTH, DIAMETER = SMALL_BOMB_SIZE
CUES = Cues.small_bomb()
HEIGHT, TILT = 1.5, np.radians(12.0)  # the ground-plane camera


def ground_range(shape=SHAPE) -> np.ndarray:
    """Range (m) along each pixel's ray to flat ground ``HEIGHT`` below a camera tilted
    ``TILT`` down; rays above the horizon get 200 m."""
    v, u = np.mgrid[:shape[0], :shape[1]].astype(np.float64)
    a, b = (u - CX) / FX, (v - CY) / FX
    down = b * np.cos(TILT) + np.sin(TILT)
    with np.errstate(divide="ignore"):
        r = HEIGHT * np.sqrt(a * a + b * b + 1) / down
    return np.where(down > 1e-3, np.minimum(r, 200.0), 200.0)


def background(seed: int, shape=SHAPE) -> np.ndarray:
    """Gravel-like clutter: blurred noise, sd 0.04 around 0.6."""
    noise = ndi.gaussian_filter(np.random.default_rng(seed).normal(size=shape), 1.5)
    return 0.6 + 0.04 * noise / noise.std()


def draw_bar(img: np.ndarray, centre, axis_deg: float, length_px: float, width_px: float,
             value: float = 0.25) -> None:
    """A filled rotated rectangle, anti-aliased, at sub-pixel precision (in place)."""
    (x, y), t = centre, np.radians(axis_deg)
    u, n = np.array([np.cos(t), np.sin(t)]), np.array([-np.sin(t), np.cos(t)])
    c = np.array([x, y])
    quad = np.array([c + su * length_px / 2 * u + sn * width_px / 2 * n
                     for su, sn in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    mask = np.zeros(img.shape, np.float32)
    cv2.fillConvexPoly(mask, np.rint(quad * 16).astype(np.int32), 1.0, cv2.LINE_AA, shift=4)
    img[:] = img * (1 - mask) + value * mask


def recognise(img, range_m, cues=CUES, sigma=None):
    """Edges at the range-guided scale (K = fx D / 4, as the pipeline), then the cues."""
    if sigma is None:
        sigma = scale_from_range(range_m, FX * 0.25 * cues.diameter).sigma
    res = detect_edges(img, sigma)
    return find_ordnance(res.edges, res.orientation, range_m, FX, magnitude=res.magnitude,
                         cues=cues)


def axis_error_deg(cand: Candidates, axis_deg: float) -> np.ndarray:
    d = np.degrees(cand.axis_angle) - axis_deg
    return np.abs((d + 90.0) % 180.0 - 90.0)


def hits(cand: Candidates, centre, axis_deg: float, width_px: float) -> np.ndarray:
    """Candidates within half a body width of ``centre`` with the axis within 5 deg."""
    near = np.linalg.norm(cand.centre - np.asarray(centre), axis=1) <= 0.5 * width_px
    return near & (axis_error_deg(cand, axis_deg) <= 5.0)


def place_on_ground(range_m: np.ndarray, range_wanted: float, column: float) -> tuple:
    """The pixel in ``column`` whose range is nearest ``range_wanted``."""
    row = int(np.argmin(np.abs(range_m[:, int(column)] - range_wanted)))
    return (column, float(row)), float(range_m[row, int(column)])


@pytest.mark.parametrize(("range_m", "axis_deg", "ground"),
                         [(6.0, 80.0, False), (18.0, 100.0, False),
                          (6.0, 10.0, True), (18.0, 170.0, True)])
def test_finds_a_clean_item_near_and_far(range_m, axis_deg, ground):
    img = background(seed=int(range_m) + 7 * ground)
    if ground:
        r_map = ground_range()
        centre, range_m = place_on_ground(r_map, range_m, 330.0)
    else:
        r_map = np.full(SHAPE, range_m)
        centre = (360.0, 240.0)
    w, length = FX * DIAMETER / range_m, FX * LENGTH / range_m
    draw_bar(img, centre, axis_deg, length, w)
    cand = recognise(img, r_map)
    ok = hits(cand, centre, axis_deg, w)
    assert ok.sum() == 1, (len(cand), cand.centre, np.degrees(cand.axis_angle))
    k = int(np.flatnonzero(ok)[0])
    assert k == 0  # the item is the best candidate
    assert cand.width[k] == pytest.approx(w, rel=0.2)
    assert cand.expected_width[k] == pytest.approx(w, rel=0.05)
    assert cand.range_m[k] == pytest.approx(range_m, rel=0.05)
    assert len(cand) - ok.sum() <= 2  # few false positives in the clutter, all weaker
    # The candidate's ends lie along the body, within its length.
    span = np.linalg.norm(cand.ends[k, 1] - cand.ends[k, 0])
    assert 0.6 * length <= span <= 1.05 * length


def test_nothing_is_found_in_clutter_alone():
    img = background(seed=3)
    assert len(recognise(img, np.full(SHAPE, 8.0))) <= 1
    assert len(recognise(img, ground_range())) <= 1


def test_rejects_a_boulder():
    # A rock 1.0 m x 0.6 m at 7 m: edges as long as a bomb's, but far too wide apart.
    img = background(seed=22)
    r_map = np.full(SHAPE, 7.0)
    axes = (int(FX * 1.0 / 7.0 / 2), int(FX * 0.6 / 7.0 / 2))
    cv2.ellipse(img, (360, 250), axes, 15.0, 0, 360, 0.25, -1, cv2.LINE_AA)
    cand = recognise(img, r_map)
    on_rock = np.hypot(cand.centre[:, 0] - 360, cand.centre[:, 1] - 250) <= axes[0]
    assert not on_rock.any()
    # The same rock drawn as a bomb-shaped bar of its size is rejected too, and a bar
    # of the bomb's size in its place is found: the width cue, not the shape, decides.
    img = background(seed=22)
    draw_bar(img, (360, 250), 15.0, FX * 1.0 / 7.0, FX * 0.6 / 7.0)
    assert not hits(recognise(img, r_map), (360, 250), 15.0, FX * 0.6 / 7.0).any()
    img = background(seed=22)
    draw_bar(img, (360, 250), 15.0, FX * 1.0 / 7.0, FX * DIAMETER / 7.0)
    assert hits(recognise(img, r_map), (360, 250), 15.0, FX * DIAMETER / 7.0).sum() == 1


@pytest.mark.parametrize(("factor", "found"), [(0.35, False), (0.7, True), (1.3, True),
                                                (2.0, False)])
def test_width_tolerance_is_respected(factor, found):
    # A bar `factor` times the expected width; the cues accept 0.5 to 1.5 times.
    r = 12.0
    w = FX * DIAMETER / r
    img = background(seed=5)
    draw_bar(img, (380, 250), 30.0, FX * LENGTH / r, factor * w)
    r_map = np.full(SHAPE, r)
    # One scale for every bar (fine enough for the thinnest), so that only the width
    # differs between the cases.
    assert hits(recognise(img, r_map, sigma=1.0), (380, 250), 30.0, w).any() == found
    if not found:  # a tolerance that covers the bar accepts it
        lo, hi = sorted((0.8 * factor, 1.25 * factor))
        wide = dataclasses.replace(CUES, width_tolerance=(lo, hi))
        assert hits(recognise(img, r_map, wide, sigma=1.0), (380, 250), 30.0, w).any()


def test_too_long_a_body_is_rejected():
    r = 15.0
    img = background(seed=6)
    draw_bar(img, (380, 250), 0.0, 2.0 * FX * LENGTH / r, FX * DIAMETER / r)
    assert not hits(recognise(img, np.full(SHAPE, r)), (380, 250), 0.0,
                    FX * DIAMETER / r).any()


def test_duplicates_merge_and_separate_items_stay():
    r = 10.0
    w, length = FX * DIAMETER / r, FX * LENGTH / r
    img = background(seed=8)
    items = [((200.0, 150.0), 20.0), ((520.0, 330.0), 120.0)]
    for centre, axis in items:
        draw_bar(img, centre, axis, length, w)
    r_map = np.full(SHAPE, r)
    per_scale = [recognise(img, r_map, sigma=s) for s in (1.0, 2.0, 4.0)]
    pooled = Candidates.concatenate(per_scale)
    for centre, axis in items:  # each scale finds each item, so the pool has duplicates
        assert hits(pooled, centre, axis, w).sum() >= 2
    merged = merge_duplicates(pooled, CUES)
    for centre, axis in items:
        assert hits(merged, centre, axis, w).sum() == 1
    assert np.all(np.diff(merged.score) <= 0)
    assert len(merge_duplicates(Candidates.concatenate([merged, merged]), CUES)) == len(merged)


def _one(x, y, axis_deg, score=1.0, length=60.0, width=8.0):
    t = np.radians(axis_deg)
    d = 0.5 * length * np.array([np.cos(t), np.sin(t)])
    c = np.array([x, y], float)
    return Candidates(c[None], np.stack([c - d, c + d])[None], np.array([np.mod(t, np.pi)]),
                      np.array([score]), np.array([width]), np.array([width]),
                      np.array([20.0]))


def test_merge_duplicates_uses_twice_the_angle_tolerance_and_the_reach():
    tol = CUES.angle_tolerance_deg
    best = _one(100, 100, 10.0, score=2.0)
    # Within 2 x tol of the better one's axis, and within its half length: merged.
    assert len(merge_duplicates(Candidates.concatenate([best, _one(110, 100, 10 + 1.9 * tol)]),
                                CUES)) == 1
    # Beyond 2 x tol: a crossing object, kept.
    assert len(merge_duplicates(Candidates.concatenate([best, _one(110, 100, 10 + 2.2 * tol)]),
                                CUES)) == 2
    # Reach: max(merge_distance * expected width, half length) = max(12, 30) = 30 px.
    assert len(merge_duplicates(Candidates.concatenate([best, _one(129, 100, 10)]), CUES)) == 1
    assert len(merge_duplicates(Candidates.concatenate([best, _one(131, 100, 10)]), CUES)) == 2
    # The better one is kept, whatever the order they come in.
    kept = merge_duplicates(Candidates.concatenate([_one(110, 100, 10), best]), CUES)
    assert kept.score.tolist() == [2.0] and kept.centre.tolist() == [[100.0, 100.0]]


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
    # Transposed image: the same segments with x and y swapped.
    res_t = detect_edges(img.T, 1.0)
    seg_t = merge_collinear(extract_segments(res_t.edges, res_t.orientation))
    long_t = seg_t.take(seg_t.length > 100)
    assert sorted(np.round(long_t.centre[:, 0]).tolist()) == [39, 60]


def test_cues_need_the_size_and_check_tolerances():
    with pytest.raises(TypeError, match="length"):
        Cues()
    assert Cues.small_bomb() == Cues(length=LENGTH, diameter=DIAMETER)
    assert Cues.small_bomb(max_range=20.0).max_range == 20.0
    with pytest.raises(ValueError, match="width_tolerance"):
        Cues(1.9, 0.23, width_tolerance=(2.0, 1.0))
    with pytest.raises(ValueError, match="diameter"):
        Cues(1.9, -0.23)
    with pytest.raises(ValueError, match="max_interior_edges"):
        Cues(1.9, 0.23, max_interior_edges=1.5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        CUES.length = 2.0


def test_bad_input():
    e = np.zeros((10, 10), bool)
    o = np.zeros((10, 10))
    with pytest.raises(ValueError, match="range_m"):
        find_ordnance(e, o, np.full((10, 10), np.nan), 700.0, cues=CUES)
    with pytest.raises(ValueError, match="shape"):
        find_ordnance(e, o, np.ones((5, 5)), 700.0, cues=CUES)
    with pytest.raises(ValueError, match="fx"):
        find_ordnance(e, o, np.ones((10, 10)), 0.0, cues=CUES)
    with pytest.raises(TypeError, match="cues"):
        find_ordnance(e, o, np.ones((10, 10)), 700.0)
    with pytest.raises(TypeError, match="cues"):
        merge_duplicates(Candidates(), None)
    with pytest.raises(ValueError, match="orientation"):
        extract_segments(e, np.zeros((5, 5)))
    assert len(find_ordnance(e, o, np.ones((10, 10)), 700.0, cues=CUES)) == 0


# --- bodies seen end-on, and converging sides ---------------------------------------------

def _end_on(raise_m: float | None, depth_m: float = LENGTH, r_mid: float = 9.0):
    """A dark body seen end-on on the ground: an upright oval ``fx D / R`` wide and as
    tall as a 1.9 m body along the line of sight appears from 1.5 m (its outline curves
    all round: no long straight side), over ground whose
    range grows upwards; the range across the blob runs over ``depth_m`` from its near
    end to its far end, and past its far end the hidden ground steps the range up by
    ``raise_m`` (``None``: flat ground throughout)."""
    r_map = ground_range()
    col = 360
    (_, row), r_mid = place_on_ground(r_map, r_mid, col)
    w = FX * DIAMETER / r_mid
    tall = max(FX * LENGTH * HEIGHT / r_mid**2 + w, 1.6 * w)  # foreshortened, plus its end
    img = background(seed=31)
    mask = np.zeros(SHAPE, np.float32)
    cv2.ellipse(mask, (col * 16, int(row * 16)), (int(w / 2 * 16), int(tall / 2 * 16)), 0.0,
                0, 360, 1.0, -1, cv2.LINE_AA, shift=4)
    img[:] = img * (1 - mask) + 0.25 * mask
    if raise_m is not None:
        top, bottom = int(row - tall / 2), int(row + tall / 2)
        left, right = int(col - w / 2), int(col + w / 2) + 1
        ramp = np.linspace(r_mid + depth_m / 2, r_mid - depth_m / 2, bottom - top)[:, None]
        r_map[top:bottom, left:right] = ramp
        r_map[top - 12:top, left - 2:right + 2] = r_mid + depth_m / 2 + raise_m
    return img, r_map, (col, row), w


def test_an_end_on_body_is_found_by_its_silhouette():
    img, r_map, centre, w = _end_on(raise_m=0.18 * 10.0)
    cand = recognise(img, r_map)
    assert hits(cand, centre, 90.0, w).sum() == 1, (cand.centre, np.degrees(cand.axis_angle))
    # Without the region cue its sides are too short to pair, and it is missed.
    plain = dataclasses.replace(CUES, regions=False)
    assert not hits(recognise(img, r_map, plain), centre, 90.0, w).any()


@pytest.mark.parametrize(("raise_m", "depth_m", "why"), [
    (None, LENGTH, "flat: a patch of ground, not a body standing on it"),
    (1.8, 0.3, "0.3 m deep: a stone, not a 1.9 m body"),
])
def test_a_blob_that_is_not_a_body_end_on_is_not_taken(raise_m, depth_m, why):
    img, r_map, centre, w = _end_on(raise_m, depth_m)
    assert not hits(recognise(img, r_map), centre, 90.0, w).any(), why


def test_sides_converging_by_perspective_pair_only_where_the_range_explains_it():
    # The sides of a near body seen obliquely converge: from 2.5 m to 6 m away, they are
    # fx D / R = 64 and 27 px apart at the two ends, 320 px apart: 6.6 degrees. With a
    # 3-degree tolerance they pair with that range map, and not with a flat one.
    img = background(seed=41)
    r_near, r_far, x0, x1, y = 2.5, 6.0, 200.0, 520.0, 260.0
    w0, w1 = FX * DIAMETER / r_near, FX * DIAMETER / r_far
    quad = np.array([[x0, y - w0 / 2], [x1, y - w1 / 2], [x1, y + w1 / 2], [x0, y + w0 / 2]])
    mask = np.zeros(SHAPE, np.float32)
    cv2.fillConvexPoly(mask, np.rint(quad * 16).astype(np.int32), 1.0, cv2.LINE_AA, shift=4)
    img = img * (1 - mask) + 0.25 * mask
    ramp = np.interp(np.arange(SHAPE[1]), [x0, x1], [r_near, r_far])
    r_map = np.tile(ramp, (SHAPE[0], 1))
    cues = dataclasses.replace(CUES, angle_tolerance_deg=3.0, length_tolerance=1.0,
                               regions=False)
    r_mid = float(np.interp((x0 + x1) / 2, [x0, x1], [r_near, r_far]))
    centre, w = ((x0 + x1) / 2, y), FX * DIAMETER / r_mid
    assert hits(recognise(img, r_map, cues), centre, 0.0, w).any()
    flat = np.full(SHAPE, r_mid)
    assert not hits(recognise(img, flat, cues), centre, 0.0, w).any()


def test_explain_miss_names_the_cue_that_lost_it():
    from rangescale.ordnance import MISS_CAUSES, explain_miss

    r_map = np.full(SHAPE, 12.0)
    w = FX * DIAMETER / 12.0
    for width, cause in ((2.2 * w, "width"), (w, "merged")):
        img = background(seed=52)
        draw_bar(img, (360, 250), 0.0, FX * LENGTH / 12.0, width)
        res = detect_edges(img, 1.5)
        near = np.zeros(SHAPE, bool)
        near[int(250 - width):int(250 + width) + 1, 200:520] = True
        got = explain_miss(res.edges, res.orientation, r_map, FX, near,
                           magnitude=res.magnitude, cues=CUES)
        assert got["cause"] == cause and got["cause"] in MISS_CAUSES
        assert got["segments"] >= 2 and got["pairs"] >= 1
    # Where there are no edges there is nothing to pair; where only texture's short
    # pieces are, they are too short to be sides.
    empty = np.zeros(SHAPE, bool)
    empty[10:30, 10:30] = True
    assert explain_miss(np.zeros(SHAPE, bool), res.orientation, r_map, FX, empty,
                        cues=CUES)["cause"] == "sides"
    assert explain_miss(res.edges, res.orientation, r_map, FX, empty,
                        magnitude=res.magnitude, cues=CUES)["cause"] == "side_length"
    with pytest.raises(ValueError, match="near"):
        explain_miss(res.edges, res.orientation, r_map, FX, empty[:5], cues=CUES)
