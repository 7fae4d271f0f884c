"""``harness doctor``: can this machine render? Versions, GL strings, one timed render."""

from __future__ import annotations

import os
import platform
import re
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from scenes.gl import DEFAULT_PLATFORM, RenderUnavailable, open_renderer

_PACKAGES = ("numpy", "scipy", "opencv-python-headless", "scikit-image", "pandas",
             "trimesh", "pyrender", "PyOpenGL")
#: The exact versions the suite passed with (``make lock`` writes it).
LOCK_FILE = Path(__file__).resolve().parent.parent / "requirements.lock"


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def lock_differences(lock: Path = LOCK_FILE) -> list[str] | None:
    """Installed packages whose version differs from the lock (``None`` without a lock)."""
    if not lock.is_file():
        return None
    installed = {_canonical(d.metadata["Name"]): d.version for d in metadata.distributions()}
    out = []
    for line in lock.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)", line)
        if not m:
            continue
        name, want = _canonical(m.group(1)), m.group(2)
        have = installed.get(name)
        if have != want:
            out.append(f"{m.group(1)} {have or 'not installed'} (lock: {want})")
    return out


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def _textured_quad_scene(pyrender, size: int = 64):
    """A 2 m x 2 m checkered quad facing the camera at z = 3 m (OpenCV frame)."""
    import trimesh

    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float64)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64)
    checker = ((np.indices((8, 8)).sum(axis=0) % 2) * 200 + 30).astype(np.uint8)
    texture = np.repeat(np.repeat(checker, 8, 0), 8, 1)
    from PIL import Image

    material = trimesh.visual.material.SimpleMaterial(image=Image.fromarray(texture))
    mesh = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False,
                           visual=trimesh.visual.TextureVisuals(uv=uv, material=material))
    scene = pyrender.Scene(ambient_light=np.ones(3), bg_color=np.zeros(4))
    scene.add(pyrender.Mesh.from_trimesh(mesh, smooth=False))
    camera = pyrender.IntrinsicsCamera(size, size, size / 2, size / 2, znear=0.5, zfar=10.0)
    pose = np.eye(4)
    pose[2, 3] = 3.0  # OpenGL camera at +z looking down -z at the quad
    scene.add(camera, pose=pose)
    return scene


def doctor(out=sys.stdout) -> int:
    """Print the environment and render one textured quad; return a process exit code."""
    plat = os.environ.get("PYOPENGL_PLATFORM", DEFAULT_PLATFORM)
    print(f"{'python':<24}{platform.python_version()} ({sys.platform})", file=out)
    for dist in _PACKAGES:
        print(f"{dist:<24}{_version(dist)}", file=out)
    diffs = lock_differences()
    if diffs is None:
        print(f"{'lock':<24}no requirements.lock beside the project", file=out)
    elif diffs:
        print(f"{'lock':<24}{len(diffs)} installed versions differ from requirements.lock:",
              file=out)
        for d in diffs:
            print(f"{'':<24}  {d}", file=out)
    else:
        print(f"{'lock':<24}every locked version is installed", file=out)
    from rangescale._dispatch import numpy_dispatch

    nd = numpy_dispatch()
    print(f"{'numpy dispatch':<24}" + (
        "AVX-512 code active: results may differ from other machines' in the last bit "
        "(import rangescale before numpy)" if nd["avx512"] else
        "the same code on every x86-64 CPU with AVX2 (AVX-512 groups "
        + ("off" if nd["fixed"] else "absent") + ")"), file=out)
    print(f"{'platform':<24}PYOPENGL_PLATFORM={plat}", file=out)
    size = 64
    try:
        t0 = time.perf_counter()
        renderer = open_renderer(size, size)
        from OpenGL import GL

        import scenes.gl

        pyrender = scenes.gl.load_pyrender()
        scene = _textured_quad_scene(pyrender, size)
        t1 = time.perf_counter()
        renderer.render(scene)  # the first frame compiles shaders
        t2 = time.perf_counter()
        color, depth = renderer.render(scene)
        t3 = time.perf_counter()
        gl_renderer = GL.glGetString(GL.GL_RENDERER).decode()
        gl_version = GL.glGetString(GL.GL_VERSION).decode()
        renderer.delete()
    except RenderUnavailable as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # anything else in the GL stack: one line, no traceback
        print(f"error: rendering failed: {type(exc).__name__}: {exc}".splitlines()[0],
              file=sys.stderr)
        return 1
    hit = depth > 0
    if not hit.any() or not np.allclose(depth[hit], 3.0, atol=1e-3) or color[hit].std() == 0:
        print("error: rendering ran but produced a wrong image (no textured quad at 3 m)",
              file=sys.stderr)
        return 1
    print(f"{'GL renderer':<24}{gl_renderer}", file=out)
    print(f"{'GL version':<24}{gl_version}", file=out)
    print(f"{'render':<24}{size}x{size} textured quad with depth: {(t3 - t2) * 1e3:.1f} ms "
          f"(import + context {(t1 - t0) * 1e3:.0f} ms, first frame {(t2 - t1) * 1e3:.0f} ms)",
          file=out)
    print("ok: off-screen rendering works", file=out)
    return 0
