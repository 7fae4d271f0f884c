"""A real OSMesa render (not mocked): depth of a tilted plane against its analytic depth."""

import numpy as np
import trimesh

from scenes.gl import load_pyrender, open_renderer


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
