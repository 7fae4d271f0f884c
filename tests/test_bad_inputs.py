"""A hostile user: every bad input a clear one-line error, no silent wrong answer.

How to count
------------
Every test id starts with its kind:

- ``err-<function>-<argument>-<what>``: one bad input. It passes when the call raises
  ``ValueError`` or ``TypeError`` (the one the case names) with a message that names the
  argument. Any other exception is a crash and fails the test; no exception is a silent
  wrong answer and fails it too.
- ``degenerate-<function>-<what>``: valid but degenerate input (constant image,
  all-invalid disparity, one pixel of range, ...). It passes when the result has the
  documented shape and no NaN leaks out where none is documented.
- ``view-<function>-<what>``: a non-contiguous, transposed or Fortran-ordered view must
  work and give the same result as a contiguous copy.
- ``cli-<command>-<what>``: ``harness.cli.main`` in-process; it passes when stderr is
  exactly one line, holds no ``Traceback``, and the exit code is the documented one (2
  for invalid input).

``pytest tests/test_bad_inputs.py -q`` prints ``N passed, M xfailed``: N + M inputs tried,
N handled as documented; ``-rx`` lists the xfailed ones with their reasons (gaps in files
hardened elsewhere, each with its fix). ``pytest tests/test_bad_inputs.py --collect-only
-q | grep -c '\\[err-'`` (or ``degenerate-``, ``view-``, ``cli-``) counts one kind.

The error cases are built from ``tests/checklist.py`` (one checklist per kind of
argument: images, positive scalars) plus hand-written ones per function; scalar ids end
in the kind of bad value (``type-str``, ``type-None``, ``nan``, ``inf``, ``negative``,
``zero``, ``huge``, ...). Everything runs in-process on 16 x 16 arrays, no rendering.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import rangescale as rs
from rangescale import detectors
from rangescale.recognition import Candidates
from scenes.families import family_specs
from scenes.spec import NoiseSpec, ObjectSpec, RigSpec, SceneSpec
from tests.checklist import image_cases, scalar_cases

# --- tiny fixtures (module constants: built once, cheap) ---------------------------------

_RNG = np.random.default_rng(13)
IMG = _RNG.random((16, 16)).astype(np.float32)
WIDE = _RNG.random((16, 40)).astype(np.float32)
LEFT = WIDE[:, 4:36].copy()
RIGHT = WIDE[:, 0:32].copy()  # LEFT(u) = RIGHT(u - 4): disparity 4 everywhere
CAM = rs.PinholeCamera(50.0, 50.0, 7.5, 7.5, 16, 16)
RIG = rs.StereoRig(CAM, 0.3)
RANGE = np.full((16, 16), 10.0)
DISP = np.full((16, 16), 1.5)
EDGES = np.zeros((16, 16), bool)
EDGES[4, 2:14] = True
EDGES[11, 2:14] = True
ORIENT = np.zeros((16, 16))
ORIENT[4] = np.pi / 2
ORIENT[11] = -np.pi / 2
MAG = np.ones((16, 16))
CHAINS = rs.link_edges(EDGES)
SEGS = rs.extract_segments(EDGES, ORIENT, MAG)
CUES = rs.Cues(length=1.0, diameter=0.1)
CAND = Candidates(np.array([[8.0, 8.0]]), np.array([[[2.0, 8.0], [14.0, 8.0]]]),
                  np.zeros(1), np.ones(1), np.full(1, 7.0), np.full(1, 7.0),
                  np.full(1, 10.0))
_ok_valid = np.ones((16, 16), bool)


def _nan_at(a, where=(4, 5)):
    a = np.array(a, dtype=np.float64)
    a[where] = np.nan
    return a


def _xfail(reason: str):
    return pytest.mark.xfail(strict=False, reason=reason)


# --- error cases -----------------------------------------------------------------------

def _error_cases():
    c = []

    def add(id_, fn, exc, match, marks=()):
        c.append(pytest.param(fn, exc, match, id=f"err-{id_}", marks=marks))

    def extend(cases, marks=()):
        for id_, fn, exc, match in cases:
            add(id_, fn, exc, match, marks)

    # stereo_match
    sm = "stereo_match"
    extend(image_cases(sm, "left", lambda v: rs.stereo_match(v, RIGHT, 8), shape=(16, 32)))
    extend(image_cases(sm, "right", lambda v: rs.stereo_match(LEFT, v, 8), shape=(16, 32)))
    add(f"{sm}-right-shape-mismatch", lambda: rs.stereo_match(LEFT, RIGHT[:, :30], 8),
        ValueError, "same shape")
    add(f"{sm}-left-colour", lambda: rs.stereo_match(np.dstack([LEFT] * 3),
                                                     np.dstack([RIGHT] * 3), 8),
        ValueError, "grey")
    extend(scalar_cases(sm, "max_disparity", lambda v: rs.stereo_match(LEFT, RIGHT, v),
                        integer=True, too_big=10**9))
    extend(scalar_cases(sm, "min_disparity",
                        lambda v: rs.stereo_match(LEFT, RIGHT, 8, min_disparity=v),
                        integer=True, allow_zero=True))
    add(f"{sm}-min_disparity-above-max",
        lambda: rs.stereo_match(LEFT, RIGHT, 8, min_disparity=9), ValueError, "min_disparity")
    extend(scalar_cases(sm, "window", lambda v: rs.stereo_match(LEFT, RIGHT, 8, window=v),
                        integer=True, too_big=10**9))
    add(f"{sm}-window-even", lambda: rs.stereo_match(LEFT, RIGHT, 8, window=4),
        ValueError, "window")
    add(f"{sm}-window-1", lambda: rs.stereo_match(LEFT, RIGHT, 8, window=1),
        ValueError, "window")
    extend(scalar_cases(sm, "log_sigma",
                        lambda v: rs.stereo_match(LEFT, RIGHT, 8, log_sigma=v), too_big=1e9))
    for name, zero in (("lr_tolerance", True), ("texture_threshold", True),
                       ("discontinuity", False)):
        extend(scalar_cases(sm, name,
                            lambda v, n=name: rs.stereo_match(LEFT, RIGHT, 8, **{n: v}),
                            allow_zero=zero))
    for what, v in (("str", "no"), ("None", None), ("int", 2)):
        add(f"{sm}-smooth-type-{what}", lambda v=v: rs.stereo_match(LEFT, RIGHT, 8, smooth=v),
            TypeError, "smooth")

    # stereo_metrics
    st = "stereo_metrics"
    add(f"{st}-gt_disparity-shape", lambda: rs.stereo_metrics(DISP, DISP[:8], _ok_valid),
        ValueError, "gt_disparity")
    add(f"{st}-gt_valid-shape", lambda: rs.stereo_metrics(DISP, DISP, _ok_valid[:8]),
        ValueError, "gt_valid")
    add(f"{st}-valid-shape", lambda: rs.stereo_metrics(DISP, DISP, _ok_valid,
                                                       valid=_ok_valid[:, :3]),
        ValueError, "valid")
    add(f"{st}-disparity-type-complex",
        lambda: rs.stereo_metrics(DISP + 1j, DISP, _ok_valid), TypeError, "disparity")
    add(f"{st}-disparity-type-str",
        lambda: rs.stereo_metrics(np.full((16, 16), "x"), DISP, _ok_valid), TypeError,
        "disparity")
    add(f"{st}-gt_disparity-type-None", lambda: rs.stereo_metrics(DISP, None, _ok_valid),
        TypeError, "gt_disparity")
    add(f"{st}-gt_valid-type-float",
        lambda: rs.stereo_metrics(DISP, DISP, np.full((16, 16), 0.5)), TypeError, "gt_valid")
    add(f"{st}-valid-type-str", lambda: rs.stereo_metrics(DISP, DISP, _ok_valid,
                                                          valid=np.full((16, 16), "y")),
        TypeError, "valid")
    add(f"{st}-filled_range-no-rig",
        lambda: rs.stereo_metrics(DISP, DISP, _ok_valid, filled_range=RANGE), ValueError, "rig")
    add(f"{st}-rig-type", lambda: rs.stereo_metrics(DISP, DISP, _ok_valid, rig="rig",
                                                    filled_range=RANGE), TypeError, "rig")
    add(f"{st}-filled_range-shape", lambda: rs.stereo_metrics(DISP, DISP, _ok_valid, rig=RIG,
                                                              filled_range=RANGE[:3]),
        ValueError, "filled_range")
    add(f"{st}-filled_range-complex",
        lambda: rs.stereo_metrics(DISP, DISP, _ok_valid, rig=RIG, filled_range=RANGE + 0j),
        TypeError, "filled_range")

    # camera
    for fn in (rs.range_from_disparity, rs.disparity_from_range):
        n = fn.__name__
        arg = "disparity" if n == "range_from_disparity" else "range_m"
        add(f"{n}-rig-type", lambda fn=fn: fn(DISP, "rig"), TypeError, "rig")
        add(f"{n}-rig-None", lambda fn=fn: fn(DISP, None), TypeError, "rig")
        add(f"{n}-{arg}-shape", lambda fn=fn: fn(DISP[:8], RIG), ValueError, arg)
        add(f"{n}-{arg}-transposed-shape", lambda fn=fn: fn(np.ones((16, 8)), RIG),
            ValueError, arg)
        add(f"{n}-{arg}-1d", lambda fn=fn: fn(DISP.ravel(), RIG), ValueError, arg)
        add(f"{n}-{arg}-type-complex", lambda fn=fn: fn(DISP + 1j, RIG), TypeError, arg)
        add(f"{n}-{arg}-type-str", lambda fn=fn: fn(np.full((16, 16), "1"), RIG),
            TypeError, arg)
        add(f"{n}-{arg}-type-None", lambda fn=fn: fn(None, RIG), TypeError, arg)
    good_cam = dict(fx=50.0, fy=50.0, cx=7.5, cy=7.5, width=16, height=16)
    for name in ("fx", "fy"):
        extend(scalar_cases("PinholeCamera", name,
                            lambda v, n=name: rs.PinholeCamera(**{**good_cam, n: v})))
    for name in ("width", "height"):
        extend(scalar_cases("PinholeCamera", name,
                            lambda v, n=name: rs.PinholeCamera(**{**good_cam, n: v}),
                            integer=True))
    for name in ("cx", "cy"):
        for what, v, exc in (("nan", math.nan, ValueError), ("inf", math.inf, ValueError),
                             ("type-str", "7.5", TypeError), ("type-None", None, TypeError),
                             ("type-complex", 1j, TypeError)):
            add(f"PinholeCamera-{name}-{what}",
                lambda v=v, n=name: rs.PinholeCamera(**{**good_cam, n: v}), exc, name)
    add("PinholeCamera-depth_to_range-depth-shape", lambda: CAM.depth_to_range(RANGE[:4]),
        ValueError, "depth")
    add("PinholeCamera-project-points-shape", lambda: CAM.project(np.ones((4, 2))),
        ValueError, "points")
    add("PinholeCamera-project-points-complex", lambda: CAM.project(np.ones((4, 3)) * 1j),
        TypeError, "points")
    add("StereoRig-camera-type", lambda: rs.StereoRig("camera", 0.3), TypeError, "camera")
    add("StereoRig-camera-None", lambda: rs.StereoRig(None, 0.3), TypeError, "camera")
    extend(scalar_cases("StereoRig", "baseline", lambda v: rs.StereoRig(CAM, v)))

    # holes
    fh = "fill_holes"
    holey = _nan_at(RANGE)
    extend(c_ for c_ in image_cases(fh, "values", rs.fill_holes)
           if not c_[0].endswith(("nan", "inf", "type-int64")))  # NaN/inf are holes
    add(f"{fh}-values-all-nan", lambda: rs.fill_holes(np.full((4, 4), np.nan)), ValueError,
        "values")
    add(f"{fh}-values-all-nonpositive", lambda: rs.fill_holes(np.zeros((4, 4))), ValueError,
        "values")
    add(f"{fh}-valid-shape", lambda: rs.fill_holes(holey, _ok_valid[:4]), ValueError, "valid")
    add(f"{fh}-valid-type-float", lambda: rs.fill_holes(holey, np.ones((16, 16))),
        TypeError, "valid")
    add(f"{fh}-valid-all-false", lambda: rs.fill_holes(holey, ~_ok_valid), ValueError,
        "valid")
    for what, v, exc in (("unknown", "bogus", ValueError), ("None", None, TypeError),
                         ("int", 3, TypeError), ("list", ["nearest"], TypeError)):
        add(f"{fh}-method-{what}", lambda v=v: rs.fill_holes(holey, method=v), exc, "method")
    mh = "make_holes"
    for what, v in (("str", "ab"), ("None", None), ("triple", (4, 4, 4)), ("int", 16)):
        add(f"{mh}-shape-{what}", lambda v=v: rs.make_holes(v, "dropout", 0.2), ValueError,
            "shape")
    for what, v, exc in (("zero", (0, 4), ValueError), ("negative", (-4, 4), ValueError),
                         ("fraction", (4.5, 4), TypeError), ("str", ("4", 4), TypeError),
                         ("nan", (math.nan, 4), ValueError)):
        add(f"{mh}-shape-{what}", lambda v=v: rs.make_holes(v, "dropout", 0.2), exc, "shape")
    add(f"{mh}-model-unknown", lambda: rs.make_holes((8, 8), "swiss", 0.2), ValueError,
        "model")
    add(f"{mh}-model-list", lambda: rs.make_holes((8, 8), ["dropout"], 0.2), TypeError,
        "model")
    extend(scalar_cases(mh, "fraction", lambda v: rs.make_holes((8, 8), "dropout", v),
                        allow_zero=True, too_big=1.5))
    extend(scalar_cases(mh, "seed", lambda v: rs.make_holes((8, 8), "dropout", 0.2, seed=v),
                        integer=True, allow_zero=True))
    add(f"{mh}-image-missing", lambda: rs.make_holes((16, 16), "texture", 0.2), ValueError,
        "image")
    add(f"{mh}-range_m-missing", lambda: rs.make_holes((16, 16), "occlusion", 0.2),
        ValueError, "range_m")
    add(f"{mh}-image-shape", lambda: rs.make_holes((16, 16), "texture", 0.2, image=IMG[:8]),
        ValueError, "image")
    extend(c_ for c_ in image_cases(mh, "image", lambda v: rs.make_holes(
        (16, 16), "texture", 0.2, image=v)) if "shape" not in c_[0] and "None" not in c_[0])
    add(f"{mh}-range_m-complex", lambda: rs.make_holes((16, 16), "occlusion", 0.2,
                                                       range_m=RANGE + 1j),
        TypeError, "range_m")

    # corners
    fo = "foerstner"
    extend(image_cases(fo, "image", rs.foerstner))
    for what, v, exc in (("type-str", "1", TypeError), ("type-None", None, TypeError),
                         ("type-complex", 1j, TypeError), ("nan", math.nan, ValueError),
                         ("inf", math.inf, ValueError), ("zero", 0.0, ValueError),
                         ("negative", -1.0, ValueError),
                         ("shape", np.ones((4, 4)), ValueError),
                         ("array-nan", _nan_at(np.ones((16, 16))), ValueError),
                         ("array-zero", np.zeros((16, 16)), ValueError)):
        add(f"{fo}-sigma-{what}", lambda v=v: rs.foerstner(IMG, v), exc, "sigma")
    # Once asked for a 60 GB kernel; sigma is now bounded by the image's size.
    add(f"{fo}-sigma-huge", lambda: rs.foerstner(IMG, 1e9), ValueError, "sigma")
    add(f"{fo}-bank-type", lambda: rs.foerstner(IMG, 1.0, bank="bank"), TypeError, "bank")
    add(f"{fo}-bank-type-map", lambda: rs.foerstner(IMG, np.ones((16, 16)), bank=3),
        TypeError, "bank")
    extend(scalar_cases(fo, "window_sigma", lambda v: rs.foerstner(IMG, window_sigma=v),
                        skip=("type-None",)))  # None is the default
    for what, v, exc in (("unknown", "wrap", ValueError), ("None", None, TypeError),
                         ("list", ["nearest"], TypeError)):
        add(f"{fo}-mode-{what}", lambda v=v: rs.foerstner(IMG, mode=v), exc, "mode")
    dc = "detect_corners"
    extend(image_cases(dc, "image", rs.detect_corners))
    extend(scalar_cases(dc, "q_min", lambda v: rs.detect_corners(IMG, q_min=v),
                        allow_zero=True, too_big=1.5))
    extend(scalar_cases(dc, "w_min", lambda v: rs.detect_corners(IMG, w_min=v),
                        allow_zero=True, skip=("type-None",)))
    extend(scalar_cases(dc, "min_distance", lambda v: rs.detect_corners(IMG, min_distance=v),
                        integer=True))

    # Cues
    for name in ("length", "diameter", "angle_tolerance_deg", "min_aspect", "max_range",
                 "merge_distance"):
        extend(scalar_cases("Cues", name, lambda v, n=name: rs.Cues(
            **{"length": 1.0, "diameter": 0.1, n: v})))
    for name in ("length_tolerance", "min_side"):
        extend(scalar_cases("Cues", name, lambda v, n=name: rs.Cues(1.0, 0.1, **{n: v}),
                            allow_zero=True))
    extend(scalar_cases("Cues", "max_interior_edges",
                        lambda v: rs.Cues(1.0, 0.1, max_interior_edges=v), allow_zero=True,
                        too_big=1.5))
    add("Cues-angle_tolerance_deg-above-90", lambda: rs.Cues(1.0, 0.1, angle_tolerance_deg=360),
        ValueError, "angle_tolerance_deg")
    for what, v, exc in (("out-of-order", (1.5, 0.5), ValueError),
                         ("equal", (1.0, 1.0), ValueError), ("zero", (0.0, 1.0), ValueError),
                         ("nan", (math.nan, 1.5), ValueError),
                         ("inf", (0.5, math.inf), ValueError),
                         ("one", (0.5,), TypeError), ("three", (0.5, 1, 2), TypeError),
                         ("str", "ab", TypeError), ("None", None, TypeError),
                         ("number", 1.0, TypeError)):
        add(f"Cues-width_tolerance-{what}",
            lambda v=v: rs.Cues(1.0, 0.1, width_tolerance=v), exc, "width_tolerance")

    # find_ordnance
    fn_ = "find_ordnance"

    def fo_call(**kw):
        args = dict(edges=EDGES, orientation=ORIENT, range_m=RANGE, fx=50.0)
        args.update(kw)
        kw2 = {k: args.pop(k) for k in ("magnitude", "segments") if k in args}
        return rs.find_ordnance(args["edges"], args["orientation"], args["range_m"],
                                args["fx"], cues=args.pop("cues", CUES), **kw2)

    add(f"{fn_}-cues-missing", lambda: rs.find_ordnance(EDGES, ORIENT, RANGE, 50.0),
        TypeError, "cues")
    add(f"{fn_}-cues-type", lambda: fo_call(cues={"length": 1}), TypeError, "cues")
    extend(scalar_cases(fn_, "fx", lambda v: fo_call(fx=v)))
    for what, v, exc in (("1d", EDGES.ravel(), ValueError),
                         ("3d", EDGES[..., None], ValueError),
                         ("type-str", np.full((16, 16), "x"), TypeError),
                         ("type-complex", EDGES + 0j, TypeError),
                         ("nan", _nan_at(EDGES), ValueError)):
        add(f"{fn_}-edges-{what}", lambda v=v: fo_call(edges=v), exc, "edges")
    for what, v, exc in (("shape", RANGE[:8], ValueError), ("nan", _nan_at(RANGE), ValueError),
                         ("zero", np.zeros((16, 16)), ValueError),
                         ("negative", -RANGE, ValueError), ("complex", RANGE + 1j, TypeError),
                         ("str", np.full((16, 16), "1"), TypeError),
                         ("inf", RANGE * np.inf, ValueError)):
        add(f"{fn_}-range_m-{what}", lambda v=v: fo_call(range_m=v), exc, "range_m")
    for what, v, exc in (("shape", ORIENT[:8], ValueError),
                         ("nan", _nan_at(ORIENT, (4, 5)), ValueError),
                         ("complex", ORIENT + 1j, TypeError),
                         ("None", None, TypeError)):
        add(f"{fn_}-orientation-{what}", lambda v=v: fo_call(orientation=v), exc,
            "orientation")
    for what, v, exc in (("shape", MAG[:3], ValueError), ("nan", _nan_at(MAG, (11, 5)),
                                                          ValueError),
                         ("complex", MAG + 1j, TypeError)):
        add(f"{fn_}-magnitude-{what}", lambda v=v: fo_call(magnitude=v), exc, "magnitude")
    add(f"{fn_}-segments-type", lambda: fo_call(segments="segments"), TypeError, "segments")
    add(f"{fn_}-segments-list", lambda: fo_call(segments=[SEGS]), TypeError, "segments")

    # segments
    es = "extract_segments"
    add(f"{es}-orientation-shape", lambda: rs.extract_segments(EDGES, ORIENT[:4]), ValueError,
        "orientation")
    add(f"{es}-orientation-nan-on-edge",
        lambda: rs.extract_segments(EDGES, _nan_at(ORIENT, (4, 3))), ValueError, "orientation")
    add(f"{es}-orientation-inf-on-edge",
        lambda: rs.extract_segments(EDGES, ORIENT + np.inf), ValueError, "orientation")
    add(f"{es}-orientation-str", lambda: rs.extract_segments(EDGES, np.full((16, 16), "a")),
        TypeError, "orientation")
    add(f"{es}-magnitude-nan-on-edge",
        lambda: rs.extract_segments(EDGES, ORIENT, _nan_at(MAG, (4, 3))), ValueError,
        "magnitude")
    add(f"{es}-magnitude-shape", lambda: rs.extract_segments(EDGES, ORIENT, MAG[:2]),
        ValueError, "magnitude")
    add(f"{es}-edges-str", lambda: rs.extract_segments("edges", ORIENT), TypeError, "edges")
    add(f"{es}-edges-None", lambda: rs.extract_segments(None, ORIENT), TypeError, "edges")
    extend(scalar_cases(es, "bins", lambda v: rs.extract_segments(EDGES, ORIENT, bins=v),
                        integer=True))
    add(f"{es}-bins-3", lambda: rs.extract_segments(EDGES, ORIENT, bins=3), ValueError, "bins")
    extend(scalar_cases(es, "min_pixels",
                        lambda v: rs.extract_segments(EDGES, ORIENT, min_pixels=v),
                        integer=True))
    extend(scalar_cases(es, "max_thickness",
                        lambda v: rs.extract_segments(EDGES, ORIENT, max_thickness=v)))
    mc = "merge_collinear"
    add(f"{mc}-seg-type", lambda: rs.merge_collinear("segments"), TypeError, "seg")
    add(f"{mc}-seg-None", lambda: rs.merge_collinear(None), TypeError, "seg")
    extend(scalar_cases(mc, "angle_tolerance_deg",
                        lambda v: rs.merge_collinear(SEGS, angle_tolerance_deg=v)))
    for name in ("max_offset", "max_gap", "gap_fraction"):
        extend(scalar_cases(mc, name, lambda v, n=name: rs.merge_collinear(SEGS, **{n: v}),
                            allow_zero=True))
    md = "merge_duplicates"
    add(f"{md}-cand-type", lambda: rs.merge_duplicates("cand", CUES), TypeError, "cand")
    add(f"{md}-cand-list", lambda: rs.merge_duplicates([CAND], CUES), TypeError, "cand")
    add(f"{md}-cues-type", lambda: rs.merge_duplicates(CAND, None), TypeError, "cues")

    # chains and salience
    le = "link_edges"
    for what, v, exc in (("1d", EDGES.ravel(), ValueError), ("3d", EDGES[None], ValueError),
                         ("str", "edges", TypeError), ("None", None, TypeError),
                         ("complex", EDGES + 0j, TypeError), ("nan", _nan_at(EDGES), ValueError),
                         ("empty", np.zeros((0, 4), bool), ValueError)):
        add(f"{le}-edges-{what}", lambda v=v: rs.link_edges(v), exc, "edges")
    cs = "chain_salience"

    def cs_call(**kw):
        args = dict(chains=CHAINS, magnitude=MAG, orientation=ORIENT, range_m=RANGE, fx=50.0)
        args.update(kw)
        return rs.chain_salience(**args)

    add(f"{cs}-chains-type", lambda: cs_call(chains=EDGES), TypeError, "chains")
    add(f"{cs}-chains-None", lambda: cs_call(chains=None), TypeError, "chains")
    extend(scalar_cases(cs, "fx", lambda v: cs_call(fx=v)))
    for name, arr in (("magnitude", MAG), ("orientation", ORIENT), ("range_m", RANGE)):
        add(f"{cs}-{name}-smaller", lambda n=name, a=arr: cs_call(**{n: a[:8, :8]}),
            ValueError, name)
        add(f"{cs}-{name}-larger", lambda n=name: cs_call(**{n: np.ones((32, 32))}),
            ValueError, name)
        add(f"{cs}-{name}-nan-on-chain", lambda n=name, a=arr: cs_call(**{n: _nan_at(a, (4, 6))}),
            ValueError, name)
        add(f"{cs}-{name}-complex", lambda n=name, a=arr: cs_call(**{n: a + 1j}), TypeError, name)
        add(f"{cs}-{name}-1d", lambda n=name, a=arr: cs_call(**{n: a.ravel()}), ValueError, name)
    add(f"{cs}-range_m-zero", lambda: cs_call(range_m=np.zeros((16, 16))), ValueError, "range_m")

    # detectors
    for name, call in (
            ("constant_scale", lambda v: detectors.constant_scale(IMG, RANGE, fx=v, sigma=1.0)),
            ("variable_scale", lambda v: detectors.variable_scale(IMG, RANGE, fx=v,
                                                                  diameter=0.1)),
            ("lindeberg", lambda v: detectors.lindeberg(IMG, RANGE, fx=v)),
            ("classical", lambda v: detectors.classical(IMG, RANGE, fx=v))):
        extend(scalar_cases(name, "fx", call))
    extend(scalar_cases("constant_scale", "sigma",
                        lambda v: detectors.constant_scale(IMG, RANGE, fx=50.0, sigma=v)))
    add("constant_scale-bank-type", lambda: detectors.constant_scale(
        IMG, RANGE, fx=50.0, sigma=1.0, bank=(1, 2, 4)), TypeError, "bank")
    for name in ("diameter", "size_fraction"):
        extend(scalar_cases("variable_scale", name, lambda v, n=name: detectors.variable_scale(
            IMG, RANGE, fx=50.0, **{"diameter": 0.1, n: v})))
    add("variable_scale-range_m-all-nan", lambda: detectors.variable_scale(
        IMG, np.full((16, 16), np.nan), fx=50.0, diameter=0.1), ValueError, "range_m")
    add("variable_scale-range_m-shape", lambda: detectors.variable_scale(
        IMG, RANGE[:8], fx=50.0, diameter=0.1), ValueError, "range_m")
    add("variable_scale-range_m-zero", lambda: detectors.variable_scale(
        IMG, np.zeros((16, 16)), fx=50.0, diameter=0.1), ValueError, "range_m")
    add("variable_scale-bank-type", lambda: detectors.variable_scale(
        IMG, RANGE, fx=50.0, diameter=0.1, bank="b"), TypeError, "bank")
    add("lindeberg-image-nan", lambda: detectors.lindeberg(_nan_at(IMG), RANGE, fx=50.0),
        ValueError, "image")
    add("classical-operator-unknown", lambda: detectors.classical(IMG, RANGE, fx=50.0,
                                                                  operator="sobbel"),
        ValueError, "operator")
    add("classical-quantile-above-1", lambda: detectors.classical(IMG, RANGE, fx=50.0,
                                                                  quantile=1.5),
        ValueError, "quantile")
    add("classical-quantile-nan", lambda: detectors.classical(IMG, RANGE, fx=50.0,
                                                              quantile=math.nan),
        ValueError, "quantile")
    res = rs.detect_edges(IMG, 1.0)
    for what, v in (("list", [[True]]), ("None", None), ("float-map", np.zeros((16, 16))),
                    ("wrong-shape", np.zeros((8, 8), bool)), ("str", "edges"),
                    ("tuple", (EDGES, ORIENT))):
        add(f"check_output-result-{what}", lambda v=v: detectors.check_output(
            v, (16, 16), need_gradients=False), TypeError, "detector")
    add("check_output-result-bool-needs-gradients", lambda: detectors.check_output(
        EDGES, (16, 16), need_gradients=True), TypeError, "detector")
    add("check_output-result-EdgeResult-shape", lambda: detectors.check_output(
        res, (8, 8), need_gradients=True, name="my_detector"), TypeError, "my_detector")
    import dataclasses

    for field, value, exc in (("magnitude", np.full((16, 16), np.nan, np.float32), ValueError),
                              ("gx", np.full((16, 16), np.inf, np.float32), ValueError),
                              ("gy", np.full((16, 16), "x"), TypeError),
                              ("edges", np.zeros((16, 16), np.float32), TypeError)):
        bad = dataclasses.replace(res, **{field: value})
        add(f"check_output-result-{field}-{np.asarray(value).dtype}",
            lambda b=bad: detectors.check_output(b, (16, 16), need_gradients=True,
                                                 name="mine"), exc, field)

    # Files hardened elsewhere (edges.py, scale.py, lindeberg.py, baselines.py): a few
    # cases; those that fail today are xfail with the fix they need.
    # Cases that once failed here and are fixed in those files stay as plain cases.
    failing: dict[str, str] = {}

    def other(id_, fn, exc, match):
        add(id_, fn, exc, match, marks=_xfail(failing[id_]) if id_ in failing else ())

    for name, fn in (("canny", rs.canny), ("detect_edges", rs.detect_edges),
                     ("smooth", rs.smooth), ("gaussian_gradient", rs.gaussian_gradient),
                     ("lindeberg_scale", rs.lindeberg_scale),
                     ("gradient_magnitude", rs.gradient_magnitude),
                     ("baseline_edges", rs.baseline_edges)):
        for case in image_cases(name, "image", fn):
            other(*case)
    for name, fn in (("canny", rs.canny), ("smooth", rs.smooth),
                     ("gaussian_gradient", rs.gaussian_gradient)):
        for what, v in (("nan", math.nan), ("zero", 0.0), ("str", "1")):
            other(f"{name}-sigma-{what}", lambda fn=fn, v=v: fn(IMG, v),
                  TypeError if what == "str" else ValueError, "sigma")
    other("canny-thresholds-out-of-order", lambda: rs.canny(IMG, 1.0, 0.5, 0.1), ValueError,
          "threshold")
    other("scale_from_range-K-zero", lambda: rs.scale_from_range(RANGE, 0.0), ValueError, "K")
    other("scale_from_range-K-str", lambda: rs.scale_from_range(RANGE, "10"), TypeError, "K")
    for name, v, exc in (("sigma0", math.nan, ValueError), ("sigma0", "1", TypeError),
                         ("levels", 2, ValueError), ("levels", math.nan, ValueError),
                         ("ratio", 1.0, ValueError), ("ratio", None, TypeError)):
        other(f"ScaleBank-{name}-{v!r}", lambda n=name, v=v: rs.ScaleBank(**{n: v}), exc, name)

    # Issue 22: booleans that are not bools, images too small to match, and images whose
    # magnitude leaves float32's range (both ends) for their squared responses.
    for what, v in (("str-no", "no"), ("str-False", "False"), ("int", 1), ("None", None)):
        add(f"gaussian_gradient-normalized-{what}",
            lambda v=v: rs.gaussian_gradient(IMG, 1.0, normalized=v), TypeError, "normalized")
    for shape in ((1, 1), (2, 8), (8, 2)):
        tiny = np.zeros(shape, np.float32)
        add(f"{sm}-left-tiny-{shape[0]}x{shape[1]}",
            lambda t=tiny: rs.stereo_match(t, t, 1), ValueError, "left")
    for what, f in (("huge", 1e30), ("tiny", 1e-30)):
        add(f"detect_edges-image-magnitude-{what}",
            lambda f=f: rs.detect_edges(IMG * np.float32(f), 1.0), ValueError, "image")
        add(f"detect_corners-image-magnitude-{what}",
            lambda f=f: rs.detect_corners(IMG * np.float32(f), 1.0), ValueError, "image")
        add(f"{sm}-left-magnitude-{what}",
            lambda f=f: rs.stereo_match(LEFT * np.float32(f), RIGHT, 8), ValueError, "left")
        add(f"{sm}-right-magnitude-{what}",
            lambda f=f: rs.stereo_match(LEFT, RIGHT * np.float32(f), 8), ValueError, "right")

    # scene specs
    for name, integer in (("width", True), ("height_px", True), ("fx", False),
                          ("baseline", False), ("height", False)):
        extend(scalar_cases("RigSpec", name, lambda v, n=name: RigSpec(**{n: v}),
                            integer=integer))
    for what, v, exc in (("nan", math.nan, ValueError), ("str", "20", TypeError),
                         ("None", None, TypeError), ("above-90", 95.0, ValueError)):
        add(f"RigSpec-tilt_deg-{what}", lambda v=v: RigSpec(tilt_deg=v), exc, "tilt_deg")
    add("RigSpec-width-small", lambda: RigSpec(width=8), ValueError, "width")
    for name in ("sensor_sd", "range_sd", "blur_sigma"):
        extend(scalar_cases("NoiseSpec", name, lambda v, n=name: NoiseSpec(**{n: v}),
                            allow_zero=True))
    obj = dict(kind="ordnance", length=1.9, diameter=0.23, range_m=10.0, preset="small_bomb")
    for name in ("length", "diameter", "range_m"):
        extend(scalar_cases("ObjectSpec", name, lambda v, n=name: ObjectSpec(**{**obj, n: v})))
    for name in ("bearing_deg", "yaw_deg"):
        for what, v, exc in (("nan", math.nan, ValueError), ("inf", math.inf, ValueError),
                             ("str", "0", TypeError), ("None", None, TypeError)):
            add(f"ObjectSpec-{name}-{what}", lambda v=v, n=name: ObjectSpec(**{**obj, n: v}),
                exc, name)
    for what, v, exc in (("nan", math.nan, ValueError), ("above", 0.95, ValueError),
                         ("negative", -0.1, ValueError), ("str", "0", TypeError)):
        add(f"ObjectSpec-buried-{what}", lambda v=v: ObjectSpec(**{**obj, "buried": v}), exc,
            "buried")
    for what, v, exc in (("unknown", "bomb", ValueError), ("None", None, TypeError),
                         ("list", ["rock"], TypeError)):
        add(f"ObjectSpec-kind-{what}", lambda v=v: ObjectSpec(**{**obj, "kind": v}), exc,
            "kind")
    add("ObjectSpec-preset-type", lambda: ObjectSpec(**{**obj, "preset": 3}), TypeError,
        "preset")
    for what, v, exc in (("negative", -1, ValueError), ("fraction", 1.5, TypeError),
                         ("nan", math.nan, ValueError), ("str", "1", TypeError),
                         ("None", None, TypeError), ("bool", True, TypeError)):
        add(f"SceneSpec-seed-{what}", lambda v=v: SceneSpec("ordnance", v), exc, "seed")
        add(f"SceneSpec-rocks-{what}", lambda v=v: SceneSpec("ordnance", 0, rocks=v), exc,
            "rocks")
    for name in ("relief", "dot_radius", "warp"):
        for what, v, exc in (("nan", math.nan, ValueError), ("negative", -1.0, ValueError),
                             ("str", "1", TypeError), ("None", None, TypeError)):
            add(f"SceneSpec-{name}-{what}", lambda v=v, n=name: SceneSpec("ordnance", 0,
                                                                         **{n: v}), exc, name)
    for what, v, exc in (("empty", "", ValueError), ("None", None, TypeError),
                         ("int", 3, TypeError)):
        add(f"SceneSpec-family-{what}", lambda v=v: SceneSpec(v, 0), exc, "family")
    add("SceneSpec-texture-unknown", lambda: SceneSpec("ordnance", 0, texture="grass"),
        ValueError, "texture")
    add("SceneSpec-name-type", lambda: SceneSpec("ordnance", 0, name=7), TypeError, "name")
    add("SceneSpec-rig-dict", lambda: SceneSpec("ordnance", 0, rig={"fx": 1.0}), TypeError,
        "rig")
    add("SceneSpec-noise-None", lambda: SceneSpec("ordnance", 0, noise=None), TypeError,
        "noise")
    add("SceneSpec-objects-dicts", lambda: SceneSpec("ordnance", 0, objects=(obj,)),
        TypeError, "objects")
    add("SceneSpec-objects-list", lambda: SceneSpec("ordnance", 0, objects=[]), TypeError,
        "objects")
    good = SceneSpec("ordnance", 1).to_dict()
    for what, d, exc, match in (
            ("not-a-dict", "ordnance", TypeError, "data"),
            ("list", [good], TypeError, "data"),
            ("unknown-key", {**good, "colour": "red"}, TypeError, "colour"),
            ("missing-family", {k: v for k, v in good.items() if k != "family"}, TypeError,
             "family"),
            ("rig-None", {**good, "rig": None}, TypeError, "rig"),
            ("rig-list", {**good, "rig": [1, 2]}, TypeError, "rig"),
            ("rig-unknown-key", {**good, "rig": {"zoom": 2}}, TypeError, "zoom"),
            ("noise-str", {**good, "noise": "loud"}, TypeError, "noise"),
            ("objects-str", {**good, "objects": "bomb"}, TypeError, "objects"),
            ("objects-None", {**good, "objects": None}, TypeError, "objects"),
            ("object-junk", {**good, "objects": [{"kind": "rock"}]}, TypeError, "length"),
            ("object-not-dict", {**good, "objects": [3]}, TypeError, "objects"),
            ("seed-str", {**good, "seed": "1"}, TypeError, "seed"),
            ("rig-fx-nan", {**good, "rig": {"fx": math.nan}}, ValueError, "fx")):
        add(f"SceneSpec-from_dict-{what}", lambda d=d: SceneSpec.from_dict(d), exc, match)
    add("family_specs-name-unknown", lambda: family_specs("tabel1", 1), ValueError, "tabel1")
    add("family_specs-name-None", lambda: family_specs(None, 1), (TypeError, ValueError),
        "family")
    for what, v, exc, marks in (("zero", 0, ValueError, ()), ("negative", -2, ValueError, ()),
                                ("fraction", 1.5, TypeError, ()),
                                ("str", "2", (TypeError, ValueError), ()),
                                ("nan", math.nan, ValueError, ()),
                                ("bool", True, TypeError, ())):
        add(f"family_specs-count-{what}", lambda v=v: family_specs("ordnance", v), exc,
            "count", marks=marks)
    for what, v, exc, marks in (("negative", -1, ValueError, ()),
                                ("fraction", 0.5, TypeError, ()),
                                ("None", None, (TypeError, ValueError), ()),
                                ("str", "x", (TypeError, ValueError), ())):
        add(f"family_specs-seed-{what}", lambda v=v: family_specs("ordnance", 1, v), exc,
            "seed", marks=marks)
    return c


@pytest.mark.parametrize(("call", "exc", "match"), _error_cases())
def test_bad_input_is_a_clear_error(call, exc, match):
    with pytest.raises(exc, match=match) as info:
        call()
    assert isinstance(info.value, ValueError | TypeError)
    assert "\n" not in str(info.value)


# --- degenerate but valid inputs --------------------------------------------------------

def _finite(*arrays):
    return all(np.isfinite(np.asarray(a, dtype=np.float64)).all() for a in arrays)


def _degenerate_cases():
    const = np.full((16, 32), 0.5, np.float32)

    def stereo_constant():
        d = rs.stereo_match(const, const, 8)
        assert d.values.shape == d.valid.shape == (16, 32)
        assert not d.valid.any() and np.isnan(d.values).all()  # documented: NaN off valid
        assert d.coverage == 0.0 and math.isfinite(d.noise)

    def stereo_minimal():
        d = rs.stereo_match(LEFT[:3, :5], RIGHT[:3, :5], 1, window=3)
        assert d.values.shape == (3, 5)
        assert np.array_equal(np.isfinite(d.values), d.valid)

    def metrics_all_invalid():
        # Nothing evaluated: the rates are NaN like the errors, not 0 ("nothing wrong").
        m = rs.stereo_metrics(np.full((4, 4), np.nan), np.ones((4, 4)), np.ones((4, 4), bool))
        assert m.coverage == 0.0 and math.isnan(m.mae)
        assert math.isnan(m.bad1) and math.isnan(m.bad2)  # documented

    def metrics_no_truth():
        m = rs.stereo_metrics(np.ones((4, 4)), np.ones((4, 4)), np.zeros((4, 4), bool))
        assert math.isnan(m.coverage) and math.isnan(m.bad1) and math.isnan(m.bad2)

    def range_all_invalid():
        r = rs.range_from_disparity(np.zeros((16, 16)), RIG)
        assert r.shape == (16, 16) and np.isnan(r).all()  # documented: invalid gives NaN

    def fill_one_pixel():
        v = np.full((5, 7), np.nan)
        v[2, 3] = 4.0
        for method in rs.FILL_METHODS:
            out = rs.fill_holes(v, method=method)
            assert out.shape == (5, 7) and _finite(out), method
            assert np.allclose(out, 4.0, atol=1e-3), method

    def fill_single_pixel_image():
        for method in rs.FILL_METHODS:
            assert rs.fill_holes(np.array([[3.0]]), method=method).tolist() == [[3.0]]

    def fill_one_row():
        v = np.array([[np.nan, 2.0, np.nan, np.nan, 6.0]])
        for method in rs.FILL_METHODS:
            out = rs.fill_holes(v, method=method)
            assert out.shape == (1, 5) and _finite(out), method

    def holes_extremes():
        assert rs.make_holes((4, 4), "dropout", 0.0).all()
        assert not rs.make_holes((4, 4), "dropout", 1.0).any()
        assert rs.make_holes((1, 1), "margin", 1.0).shape == (1, 1)
        flat = rs.make_holes((16, 16), "occlusion", 0.25, range_m=RANGE)  # no step: blobs
        assert flat.shape == (16, 16) and 0 < (~flat).sum() < 256

    def holes_texture_constant():
        v = rs.make_holes((16, 16), "texture", 0.25, image=np.zeros((16, 16)))
        assert (~v).sum() == 64

    def foerstner_constant():
        f = rs.foerstner(np.full((8, 8), 0.3), 1.0)
        assert f.w.shape == f.q.shape == (8, 8) and not f.w.any() and not f.q.any()

    def foerstner_one_pixel():
        f = rs.foerstner(np.ones((1, 1)), 2.0)
        assert f.w.shape == (1, 1) and _finite(f.w, f.q)

    def corners_constant():
        c = rs.detect_corners(np.zeros((8, 8)), 1.0)
        assert len(c) == 0 and c.xy.shape == (0, 2)

    def corners_map_of_scales():
        c = rs.detect_corners(IMG, np.full((16, 16), 1.7))
        assert _finite(c.w, c.q) and c.xy.shape == (len(c), 2)

    def ordnance_no_edges():
        cand = rs.find_ordnance(np.zeros((16, 16), bool), ORIENT, RANGE, 50.0, cues=CUES)
        assert len(cand) == 0 and cand.centre.shape == (0, 2)

    def ordnance_one_pixel():
        cand = rs.find_ordnance(np.ones((1, 1), bool), np.zeros((1, 1)), np.ones((1, 1)),
                                50.0, cues=CUES)
        assert len(cand) == 0

    def segments_empty():
        s = rs.extract_segments(np.zeros((4, 4), bool), np.zeros((4, 4)))
        assert len(s) == 0 and s.centre.shape == (0, 2)
        assert len(rs.merge_collinear(s)) == 0

    def segments_nan_off_edges():
        # orientation is only read on edge pixels: NaN elsewhere is fine
        o = np.where(EDGES, ORIENT, np.nan)
        s = rs.extract_segments(EDGES, o, MAG)
        ref = rs.extract_segments(EDGES, ORIENT, MAG)
        assert len(s) == len(ref) > 0 and np.array_equal(s.centre, ref.centre)

    def chains_empty():
        ch = rs.link_edges(np.zeros((3, 3), bool))
        assert len(ch) == 0
        s = rs.chain_salience(ch, np.ones((3, 3)), np.ones((3, 3)), np.ones((3, 3)), 10.0)
        assert len(s) == 0

    def salience_one_pixel():
        e = np.ones((1, 1), bool)
        s = rs.chain_salience(rs.link_edges(e), np.ones((1, 1)), np.zeros((1, 1)),
                              np.full((1, 1), 5.0), 10.0)
        assert s.length_px.tolist() == [1.0] and s.length_m.tolist() == [0.5]
        assert np.isnan(s.curvature_m).all()  # documented: fewer than 3 pixels

    def merge_empty():
        assert len(rs.merge_duplicates(Candidates(), CUES)) == 0

    def detectors_constant():
        for fn, kw in ((detectors.constant_scale, {"sigma": 1.0}),
                       (detectors.variable_scale, {"diameter": 0.1})):
            r = fn(np.full((16, 16), 0.5, np.float32), RANGE, fx=50.0, **kw)
            assert not r.edges.any() and _finite(r.magnitude, r.gx, r.gy)

    def detectors_nan_range_is_invalid_not_nan():
        # Holes left in the range are smoothed at the largest scale, never a NaN scale.
        r = detectors.variable_scale(IMG, _nan_at(RANGE), fx=50.0, diameter=0.1)
        assert _finite(r.magnitude, r.gx, r.gy) and np.isfinite(r.sigma).all()

    def scale_nan_range_is_invalid():
        # DESIGN section 7: NaN range is an invalid pixel (largest scale), not an error.
        m = rs.scale_from_range(_nan_at(RANGE), 10.0)
        assert np.isfinite(m.sigma).all() and not m.valid[np.isnan(_nan_at(RANGE))].any()
        assert (m.sigma[~m.valid] == m.sigma.max()).all()

    def detectors_single_range():
        r = detectors.variable_scale(IMG, np.full((16, 16), 7.0), fx=50.0, diameter=0.1)
        assert r.edges.shape == (16, 16) and _finite(r.magnitude)

    return [pytest.param(f, id=f"degenerate-{f.__name__}") for f in (
        stereo_constant, stereo_minimal, metrics_all_invalid, metrics_no_truth,
        range_all_invalid, fill_one_pixel, fill_single_pixel_image, fill_one_row,
        holes_extremes, holes_texture_constant, foerstner_constant, foerstner_one_pixel,
        corners_constant, corners_map_of_scales, ordnance_no_edges, ordnance_one_pixel,
        segments_empty, segments_nan_off_edges, chains_empty, salience_one_pixel,
        merge_empty, detectors_constant, detectors_single_range,
        scale_nan_range_is_invalid, detectors_nan_range_is_invalid_not_nan)]


@pytest.mark.parametrize("check", _degenerate_cases())
def test_degenerate_input_gives_a_finite_documented_result(check):
    check()


# --- views: non-contiguous, transposed, Fortran order ----------------------------------

def _views(a):
    """(name, view) pairs: each equals ``a`` but is not a C-contiguous array."""
    big = np.zeros((a.shape[0] * 2, a.shape[1] * 3), a.dtype)
    big[::2, ::3] = a
    return [("strided", big[::2, ::3]), ("fortran", np.asfortranarray(a)),
            ("transposed-twice", np.ascontiguousarray(a.T).T)]


def _same(x, y):
    if hasattr(x, "__dataclass_fields__"):
        return all(_same(getattr(x, f), getattr(y, f)) for f in x.__dataclass_fields__)
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, tuple):
        return all(_same(a, b) for a, b in zip(x, y, strict=True))
    if x is None or y is None:
        return x is y
    a, b = np.asarray(x), np.asarray(y)
    if a.dtype.kind == "f":
        # Vectorised float kernels may round the last bit differently with the buffer's
        # alignment (1 ulp seen in one pixel of a gradient magnitude); edges, labels and
        # positions must match exactly.
        return a.shape == b.shape and np.allclose(a, b, rtol=1e-6, atol=1e-9, equal_nan=True)
    return np.array_equal(a, b)


def _view_cases():
    holey = _nan_at(RANGE * np.linspace(1, 2, 16))
    grad = np.add.outer(np.arange(16.0), np.arange(16.0)) / 30
    img2 = grad + 0.1 * IMG
    seg_img = np.zeros((32, 48))
    seg_img[10:20, 8:40] = 1
    seg_res = rs.detect_edges(seg_img, 1.0)
    funcs = {
        "stereo_match": (lambda l_, r_: rs.stereo_match(l_, r_, 6), (LEFT, RIGHT)),
        "stereo_metrics": (lambda d, g: rs.stereo_metrics(d, g, np.isfinite(g)),
                           (_nan_at(DISP), DISP + 0.5 * IMG)),
        "range_from_disparity": (lambda d: rs.range_from_disparity(d, RIG), (DISP + IMG,)),
        "disparity_from_range": (lambda r: rs.disparity_from_range(r, RIG), (RANGE + IMG,)),
        "fill_holes": (lambda v: rs.fill_holes(v), (holey,)),
        "fill_holes-diffusion": (lambda v: rs.fill_holes(v, method="diffusion"), (holey,)),
        "make_holes-texture": (lambda i: rs.make_holes((16, 16), "texture", 0.3, image=i),
                               (IMG,)),
        "foerstner": (lambda i: rs.foerstner(i, 1.0), (img2,)),
        "foerstner-map": (lambda i, s: rs.foerstner(i, s), (img2, 1 + IMG)),
        "detect_corners": (lambda i: rs.detect_corners(i, 1.0), (img2,)),
        "link_edges": (rs.link_edges, (seg_res.edges,)),
        "extract_segments": (rs.extract_segments, (seg_res.edges, seg_res.orientation,
                                                   seg_res.magnitude)),
        "find_ordnance": (lambda e, o, r: rs.find_ordnance(e, o, r, 200.0, cues=CUES),
                          (seg_res.edges, seg_res.orientation, np.full((32, 48), 2.0))),
        "chain_salience": (lambda m, o, r: rs.chain_salience(rs.link_edges(seg_res.edges),
                                                             m, o, r, 50.0),
                           (seg_res.magnitude, seg_res.orientation, np.full((32, 48), 3.0))),
        "constant_scale": (lambda i, r: detectors.constant_scale(i, r, fx=50.0, sigma=1.5),
                           (img2, RANGE)),
        "variable_scale": (lambda i, r: detectors.variable_scale(i, r, fx=50.0, diameter=0.2),
                           (img2, RANGE * (1 + IMG))),
    }
    cases = []
    for name, (fn, args) in funcs.items():
        for view in ("strided", "fortran", "transposed-twice"):
            cases.append(pytest.param(fn, args, view, id=f"view-{name}-{view}"))
    # A transposed image is a new image: its result is the transpose of the original's.
    cases.append(pytest.param(None, None, "transpose", id="view-foerstner-transpose"))
    return cases


@pytest.mark.parametrize(("fn", "args", "view"), _view_cases())
def test_views_give_the_result_of_a_contiguous_copy(fn, args, view):
    if view == "transpose":
        img = np.add.outer(np.arange(12.0), np.arange(9.0) ** 1.5) / 30 + 0.05 * IMG[:12, :9]
        f, ft = rs.foerstner(img, 1.0), rs.foerstner(img.T, 1.0)
        np.testing.assert_allclose(ft.w, f.w.T, rtol=1e-4, atol=1e-7)
        return
    ref = fn(*[np.ascontiguousarray(a) for a in args])
    views = [dict(_views(np.asarray(a)))[view] for a in args]
    assert not any(v.flags.c_contiguous for v in views if v.ndim == 2 and min(v.shape) > 1)
    assert _same(fn(*views), ref)


# --- the command line -------------------------------------------------------------------

def _cli(argv, capsys):
    from harness.cli import main

    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    return code, err


def _cli_cases():
    cases = [
        ("run-unknown-experiment", ["run", "no-such-experiment"], 2, "no-such-experiment", ()),
        ("run-seeds-reversed", ["run", "table1", "--seeds", "5-2"], 2, "seeds", ()),
        ("run-seeds-junk", ["run", "table1", "--seeds", "x"], 2, "seeds", ()),
        ("run-seeds-empty", ["run", "table1", "--seeds", ""], 2, "seeds", ()),
        ("run-seeds-negative", ["run", "table1", "--seeds", "-1"], 2, "seeds", ()),
        ("run-workers-zero", ["run", "table1", "--workers", "0", "--out", "{tmp}/w0"], 2,
         "workers", ()),
        ("run-workers-negative", ["run", "table1", "--workers", "-3", "--out", "{tmp}/w3"], 2,
         "workers", ()),
        ("run-out-empty", ["run", "table1", "--out", ""], 2, "out", ()),
        ("run-out-file", ["run", "table1", "--out", "{tmp}/afile"], 2, "out", ()),
        ("run-dask-unreachable", ["run", "table1", "--dask", "tcp://127.0.0.1:1", "--out",
                                  "{tmp}/dask", "--cache", "{tmp}/cache"], 2, "Dask", ()),
        ("run-toml-bad-value", ["run", "{tmp}/bad.toml", "--out", "{tmp}/toml"], 2, "count",
         ()),
        ("run-toml-missing", ["run", "{tmp}/missing.toml"], 2, "missing", ()),
        ("run-toml-junk", ["run", "{tmp}/junk.toml", "--out", "{tmp}/junk"], 2, "junk", ()),
        ("report-missing-folder", ["report", "{tmp}/nope"], 2, "nope", ()),
        ("report-truncated-results", ["report", "{tmp}/trunc"], 2, "results.csv", ()),
        ("report-manifest-list", ["report", "{tmp}/listman"], 2, "manifest", ()),
        ("report-file-not-folder", ["report", "{tmp}/afile"], 2, "afile", ()),
        ("check-baseline-list", ["check", "{tmp}/trunc", "--baseline", "{tmp}/b_list.json"],
         2, "baseline", ()),
        ("check-baseline-empty-metrics", ["check", "{tmp}/trunc", "--baseline",
                                          "{tmp}/b_empty.json"], 2, "baseline", ()),
        ("check-baseline-nan-tolerance", ["check", "{tmp}/trunc", "--baseline",
                                          "{tmp}/b_nan.json"], 2, "baseline", ()),
        ("check-baseline-missing", ["check", "{tmp}/trunc", "--baseline", "{tmp}/none.json"],
         2, "baseline", ()),
        ("check-baseline-junk", ["check", "{tmp}/trunc", "--baseline", "{tmp}/junk.toml"],
         2, "baseline", ()),
        ("check-write-bad-tolerance", ["check", "{tmp}/trunc", "--baseline", "{tmp}/o.json",
                                       "--write", "--tolerance", "{not json"], 2,
         "tolerance", ()),
        ("compare-missing-run", ["compare", "{tmp}/nope", "{tmp}/nope2"], 2, "nope", ()),
        ("compare-unknown-method", ["compare", "{tmp}/runA:nomethod", "{tmp}/runA"], 2,
         "nomethod", ()),
        ("compare-different-scenes", ["compare", "{tmp}/runA", "{tmp}/runB"], 2, "scene", ()),
        ("compare-alpha-nan", ["compare", "{tmp}/runA", "{tmp}/runA", "--alpha", "nan"], 2,
         "alpha", ()),
        ("compare-resamples-zero", ["compare", "{tmp}/runA", "{tmp}/runA", "--resamples",
                                    "0"], 2, "resamples", ()),
        ("cache-verify-empty-folder", ["cache", "verify", "--cache", "{tmp}/emptycache"], 0,
         None, ()),
        ("render-unknown-family", ["render", "tabel1", "--count", "1", "--out",
                                   "{tmp}/r"], 2, "tabel1", ()),
        ("render-count-zero", ["render", "ordnance", "--count", "0", "--out", "{tmp}/r0"], 2,
         "count", ()),
        ("render-out-empty", ["render", "ordnance", "--count", "1", "--out", ""], 2, "out",
         ()),
        ("render-out-file", ["render", "ordnance", "--count", "1", "--out", "{tmp}/afile"], 2,
         "out", ()),
        # issue 22: text encodings, a metric typo, documented bounds, bad caches
        ("run-toml-bom", ["run", "{tmp}/bom.toml", "--out", "{tmp}/bom"], 2,
         "bom.toml: [scenes].count: must be an integer from 1", ()),
        ("run-toml-not-utf8", ["run", "{tmp}/latin1.toml", "--out", "{tmp}/l1"], 2,
         "latin1.toml: not UTF-8", ()),
        ("run-metrics-typo", ["run", "{tmp}/typo.toml", "--out", "{tmp}/typo"], 2,
         "did you mean 'false_negatives'", ()),
        ("run-count-huge", ["run", "{tmp}/huge.toml", "--out", "{tmp}/huge"], 2, "count", ()),
        ("run-seeds-huge", ["run", "table1", "--seeds", "0-99999", "--out", "{tmp}/s"], 2,
         "seeds", ()),
        ("run-seeds-too-many-frames", ["run", "table1", "--seeds", "0-2000", "--out",
                                       "{tmp}/s2"], 2, "frames", ()),
        ("run-seed-huge", ["run", "table1", "--seed", str(2**40), "--out", "{tmp}/s3"], 2,
         "seed", ()),
        ("run-max-disparity-huge", ["run", "{tmp}/disp.toml", "--out", "{tmp}/disp"], 2,
         "max_disparity", ()),
        ("run-cache-file", ["run", "table1-ci", "--cache", "{tmp}/afile", "--out", "{tmp}/c"],
         2, "is a file", ()),
        ("render-cache-file", ["render", "ordnance", "--count", "1", "--cache", "{tmp}/afile",
                               "--out", "{tmp}/rc"], 2, "is a file", ()),
        ("render-count-huge", ["render", "ordnance", "--count", "10000000", "--out",
                               "{tmp}/rh"], 2, "count", ()),
        ("cache-verify-file", ["cache", "verify", "--cache", "{tmp}/afile"], 2, "is a file",
         ()),
        ("cache-info-file", ["cache", "info", "--cache", "{tmp}/afile"], 2, "is a file", ()),
        ("cache-verify-run-missing", ["cache", "verify", "--cache", "{tmp}/emptycache",
                                      "--run", "{tmp}/nope"], 2, "nope", ()),
        ("compare-resamples-huge", ["compare", "{tmp}/runA", "{tmp}/runA", "--resamples",
                                    "1000000000"], 2, "resamples", ()),
        ("report-manifest-not-utf8", ["report", "{tmp}/badutf"], 2, "manifest.json", ()),
        ("run-time-limit-zero", ["run", "table1-ci", "--time-limit", "0", "--out", "{tmp}/t0"],
         2, "time-limit", ()),
        ("run-time-limit-nan", ["run", "table1-ci", "--time-limit", "nan", "--out",
                                "{tmp}/tn"], 2, "time-limit", ()),
        ("run-time-limit-huge", ["run", "table1-ci", "--time-limit", "1e9", "--out",
                                 "{tmp}/th"], 2, "time-limit", ()),
        ("tune-cache-file", ["tune", "table1-ci", "--grid", "{tmp}/afile", "--seeds", "1000",
                             "--cache", "{tmp}/afile"], 2, "is a file", ()),
        ("compare-allow-partial-still-validates", ["compare", "{tmp}/runA:nomethod",
                                                   "{tmp}/runA", "--allow-partial"], 2,
         "nomethod", ()),
        ("report-manifest-bom", ["report", "{tmp}/bomman"], 2, "results.csv", ()),
    ]
    usage = ()  # argparse's own errors: one line too (harness.cli._Parser)
    for id_, argv, match in (
            ("run-workers-not-int", ["run", "table1", "--workers", "x"], "workers"),
            ("render-count-not-int", ["render", "ordnance", "--count", "x"], "count"),
            ("compare-alpha-not-float", ["compare", "a", "b", "--alpha", "x"], "alpha"),
            ("cache-unknown-action", ["cache", "frob"], "frob"),
            ("unknown-command", ["bogus"], "bogus"),
            ("run-no-experiment", ["run"], "experiment")):
        cases.append((id_, argv, 2, match, usage))
    return [pytest.param(argv, code, match, id=f"cli-{id_}", marks=marks)
            for id_, argv, code, match, marks in cases]


@pytest.fixture
def cli_tmp(tmp_path, monkeypatch):
    """Fixture files: a plain file, a truncated results.csv, a list manifest, baselines."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    import re
    from pathlib import Path

    import harness

    ci = (Path(harness.__file__).parent / "experiments" / "table1-ci.toml").read_text()
    (tmp_path / "bad.toml").write_text(re.sub(r"(?m)^count = .*$", "count = -4", ci))
    (tmp_path / "junk.toml").write_text("this is [[ not toml\n")
    bad = re.sub(r"(?m)^count = .*$", "count = -4", ci)
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + bad.encode())  # BOM: accepted
    (tmp_path / "latin1.toml").write_bytes("# caf\xe9\n".encode("latin-1") + ci.encode())
    shipped = Path(harness.__file__).parent / "experiments"
    for name, extra in (("typo", '[metrics]\nfalse_negative = "higher"\n'),
                        ("huge", "[scenes]\ncount = 10000000\n"),
                        ("disp", "[pipeline]\nmax_disparity = 100000\n")):
        (tmp_path / f"{name}.toml").write_text(
            f'include = "table1-ci.toml"\nname = "{name}"\n{extra}')
    (tmp_path / "table1-ci.toml").write_text((shipped / "table1-ci.toml").read_text())
    (tmp_path / "table1.toml").write_text((shipped / "table1.toml").read_text())
    badutf = tmp_path / "badutf"
    badutf.mkdir()
    (badutf / "manifest.json").write_bytes(b'{"kind": "recognition", "x": "\xff"}')
    (badutf / "results.csv").write_text("a,b\n1,2\n")
    bomman = tmp_path / "bomman"  # a BOM before a manifest is read past; its results are not
    bomman.mkdir()
    (bomman / "manifest.json").write_bytes(b"\xef\xbb\xbf" + json.dumps(
        {"kind": "recognition", "experiment": "t"}).encode())
    (bomman / "results.csv").write_text('method,frame\n"unterminated,0')
    trunc = tmp_path / "trunc"
    trunc.mkdir()
    (trunc / "manifest.json").write_text(json.dumps({"kind": "table1", "name": "t"}))
    (trunc / "results.csv").write_text('method,frame,tp\n"unterminated,0')
    lm = tmp_path / "listman"
    lm.mkdir()
    (lm / "manifest.json").write_text("[1, 2]")
    (lm / "results.csv").write_text("a,b\n1,2\n")
    (tmp_path / "b_list.json").write_text("[]")
    (tmp_path / "b_empty.json").write_text(json.dumps({"metrics": {}}))
    (tmp_path / "b_nan.json").write_text(
        '{"experiment": "table1", "seed": 0, "frame_seeds": [0], "frames": 1, "objects": 1, '
        '"failures": 0, "tolerance": {"false_negatives": NaN}, "metrics": {"m": '
        '{"false_negatives": 0}}}')
    (tmp_path / "emptycache").mkdir()
    ra = tmp_path / "runA"
    ra.mkdir()
    (ra / "manifest.json").write_text(json.dumps({"kind": "recognition", "name": "a",
                                                  "methods": ["x"]}))
    (ra / "results.csv").write_text(  # agrees with the per-item tables below
        "seed,scene_hash,method,objects,false_negatives,false_positives\n"
        "0,abc,x,1,0,0\n0,abd,x,1,1,0\n")
    (ra / "outcomes.csv").write_text(
        "experiment,seed,scene,scene_hash,frame_seed,method,object_id,range_m,yaw_deg,"
        "los_angle_deg,hit,candidate\n"
        "t,0,s/00,abc,1,x,o1,10.0,0.0,0.0,True,0\nt,0,s/01,abd,2,x,o1,12.0,0.0,0.0,False,\n")
    (ra / "false_positives.csv").write_text(
        "experiment,seed,scene,scene_hash,frame_seed,method,candidate,x,y,range_m\n")
    rb = tmp_path / "runB"  # runA's method on other scenes
    rb.mkdir()
    for f in ("manifest.json", "false_positives.csv"):
        (rb / f).write_text((ra / f).read_text())
    for f in ("results.csv", "outcomes.csv"):
        (rb / f).write_text((ra / f).read_text().replace("abc", "zzz"))
    return tmp_path


@pytest.mark.parametrize(("argv", "code", "match"), _cli_cases())
def test_cli_bad_input_is_one_line_on_stderr(argv, code, match, cli_tmp, capsys):
    argv = [a.replace("{tmp}", str(cli_tmp)) for a in argv]
    got, err = _cli(argv, capsys)
    assert "Traceback" not in err
    assert got == code, err
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err
        assert match.lower() in err.lower(), err
