"""A content-addressed cache of rendered frames (and of the procedural textures).

Keys are ``SceneSpec.content_hash()``, which covers the spec and ``RENDERER_VERSION``.
The directory is ``$RANGESCALE_CACHE`` if set, else ``$XDG_CACHE_HOME/rangescale`` (by
default ``~/.cache/rangescale``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from scenes.frame import Frame, _atomic_write, load_frame, save_frame
from scenes.spec import SceneSpec

ENV_VAR = "RANGESCALE_CACHE"


def cache_dir() -> Path:
    """The cache root (not created)."""
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "rangescale"


class FrameCache:
    """Frames on disk by content hash: ``root/frames/<hash[:2]>/<hash>.{npz,json}``."""

    def __init__(self, root: str | os.PathLike | None = None):
        self.root = Path(root) if root is not None else cache_dir()

    def path(self, spec: SceneSpec) -> Path:
        key = spec.content_hash()
        return self.root / "frames" / key[:2] / key

    def __contains__(self, spec: SceneSpec) -> bool:
        return self.path(spec).with_suffix(".json").exists()

    def get(self, spec: SceneSpec, render: Callable[[SceneSpec], Frame] | None = None) -> Frame:
        """The cached frame of ``spec``, rendering and storing it on a miss."""
        path = self.path(spec)
        if spec in self:
            try:
                return load_frame(path)
            except (OSError, ValueError, KeyError):
                pass  # unreadable entry (for example, from an older format): render anew
        if render is None:
            from scenes.render import render
        frame = render(spec)
        save_frame(frame, path)
        return frame


def cached_array(name: str, build: Callable[[], np.ndarray]) -> np.ndarray:
    """``build()``, memoised on disk under ``cache_dir()/arrays/NAME.npy``."""
    path = cache_dir() / "arrays" / f"{name}.npy"
    if path.exists():
        try:
            return np.load(path)
        except (OSError, ValueError):
            pass
    array = build()
    try:
        _atomic_write(path, lambda fh: np.save(fh, array))
    except OSError:
        pass  # a read-only cache only costs time
    return array
