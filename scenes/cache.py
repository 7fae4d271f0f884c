"""A content-addressed cache of rendered frames, verified on every load.

A frame's key is the spec's :meth:`~scenes.spec.SceneSpec.content_hash` together with
:func:`scenes.fingerprint.render_fingerprint` (the source of the renderer, meshes,
textures and noise, and the versions of pyrender, Mesa, OpenCV, numpy, ...), so editing
the renderer can never serve an old picture. Entries live at
``root/frames/<key[:2]>/<key>.{npz,json}``.

The cache does not know how to render: it is handed a ``render`` callable.
:func:`scenes.frame_cache` wires it to :func:`scenes.render.render`.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tokenize
import zipfile
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from scenes.fingerprint import render_fingerprint
from scenes.frame import Frame, FrameFormatError, load_frame, save_frame
from scenes.spec import SceneSpec
from scenes.store import cache_dir

#: Everything a damaged entry can raise while being read: it then counts as a miss. (A
#: bit flip in an array header reaches numpy's header parser: tokenize and syntax errors.)
_READ_ERRORS = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error,
                FrameFormatError, tokenize.TokenError, SyntaxError, TypeError)


@dataclass(frozen=True)
class EntryStatus:
    """One cache entry as :meth:`FrameCache.verify` found it."""

    key: str
    ok: bool
    reason: str = ""


class FrameCache:
    """Rendered frames on disk, by content key.

    Parameters
    ----------
    root : path, optional
        The cache root (default :func:`scenes.store.cache_dir`).
    render : callable, optional
        ``render(spec) -> Frame``, called on a miss. Without it a miss raises
        ``LookupError``.
    """

    def __init__(self, root: str | os.PathLike | None = None, *,
                 render: Callable[[SceneSpec], Frame] | None = None):
        self.root = Path(root) if root is not None else cache_dir()
        self.render = render

    def key(self, spec: SceneSpec) -> str:
        """The entry key of ``spec``: its content hash and the renderer's fingerprint."""
        text = f"{spec.content_hash()}\n{render_fingerprint()}"
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def path(self, spec: SceneSpec) -> Path:
        """The entry's path without suffix."""
        key = self.key(spec)
        return self.root / "frames" / key[:2] / key

    def __contains__(self, spec: SceneSpec) -> bool:
        return self.path(spec).with_suffix(".json").exists()

    def load(self, spec: SceneSpec) -> Frame | None:
        """The stored frame of ``spec`` if a sound entry exists, else ``None``.

        Sound means: readable and decompressible, written under the same key, for an
        equal spec, with every array of the right shape and dtype.
        """
        path = self.path(spec)
        if not path.with_suffix(".json").exists():
            return None
        try:
            return load_frame(path, expect_key=self.key(spec), expect_spec=spec.to_dict())
        except _READ_ERRORS:
            return None

    def get(self, spec: SceneSpec) -> Frame:
        """The cached frame of ``spec``, rendering and storing it on a miss (a damaged
        entry is a miss: it is rendered again and replaced)."""
        frame = self.load(spec)
        if frame is not None:
            return frame
        if self.render is None:
            raise LookupError(f"frame {spec.name or spec.content_hash()} is not in the cache "
                              f"at {self.root} and this cache has no renderer")
        frame = self.render(spec)
        save_frame(frame, self.path(spec), key=self.key(spec))
        return frame

    # --- maintenance (``harness cache``) ------------------------------------------------
    def entries(self) -> Iterator[Path]:
        """Paths (without suffix) of every entry on disk, any key version."""
        frames = self.root / "frames"
        if frames.is_dir():
            stems = {p.with_suffix("") for p in frames.glob("*/*.json")}
            stems |= {p.with_suffix("") for p in frames.glob("*/*.npz")}
            yield from sorted(stems)

    def info(self) -> dict:
        """Counts and sizes of the frames and memoised arrays."""
        def size(paths):
            return sum(p.stat().st_size for p in paths if p.is_file())

        entries = list(self.entries())
        arrays = list((self.root / "arrays").glob("*.npy"))
        return {"root": str(self.root), "frames": len(entries),
                "frame_bytes": size(p.with_suffix(s) for p in entries for s in (".npz", ".json")),
                "arrays": len(arrays), "array_bytes": size(arrays),
                "render_fingerprint": render_fingerprint()}

    def verify(self, *, remove: bool = False) -> list[EntryStatus]:
        """Read every entry fully and check it (see :meth:`load`); with ``remove``,
        delete the unsound ones. An entry made by other renderer code is sound but
        stale: it is reported as such and is never served."""
        out = []
        for base in self.entries():
            try:
                frame = load_frame(base, expect_key=base.name)
                spec = SceneSpec.from_dict(frame.spec)
                stale = self.key(spec) != base.name
                out.append(EntryStatus(base.name, True, "stale (other renderer code)"
                                       if stale else ""))
            except _READ_ERRORS as exc:
                out.append(EntryStatus(base.name, False, f"{type(exc).__name__}: {exc}"))
                if remove:
                    for suffix in (".npz", ".json"):
                        base.with_suffix(suffix).unlink(missing_ok=True)
        return out

    def clear(self) -> int:
        """Delete every frame and memoised array; return how many entries went."""
        n = len(list(self.entries())) + len(list((self.root / "arrays").glob("*.npy")))
        for sub in ("frames", "arrays"):
            shutil.rmtree(self.root / sub, ignore_errors=True)
        return n
