"""A real OSMesa render (not mocked): depth of a tilted plane against its analytic depth."""

import numpy as np
import pytest
import trimesh
from trimesh.transformations import quaternion_matrix

from scenes.families import family_specs
from scenes.gl import add_node, check_pose, load_pyrender, open_renderer
from scenes.render import SUN_INTENSITY, _add_lights, sun_direction


def test_rendered_plane_depth_is_analytic():
    pyrender = load_pyrender()
    w, h, fx, cx, cy = 160, 120, 150.0, 79.5, 59.5
    # Plane through (0, 0, 5) with normal n (OpenCV camera frame), as a big quad.
    n = np.array([0.0, -0.4, -1.0])
    n /= np.linalg.norm(n)
    p0 = np.array([0.0, 0.0, 5.0])
    a = np.cross(n, [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    corners = ((-1, -1), (1, -1), (1, 1), (-1, 1))
    quad = np.array([p0 + 20 * (sa * a + sb * b) for sa, sb in corners])
    mesh = trimesh.Trimesh(quad, [[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]], process=False)
    scene = pyrender.Scene(ambient_light=np.ones(3))
    scene.add(pyrender.Mesh.from_trimesh(mesh, smooth=False))
    cam = pyrender.IntrinsicsCamera(fx, fx, cx + 0.5, cy + 0.5, znear=1.0, zfar=50.0)
    scene.add(cam, pose=np.diag([1.0, -1.0, -1.0, 1.0]))  # OpenCV -> OpenGL at the origin
    renderer = open_renderer(w, h)
    try:
        _, depth = renderer.render(scene)
    finally:
        renderer.delete()
    u, v = np.meshgrid(np.arange(w) - cx, np.arange(h) - cy)
    rays = np.stack([u / fx, v / fx, np.ones_like(u)], axis=-1)
    z_true = (n @ p0) / (rays @ n)  # Z of the ray-plane intersection (ray has z = 1)
    assert (depth > 0).all()
    assert np.abs(depth - z_true).max() < 1e-3


def test_the_sun_pyrender_holds_is_the_intended_one():
    # The sun's pose was once a reflection: pyrender's quaternion of it pointed anywhere
    # (up, for half the frames). Now the pose is a rotation and the node keeps it exactly.
    pyrender = load_pyrender()
    specs = family_specs("table1", 25, seed=1000) + family_specs("dotplane", 25, seed=1000)
    for spec in specs:
        scene = pyrender.Scene()
        _add_lights(pyrender, scene, spec)
        (sun,) = [n for n in scene.light_nodes if n.light.intensity == SUN_INTENSITY]
        want = sun_direction(spec)
        pose = scene.get_pose(sun)
        np.testing.assert_allclose(-pose[:3, 2], want, atol=1e-6)
        # The node's own quaternion agrees (a reflection would not).
        q = np.roll(sun.rotation, 1)  # pyrender keeps (x, y, z, w)
        np.testing.assert_allclose(-quaternion_matrix(q)[:3, 2], want, atol=1e-6)
        assert want[2] < -np.sin(np.radians(30))  # from above the horizon


@pytest.mark.parametrize(("pose", "match"), [
    (np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),
    (np.diag([1.0, 2.0, 1.0, 1.0]), "not orthonormal"),
    (np.eye(3), "finite \\(4, 4\\)"),
    (np.full((4, 4), np.nan), "finite"),
    (np.vstack([np.eye(4)[:3], [0, 0, 1, 1]]), "bottom row"),
])
def test_a_pose_that_is_not_a_rotation_is_refused(pose, match):
    with pytest.raises(ValueError, match=match):
        check_pose(pose)


def test_a_node_keeps_the_exact_matrix():
    pyrender = load_pyrender()
    scene = pyrender.Scene()
    t = np.radians(33.3)
    pose = np.eye(4)
    pose[:3, :3] = [[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]]
    pose[:3, 3] = [1.5, -2.0, 0.25]
    node = add_node(scene, pyrender.DirectionalLight(), pose)
    assert np.array_equal(scene.get_pose(node), pose)
