"""The named steps of scenes.render and the rig's ground geometry, each against an
independent computation (brute force, the library it replaces, or an analytic value)."""

import dataclasses
import math

import numpy as np
import pytest
import trimesh
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import ndimage as ndi

import scenes.render as R
from scenes import NoiseSpec, ObjectSpec, RigSpec, SceneSpec, family_specs
from scenes.families import TABLE1_PRESET
from scenes.meshes import (
    ORDNANCE_PRESETS,
    Heightfield,
    ordnance_mesh,
    rock_mesh,
    stick_mesh,
    terrain_mesh,
    vertex_normals,
)
from scenes.rig import build_rig
from scenes.spec import RenderSpec, substream

SMALL_RIG = RigSpec(width=200, height_px=150, fx=190.0)
BOMB = ORDNANCE_PRESETS[TABLE1_PRESET]


def _steps(spec):
    """Run render's steps one by one; return the rig, the GL views and the arrays."""
    rig = build_rig(spec.rig)
    relief = R._relief(spec)
    placed, clutter = R._place_objects(spec, rig, relief)
    stage = R._build_stage(spec, rig, relief, placed, clutter)
    views = R._render_views(stage, rig)
    return rig, stage, views, R._ground_truth(spec, rig, views, stage.alpha_ids)


@pytest.fixture(scope="module")
def small_scene():
    # A bomb broadside at 5 m and rocks: occlusion bands beside both in the right view.
    spec = SceneSpec("ordnance", 4, SMALL_RIG, noise=NoiseSpec(0.0, 0.0, 0.0), rocks=6,
                     clutter=0.0,
                     objects=(ObjectSpec("ordnance", BOMB.length, BOMB.diameter, 5.0, 0.0,
                                         90.0, TABLE1_PRESET),))
    return spec, *_steps(spec)


def test_visibility_agrees_with_brute_force_reprojection(small_scene):
    _, rig, _, views, arrays = small_scene
    depth, valid = arrays["depth"], arrays["valid"]
    cam = rig.camera
    w = depth.shape[1]
    hit = np.isfinite(depth)
    # Every left point back to the world, then into the right camera, one by one.
    v_idx, u_idx = np.nonzero(hit)
    z = depth[hit].astype(np.float64)
    cam_pts = np.stack([(u_idx - cam.cx) / cam.fx * z, (v_idx - cam.cy) / cam.fy * z, z], 1)
    world = cam_pts @ rig.left_pose[:3, :3].T + rig.left_pose[:3, 3]
    in_right = rig.world_to_camera(world, right=True)
    uv = rig.project(world, right=True)
    np.testing.assert_allclose(uv[:, 1], v_idx, atol=1e-6)  # rectified: same row
    np.testing.assert_allclose(in_right[:, 2], z, rtol=1e-9)  # and the same Z
    expect = np.zeros_like(valid)
    for k in range(len(z)):
        u_r = uv[k, 0]
        if not 0 <= u_r <= w - 1:
            continue
        z_r = views.right_depth[v_idx[k], int(np.rint(u_r))]
        expect[v_idx[k], u_idx[k]] = (z_r > 0 and abs(z_r - in_right[k, 2])
                                      <= R.VISIBLE_REL_TOL * z[k] + R.VISIBLE_ABS_TOL_M)
    # Rounding u_r at an exact half pixel may go either way in the two computations.
    assert np.count_nonzero(expect != valid) <= 3
    occluded = hit & ~valid
    assert occluded[:, 20:].sum() > 30  # the bands beside the bomb and rocks, not only the
    # left border (which the right camera does not see)


def test_visibility_of_two_fronto_parallel_planes_is_analytic():
    # fx * B = 40: the background (Z = 10) shifts 4 pixels, the square (Z = 4) 10.
    h, w, fb = 12, 40, 40.0
    depth = np.full((h, w), 10.0, np.float32)
    depth[3:9, 15:25] = 4.0
    disparity = (fb / depth).astype(np.float32)
    right = np.zeros_like(depth)
    for v in range(h):  # forward warp, nearer wins
        for u in np.argsort(-depth[v], kind="stable"):
            ur = u - int(disparity[v, u])
            if ur >= 0:
                right[v, ur] = depth[v, u]
    valid = R._visible_in_right(depth, disparity, right)
    expect = np.ones((h, w), bool)
    expect[:, :4] = False  # background points that fall off the right image
    expect[3:9, 15 - 6:15] = False  # hidden behind the square: its disparity minus 4
    np.testing.assert_array_equal(valid, expect)


@pytest.mark.parametrize("which", ["small", "table1"])
def test_instance_ids_from_alpha_equal_the_segmentation_pass(which, small_scene):
    spec = small_scene[0] if which == "small" else family_specs("table1", 1, seed=3)[0]
    rig, stage, _, arrays = _steps(spec)
    assert stage.alpha_ids is not None and not stage.needs_segmentation
    pyrender = R.load_pyrender()
    renderer = R._get_renderer(rig.camera.width, rig.camera.height)
    stage.scene.set_pose(stage.camera, rig.gl_pose())
    seg, _ = renderer.render(stage.scene, pyrender.RenderFlags.SEG, stage.seg_map)
    expect = R._instance(seg, arrays["depth"])
    assert len(np.unique(expect)) >= 3  # terrain, the object(s) and clutter
    # pyrender culls back faces in SEG passes only; where that shows another surface
    # the alpha (drawn with the colour and depth) is the one that agrees with them.
    assert np.count_nonzero(arrays["instance"] != expect) <= 5


def test_dot_planes_need_no_segmentation_pass():
    spec = family_specs("dotplane", 1, seed=3)[0]
    _, stage, views, arrays = _steps(spec)
    assert stage.alpha_ids is None and not stage.needs_segmentation
    assert views.segmentation is None
    hit = np.isfinite(arrays["depth"])
    np.testing.assert_array_equal(arrays["instance"], np.where(hit, R.TERRAIN_ID, 0))
    # The labels ride in the alpha: dark dots (albedo 45 of 255) have alpha 255.
    dark = views.left_rgb[..., 0] < 60
    assert (views.left_alpha[dark] > R.LABEL_THRESHOLD).mean() > 0.95


def test_instance_ids_match_records_and_hits(small_scene):
    _, _, stage, _, arrays = small_scene
    instance = arrays["instance"]
    assert {R.TERRAIN_ID, 2, R.CLUTTER_ID} <= set(np.unique(instance).tolist()) <= {
        0, R.TERRAIN_ID, 2, R.CLUTTER_ID}
    np.testing.assert_array_equal(instance > 0, np.isfinite(arrays["depth"]))
    # The segmentation colours are the ids in red + 256 green, for every node.
    assert {R._id_colour(2), R._id_colour(R.CLUTTER_ID)} <= set(stage.seg_map.values())


def test_draw_order_is_fixed_by_distinct_node_distances(small_scene):
    # pyrender draws nodes sorted by distance from the camera; equal distances left the
    # order (and depth-tie pixels) to set iteration, which varies between processes.
    _, rig, stage, _, _ = small_scene
    for right in (False, True):
        eye = rig.gl_pose(right)[:3, 3]
        keys = [float(np.linalg.norm(stage.scene.get_pose(n)[:3, 3] - eye))
                for n in stage.scene.mesh_nodes]
        assert len(set(keys)) == len(keys) == 3  # terrain, bomb, clutter


def test_shader_programs_are_compiled_once():
    specs = family_specs("table1", 3, seed=9)
    R.render(specs[0])
    cache = R._renderer._renderer._program_cache._program_cache
    before = len(cache)
    for spec in specs[1:]:
        R.render(spec)
    assert len(cache) == before


def test_grey_lut_equals_the_power_formula():
    rgb = np.stack([*np.meshgrid(np.arange(256), np.arange(256), indexing="ij"),
                    np.arange(256)[::-1, None].repeat(256, 1)], -1).astype(np.uint8)
    direct = ((rgb.astype(np.float32) / 255.0) ** 2.2) @ R.LUMA_WEIGHTS
    np.testing.assert_array_equal(R._grey(rgb), direct.astype(np.float32))
    assert R._grey(np.full((1, 1, 3), 255, np.uint8))[0, 0] == pytest.approx(1.0, abs=1e-6)


def test_label_boundaries_are_the_upper_left_side_of_each_change(rng):
    labels = rng.random((30, 40)) < 0.3
    out = R._label_boundaries(labels)
    expect = R._boundaries(labels.astype(np.int16), np.ones(labels.shape))
    np.testing.assert_array_equal(out, expect)
    within = rng.random((30, 40)) < 0.7
    inside = R._label_boundaries(labels, within=within)
    assert not (inside & ~within).any() and not (inside & ~out).any()
    # A pixel keeps its mark only when the neighbour it differs from is inside too.
    v, u = np.argwhere(out & within & ~inside)[0]
    assert (v + 1 < 30 and not within[v + 1, u]) or (u + 1 < 40 and not within[v, u + 1])
    one = np.zeros((5, 5), bool)
    one[2, 2] = True
    assert np.argwhere(R._label_boundaries(one)).tolist() == [[1, 2], [2, 1], [2, 2]]


def _meshes():
    relief = Heightfield(substream(1, "relief"), 0.3)
    yield terrain_mesh(relief, y_max=60.0, uv_scale=2.0, uv_angle=0.4, uv_offset=np.zeros(2))
    yield rock_mesh(np.random.default_rng(2), 0.3, 0.2, elongation=3.0)
    yield ordnance_mesh(BOMB, BOMB.length, BOMB.diameter)
    yield stick_mesh(1.2, 0.04)


@pytest.mark.parametrize("mesh", list(_meshes()), ids=["terrain", "rock", "bomb", "stick"])
def test_vertex_normals_equal_trimesh(mesh):
    fresh = trimesh.Trimesh(np.array(mesh.vertices), np.array(mesh.faces), process=False)
    np.testing.assert_array_equal(vertex_normals(mesh.vertices, mesh.faces),
                                  fresh.vertex_normals)


RIG = build_rig(RigSpec())


@settings(max_examples=60, deadline=None)
@given(range_m=st.floats(2.0, 60.0), bearing=st.floats(-40.0, 40.0),
       height=st.floats(0.0, 0.5))
def test_ground_point_is_at_the_range_bearing_and_height(range_m, bearing, height):
    assume(range_m > RIG.height - height + 0.3)  # beyond the drop, whatever the relief
    relief = Heightfield(np.random.default_rng(5), 0.08)
    p = RIG.ground_point(range_m, bearing, height=height, relief=relief)
    centre = RIG.left_pose[:3, 3]
    assert p is not None
    assert math.dist(p, centre) == pytest.approx(range_m, rel=1e-3)
    assert math.degrees(math.atan2(p[0] - centre[0], p[1] - centre[1])) == pytest.approx(
        bearing, abs=1e-9)
    assert p[2] - float(relief(p[0], p[1])) == pytest.approx(height, abs=1e-3)
    flat = RIG.ground_point(range_m, bearing, height=height)
    assert math.dist(flat, centre) == pytest.approx(range_m, rel=1e-12)
    assert flat[2] == height


def test_ground_point_below_the_camera_is_none():
    assert RIG.ground_point(RIG.height, 0.0) is None
    assert RIG.ground_point(RIG.height - 0.4, 10.0, height=0.3) is None  # drop is 1.2 m
    assert RIG.ground_point(RIG.height - 0.2, 10.0, height=0.3) is not None
    foot = RIG.ground_point(RIG.height + 1e-6, 0.0)  # just past the drop: at the foot
    assert foot is not None and math.hypot(*(foot[:2] - RIG.left_pose[:2, 3])) < 1e-2


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"range_m": -1.0}, "range_m"), ({"range_m": float("nan")}, "range_m"),
    ({"range_m": 5.0, "iterations": 0}, "iterations"),
    ({"range_m": 5.0, "iterations": 1.5}, "iterations"),
])
def test_ground_point_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RIG.ground_point(bearing_deg=0.0, relief=lambda x, y: 0.0, **kwargs)


def test_in_view_is_the_image_rectangle_less_the_margin():
    cam = RIG.camera
    # Points 10 m in front of the left camera at chosen pixels.
    pix = np.array([[0.25, 0.25], [cam.width - 1.25, cam.height - 1.25], [3, 50],
                    [-1, 50], [50, 200]])
    rays = np.c_[(pix[:, 0] - cam.cx) / cam.fx, (pix[:, 1] - cam.cy) / cam.fy, np.ones(5)]
    world = 10 * rays @ RIG.left_pose[:3, :3].T + RIG.left_pose[:3, 3]
    assert RIG.in_view(world).tolist() == [True, True, True, False, True]
    assert RIG.in_view(world, margin=4).tolist() == [False, False, False, False, True]
    behind = 2 * RIG.left_pose[:3, 3] - world[4:]
    assert RIG.in_view(behind).tolist() == [False]


def test_timings_name_every_step_and_pass():
    timings = {}
    spec = family_specs("table1", 1, seed=2)[0]
    R.render(spec, timings=timings)
    steps = {"place objects", "build scene", "ground truth"}
    assert set(timings) == steps | {"pass: left depth+alpha, flat",
                                    "pass: left colour, multisampled", "pass: right depth",
                                    "pass: right colour, multisampled"}
    assert all(t > 0 for t in timings.values())
    plain = {}
    R.render(dataclasses.replace(spec, render=RenderSpec(multisample=False)), timings=plain)
    assert set(plain) == steps | {"pass: left colour+depth", "pass: right colour+depth"}


@pytest.mark.parametrize("family", ["table1", "dotplane"])
def test_flat_pass_gives_the_lit_pass_depth_and_alpha(family):
    # Multisampled frames take the left ground truth from a flat (unlit) pass: its depth
    # and alpha (instance ids, or a dot plane's labels) are the lit pass's, bit for bit.
    spec = family_specs(family, 1, seed=4)[0]
    rig = build_rig(spec.rig)
    relief = R._relief(spec)
    stage = R._build_stage(spec, rig, relief, *R._place_objects(spec, rig, relief))
    pyrender = R.load_pyrender()
    r = R._get_renderer(rig.camera.width, rig.camera.height)
    flags = pyrender.RenderFlags
    lit, lit_depth = r.render(stage.scene, flags.RGBA)
    lit_rgb, lit_alpha = R.split_alpha(r, lit)
    flat, flat_depth = r.render(stage.scene, flags.RGBA | flags.FLAT)
    flat_rgb, flat_alpha = R.split_alpha(r, flat)
    np.testing.assert_array_equal(flat_depth, lit_depth)
    np.testing.assert_array_equal(flat_alpha, lit_alpha)
    assert len(np.unique(lit_alpha)) >= 2 and not np.array_equal(flat_rgb, lit_rgb)


def test_multisampling_changes_colour_at_silhouettes_only():
    # Ground truth is drawn without it, so it is the same bytes with and without; colour
    # differs where a pixel's samples see different surfaces (a silhouette).
    spec = SceneSpec("ordnance", 11, noise=NoiseSpec(0.0, 0.0, 0.0), relief=0.0,
                     clutter=0.0, objects=(ObjectSpec("ordnance", 1.9, 0.23, 8.0, 0.0, 90.0,
                                                      "small_bomb"),))
    ms = R.render(spec)
    flat = R.render(dataclasses.replace(spec, render=RenderSpec(multisample=False)))
    for name in ("depth", "instance", "range", "disparity", "valid"):
        np.testing.assert_array_equal(ms.arrays[name], flat.arrays[name], err_msg=name)
    changed = np.abs(ms.left_rgb.astype(int) - flat.left_rgb.astype(int)).max(-1) > 8
    item = ms.instance == 2
    boundary = item ^ ndi.binary_erosion(item)
    near_boundary = ndi.binary_dilation(boundary, iterations=1)
    assert changed[near_boundary].mean() > 0.3  # the silhouette is smoothed
    ground = ~ndi.binary_dilation(item, iterations=3) & (ms.instance > 0)
    assert changed[ground].mean() < 0.001  # the textured ground is not
