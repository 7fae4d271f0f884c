"""Rendered frames against analytic geometry, and the properties the experiments rely on."""

import itertools
import math

import cv2
import numpy as np
import pytest

import scenes.render as render_mod
from scenes import NoiseSpec, ObjectSpec, RigSpec, SceneSpec, family_specs, frame_cache
from scenes.families import TABLE1_PRESET
from scenes.meshes import ORDNANCE_PRESETS
from scenes.render import render
from scenes.rig import build_rig

QUIET = NoiseSpec(0.0, 0.0, 0.0)
BOMB = ORDNANCE_PRESETS[TABLE1_PRESET]


def _bomb(range_m, yaw=90.0, bearing=0.0):
    return ObjectSpec("ordnance", BOMB.length, BOMB.diameter, range_m, bearing, yaw,
                      TABLE1_PRESET)


@pytest.fixture(scope="module")
def flat_frame():
    return render(SceneSpec("ordnance", 11, noise=QUIET, relief=0.0, clutter=0.0,
                            objects=(_bomb(6.0), _bomb(18.0, yaw=80, bearing=-8))))


def test_flat_ground_depth_is_analytic(flat_frame):
    rig = build_rig(RigSpec())
    cam = rig.camera
    u, v = np.meshgrid(np.arange(cam.width) - cam.cx, np.arange(cam.height) - cam.cy)
    rays = np.stack([u / cam.fx, v / cam.fy, np.ones_like(u, dtype=float)], -1)
    world_dz = rays @ rig.left_pose[:3, :3].T  # ray directions in the world, per unit Z
    z_true = -rig.left_pose[2, 3] / world_dz[..., 2]
    ground = flat_frame.instance == 1
    assert ground.mean() > 0.9
    # Up to 40 m, past the study's ranges: the 24-bit depth buffer with znear = 0.5 m
    # resolves Z**2 / (znear * 2**24), 0.2 mm at 40 m but 5 mm at 200 m.
    ground &= z_true < 40.0
    err = np.abs(flat_frame.depth[ground] - z_true[ground])
    assert err.max() < 1e-3, err.max()
    np.testing.assert_allclose(flat_frame.range, flat_frame.depth * cam.ray_norm(), rtol=1e-6)


def test_disparity_warps_right_onto_left(flat_frame):
    f = flat_frame
    h, w = f.left.shape
    cols = (np.arange(w)[None, :] - np.nan_to_num(f.disparity)).astype(np.float32)
    rows = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, 1)
    warped = cv2.remap(f.right, cols, rows, cv2.INTER_LINEAR)
    shifted = cv2.remap(f.right, cols - 2, rows, cv2.INTER_LINEAR)
    ok = f.valid.copy()
    ok[:, :150] = False
    err = np.abs(warped - f.left)[ok]
    wrong = np.abs(shifted - f.left)[ok]
    # Far below the default sensor noise (0.004) and the image's own contrast.
    assert np.median(err) < 0.004, np.median(err)
    assert np.median(err) < 0.25 * np.median(wrong)
    assert f.valid.mean() > 0.85


def test_ordnance_axis_lands_on_mask_and_width_is_fx_d_over_r(flat_frame):
    f = flat_frame
    for rec in f.records:
        mask = f.mask(rec["id"])
        (u0, v0), (u1, v1) = rec["axis_px"]
        for t in (0.1, 0.3, 0.5, 0.7, 0.9):  # points along the axis, short of the tips
            u, v = u0 + t * (u1 - u0), v0 + t * (v1 - v0)
            assert mask[round(v) - 1:round(v) + 2,
                        round(u) - 1:round(u) + 2].any(), (rec["range_m"], t)
        # Apparent width across the axis at mid-body.
        um, vm = (u0 + u1) / 2, (v0 + v1) / 2
        axis = np.array([u1 - u0, v1 - v0]) / math.hypot(u1 - u0, v1 - v0)
        normal = np.array([-axis[1], axis[0]])
        s = np.arange(-80, 80, 0.25)
        pts = np.array([um, vm])[None] + s[:, None] * normal
        inside = mask[np.clip(np.round(pts[:, 1]).astype(int), 0, mask.shape[0] - 1),
                      np.clip(np.round(pts[:, 0]).astype(int), 0, mask.shape[1] - 1)]
        width = inside.sum() * 0.25
        expect = f.rig["fx"] * rec["diameter"] / rec["range_m"]
        assert abs(width - expect) <= 0.15 * expect, (rec["range_m"], width, expect)


def test_same_spec_same_bytes_and_seeds_differ():
    spec = family_specs("table1", 1, seed=5)[0]
    a, b = render(spec), render(spec)
    for k in a.arrays:
        assert a.arrays[k].tobytes() == b.arrays[k].tobytes(), k
    assert a.records == b.records
    other = render(family_specs("table1", 1, seed=6)[0])
    assert not np.array_equal(a.left, other.left)


def test_cache_returns_saved_frame_without_rendering(tmp_path):
    spec = family_specs("dotplane", 1, seed=2)[0]
    cache = frame_cache(tmp_path)
    before = render_mod.RENDER_COUNT
    first = cache.get(spec)
    assert render_mod.RENDER_COUNT == before + 1
    again = cache.get(spec)
    assert render_mod.RENDER_COUNT == before + 1
    for k in first.arrays:
        np.testing.assert_array_equal(first.arrays[k], again.arrays[k])
    assert spec in cache


def test_noise_sd_follows_one_over_range():
    base = SceneSpec("dotplane", 3, texture="dots", warp=0.0, noise=QUIET)
    k = 0.04
    clean = render(base)
    noisy = render(SceneSpec("dotplane", 3, texture="dots", warp=0.0,
                             noise=NoiseSpec(0.0, k, 0.0)))
    diff = (noisy.left - clean.left).astype(np.float64)
    r = clean.range
    ok = np.isfinite(r) & (clean.left > 0.15) & (clean.left < 0.85)  # away from clipping
    bands = np.quantile(r[ok], np.linspace(0, 1, 6))
    for lo, hi in itertools.pairwise(bands):
        sel = ok & (r >= lo) & (r < hi)
        measured = diff[sel].std()
        expected = np.sqrt(np.mean((k / r[sel]) ** 2))
        assert abs(measured - expected) <= 0.10 * expected, (lo, hi, measured, expected)


def test_dotplane_has_albedo_edges_on_dot_boundaries():
    f = render(family_specs("dotplane", 1, seed=1)[0])
    assert f.edges_albedo.sum() > 10000
    labels = f.left_rgb[..., 0] < 128  # dots are dark
    near = cv2.dilate(labels.astype(np.uint8), np.ones((3, 3))) > 0
    assert near[f.edges_albedo].mean() > 0.9


@pytest.mark.parametrize(("make", "match"), [
    (lambda: RigSpec(tilt_deg=-30.0), "ground is not in view"),
    (lambda: RigSpec(baseline=0.0), "baseline"),
    (lambda: ObjectSpec("ordnance", -1.0, 0.2, 5.0), "length"),
    (lambda: ObjectSpec("ordnance", 1.0, 0.2, 5.0, buried=2.0), "buried"),
    (lambda: ObjectSpec("tank", 1.0, 0.2, 5.0), "kind"),
    (lambda: render(SceneSpec("ordnance", 1, objects=(_bomb(10.0, bearing=80.0),))),
     "outside the view"),
    (lambda: render(SceneSpec("ordnance", 1, objects=(_bomb(1.0),))), "closer than"),
    (lambda: family_specs("tabel1"), "did you mean 'table1'"),
    (lambda: SceneSpec("ordnance", -3), "seed"),
])
def test_bad_input(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_every_frame_is_sunlit(frame_cache_root):
    # Half the frames were once lit by the sky alone (the sun's pose was a reflection):
    # their ground rendered at a third of the brightness their sun would give. Flat
    # ground's brightness over the irradiance its sun and sky give it must agree across
    # frames to within the albedo field's and the shading model's spread (28 % seen).
    cache = frame_cache(frame_cache_root)
    ratios = []
    for spec in family_specs("table1", 6, seed=0):  # the table1-ci frames
        f = cache.get(spec)
        ground = (f.instance == render_mod.TERRAIN_ID) & (f.range < 20)
        up = -render_mod.sun_direction(spec)[2]
        irradiance = (render_mod.SUN_INTENSITY * up + render_mod.SKY_INTENSITY
                      + render_mod.AMBIENT_RGB[0])
        ratios.append(float(np.median(f.left[ground])) / irradiance)
    # A frame lit by the sky alone would sit at 1.4 / 3.6 of its predicted brightness.
    assert max(ratios) / min(ratios) < 1.5, ratios
