"""The one door to pyrender: platform selection and the numpy-2 shim, then the import;
the renderer it opens reuses its shader programs, and :func:`split_alpha` reads the alpha
channel that pyrender does not return on OSMesa.

Everything in this project that needs pyrender calls :func:`load_pyrender` rather than
importing it, so that ``PYOPENGL_PLATFORM`` is decided and ``np.infty`` exists before
PyOpenGL and pyrender are first imported. The import is lazy so that worker processes
import pyrender inside the worker, after they have started.
"""

from __future__ import annotations

import os
from types import ModuleType

import numpy as np

#: Platform used when the user has not chosen one (software rendering, no display, no GPU).
DEFAULT_PLATFORM = "osmesa"

if not hasattr(np, "infty"):
    # pyrender 0.1.45 uses the alias numpy 2 removed. Defined on import of this module,
    # before anything can import pyrender, and with setattr and a string name, so that no
    # linter (NPY201) can rewrite it into a no-op.
    setattr(np, "infty", np.inf)  # noqa: B010


class RenderUnavailable(RuntimeError):
    """Off-screen rendering cannot be set up; the message says what is missing and the fix."""


def load_pyrender() -> ModuleType:
    """Import and return :mod:`pyrender`, configured for off-screen rendering.

    ``PYOPENGL_PLATFORM`` defaults to ``"osmesa"``; a value the user already set (for
    example ``egl`` on a GPU machine) is honoured. pyrender 0.1.45 still refers to
    ``np.infty``, removed in numpy 2: the alias is defined when this module is imported.
    """
    os.environ.setdefault("PYOPENGL_PLATFORM", DEFAULT_PLATFORM)
    import pyrender

    return pyrender


def open_renderer(width: int, height: int):
    """Return a ``pyrender.OffscreenRenderer``, or raise :class:`RenderUnavailable`.

    The error carries one line naming the cause and the fix, so that callers (the CLI,
    ``harness doctor``) can print it without a traceback.
    """
    platform = os.environ.get("PYOPENGL_PLATFORM", DEFAULT_PLATFORM)
    try:
        pyrender = load_pyrender()
        renderer = pyrender.OffscreenRenderer(width, height)
        _compile_shaders_once(renderer)
        return renderer
    except ImportError as exc:
        raise RenderUnavailable(_explain(platform, exc)) from exc
    except Exception as exc:  # PyOpenGL raises a zoo of types when a platform is absent
        raise RenderUnavailable(_explain(platform, exc)) from exc


def _explain(platform: str, exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}".splitlines()[0]
    if platform == "osmesa" and ("OSMesa" in text or "osmesa" in text.lower()):
        return ("libOSMesa not found or unusable: run scripts/bootstrap.sh or "
                f"apt-get install libosmesa6 ({text})")
    if "Unsupported PyOpenGL platform" in text or "platform" in text.lower():
        return (f"PYOPENGL_PLATFORM={platform!r} cannot be opened: unset it or use "
                f"'osmesa' (with libosmesa6) or 'egl' ({text})")
    return f"cannot open an off-screen {platform} context: {text}"


def _compile_shaders_once(renderer) -> None:
    """Make ``renderer`` reuse its compiled shader programs.

    pyrender 0.1.45 keys its program cache by ``OpenGL.contextdata.getContext()``, which
    on OSMesa is a new ctypes pointer object, hashed by identity, on every call: every
    draw compiled and linked a new program and kept it (nine per frame, 5-10 ms of each
    pass). A renderer owns one context, so the key without it is exact. Another pyrender
    version without that cache is left alone (tests/scenes/test_render_steps.py notices).
    """
    cache = getattr(getattr(renderer, "_renderer", None), "_program_cache", None)
    if cache is None:
        return
    compile_program = cache.get_program
    programs = {}

    def get_program(vertex_shader, fragment_shader, geometry_shader=None, defines=None):
        key = (vertex_shader, fragment_shader, geometry_shader,
               tuple(sorted((defines or {}).items())))
        if key not in programs:
            programs[key] = compile_program(vertex_shader, fragment_shader,
                                            geometry_shader, defines)
        return programs[key]

    cache.get_program = get_program


#: How far from orthonormal a pose's rotation may be (largest entry of ``R^T R - I``).
POSE_TOLERANCE = 1e-9


def check_pose(pose, name: str = "pose") -> np.ndarray:
    """Return ``pose`` as a (4, 4) float64 array if it is a proper rigid transform, or
    raise ``ValueError`` naming ``name``.

    pyrender keeps a node's orientation as a quaternion, which cannot hold a reflection
    (determinant -1): it would silently keep some rotation of its own choosing (a sun
    pose built as a reflection once lit half the frames from below the horizon).
    """
    m = np.asarray(pose, dtype=np.float64)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise ValueError(f"`{name}` must be a finite (4, 4) matrix, got shape {m.shape}")
    if not np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"`{name}` must have the bottom row [0, 0, 0, 1], got {m[3].tolist()}")
    r = m[:3, :3]
    off = float(np.abs(r.T @ r - np.eye(3)).max())
    if off > POSE_TOLERANCE:
        raise ValueError(f"`{name}` must be a rotation and a translation: its 3x3 part is "
                         f"not orthonormal (R^T R - I reaches {off:.3g})")
    det = float(np.linalg.det(r))
    if det < 0:
        raise ValueError(f"`{name}` is a reflection (determinant {det:.3g}), not a rotation; "
                         "pyrender cannot hold it")
    return m


def add_node(scene, obj, pose=None):
    """Add ``obj`` (a pyrender mesh, light or camera) to ``scene`` at ``pose`` (identity
    when ``None``), after :func:`check_pose`; returns the node.

    The node keeps the exact matrix given: pyrender would otherwise rebuild it from the
    quaternion it derives by an eigen-decomposition, whose last bits depend on the
    LAPACK kernels of the CPU.
    """
    m = np.eye(4) if pose is None else check_pose(pose)
    node = scene.add(obj, pose=m)
    scene.set_pose(node, m)
    return node


#: GL_EXT_texture_filter_anisotropic's enums.
_GL_TEXTURE_MAX_ANISOTROPY = 0x84FE
_GL_MAX_TEXTURE_MAX_ANISOTROPY = 0x84FF


def texture(pyrender, *, anisotropy: int = 1, **kwargs):
    """A ``pyrender.Texture(**kwargs)`` filtered anisotropically, with up to
    ``anisotropy`` samples along a pixel's footprint (at most what the driver offers;
    llvmpipe offers 16). With 1 it is pyrender's own isotropic trilinear texture."""
    if anisotropy <= 1:
        return pyrender.Texture(**kwargs)
    return _anisotropic_class(pyrender)(anisotropy=anisotropy, **kwargs)


_ANISOTROPIC: dict[int, type] = {}


def _anisotropic_class(pyrender) -> type:
    cls = _ANISOTROPIC.get(id(pyrender))
    if cls is None:
        class AnisotropicTexture(pyrender.Texture):
            """pyrender's texture with the anisotropy level set when it is uploaded."""

            def __init__(self, *, anisotropy: int, **kwargs):
                super().__init__(**kwargs)
                self.anisotropy = anisotropy

            def _add_to_context(self):
                super()._add_to_context()
                from OpenGL import GL

                most = float(GL.glGetFloatv(_GL_MAX_TEXTURE_MAX_ANISOTROPY))
                GL.glBindTexture(self.tex_type, self._texid)
                GL.glTexParameterf(self.tex_type, _GL_TEXTURE_MAX_ANISOTROPY,
                                   min(float(self.anisotropy), most))
                GL.glBindTexture(self.tex_type, 0)

        cls = _ANISOTROPIC[id(pyrender)] = AnisotropicTexture
    return cls


def render_multisampled(renderer, scene, flags):
    """``renderer.render(scene, flags)`` drawn into pyrender's 4x multisampled framebuffer
    and resolved (edges anti-aliased; colour only: a resolved depth or alpha is a blend).

    pyrender uses that framebuffer only where it believes the platform has framebuffers,
    which it does not for OSMesa, though Mesa's OSMesa contexts do; it is told so for
    this one call.
    """
    platform = renderer._platform
    platform.supports_framebuffers = lambda: True
    try:
        return renderer.render(scene, flags)
    finally:
        del platform.supports_framebuffers  # back to the class's answer


def split_alpha(renderer, colour: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RGB and alpha of the pass just drawn. pyrender returns RGBA when it renders into
    its own framebuffer (EGL); on OSMesa it reads RGB only, so the alpha is read here."""
    if colour.shape[-1] == 4:
        return colour[..., :3], colour[..., 3]
    from OpenGL import GL  # loaded by load_pyrender, on the platform chosen there

    h, w = colour.shape[:2]
    renderer._platform.make_current()
    try:
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, 0)
        GL.glReadBuffer(GL.GL_FRONT)
        rgba = GL.glReadPixels(0, 0, w, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE)
    finally:
        renderer._platform.make_uncurrent()
    return colour, np.flip(np.frombuffer(rgba, np.uint8).reshape(h, w, 4)[..., 3], 0)
