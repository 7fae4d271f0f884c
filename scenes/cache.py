"""A content-addressed cache of rendered frames, verified on every load.

A frame's key is the spec's :meth:`~scenes.spec.SceneSpec.content_hash` together with
:func:`scenes.fingerprint.render_fingerprint` (the source of the renderer, meshes,
textures and noise, and the versions of pyrender, Mesa, OpenCV, numpy, ...), so editing
the renderer can never serve an old picture. Entries live at
``root/frames/<key[:2]>/<key>.{npz,json}``; the record holds the key, the spec, the
renderer fingerprint and the checksum of every array, so that a load (and
:meth:`FrameCache.verify`) proves an entry is the one asked for. The memoised arrays
beside them (``root/arrays/``: textures, stereo range) carry the same proof
(:func:`scenes.store.read_memo`).

The cache does not know how to render: it is handed a ``render`` callable.
:func:`scenes.frame_cache` wires it to :func:`scenes.render.render`.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from scenes.fingerprint import render_fingerprint
from scenes.frame import Frame, FrameFormatError, load_frame, read_frame_meta, save_frame
from scenes.spec import SceneSpec
from scenes.store import MEMO_SUFFIX, READ_ERRORS, cache_dir, memo_problem

#: Everything a damaged entry can raise while being read: it then counts as a miss.
_READ_ERRORS = (*READ_ERRORS, FrameFormatError)


@dataclass(frozen=True)
class EntryStatus:
    """One cache entry as :meth:`FrameCache.verify` found it: ``kind`` is ``"frame"`` or
    ``"array"`` (a memoised texture or stereo range), ``key`` its file stem."""

    key: str
    ok: bool
    reason: str = ""
    kind: str = "frame"


def _key(content_hash: str, fingerprint: str) -> str:
    return hashlib.sha256(f"{content_hash}\n{fingerprint}".encode()).hexdigest()[:20]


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
        return _key(spec.content_hash(), render_fingerprint())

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
        save_frame(frame, self.path(spec), key=self.key(spec),
                   fingerprint=render_fingerprint())
        return frame

    # --- maintenance (``harness cache``) ------------------------------------------------
    def entries(self) -> Iterator[Path]:
        """Paths (without suffix) of every entry on disk, any key version."""
        frames = self.root / "frames"
        if frames.is_dir():
            stems = {p.with_suffix("") for p in frames.glob("*/*.json")}
            stems |= {p.with_suffix("") for p in frames.glob("*/*.npz")}
            yield from sorted(stems)

    def arrays(self) -> list[Path]:
        """Files of the memoised arrays (textures, stereo range), either format."""
        folder = self.root / "arrays"
        return sorted(p for p in folder.glob("*") if p.suffix in (MEMO_SUFFIX, ".npy")) \
            if folder.is_dir() else []

    def info(self) -> dict:
        """Counts and sizes of the frames and memoised arrays."""
        def size(paths):
            return sum(p.stat().st_size for p in paths if p.is_file())

        entries = list(self.entries())
        arrays = self.arrays()
        return {"root": str(self.root), "frames": len(entries),
                "frame_bytes": size(p.with_suffix(s) for p in entries for s in (".npz", ".json")),
                "arrays": len(arrays), "array_bytes": size(arrays),
                "render_fingerprint": render_fingerprint()}

    def verify(self, *, remove: bool = False) -> list[EntryStatus]:
        """Read every entry fully and prove it is the one its key names (see
        :meth:`load` and :func:`scenes.store.read_memo`); with ``remove``, delete the
        unsound ones. An entry made by other renderer code, or in the format before
        entries carried checksums, is sound but stale: it is reported as such and is
        never served."""
        out = [self._verify_frame(base) for base in self.entries()]
        for path in self.arrays():
            if path.suffix != MEMO_SUFFIX:
                out.append(EntryStatus(path.stem, True, "stale (older format, never "
                                       "served)", kind="array"))
                continue
            problem = memo_problem(path)
            out.append(EntryStatus(path.stem, problem is None, problem or "", kind="array"))
        if remove:
            for s in out:
                if not s.ok:
                    self._remove(s)
        return out

    def _verify_frame(self, base: Path) -> EntryStatus:
        try:
            meta = read_frame_meta(base)
            spec = SceneSpec.from_dict(meta["spec"])
            made_by = meta.get("render_fingerprint")
            if not isinstance(meta.get("checksums"), dict) or not isinstance(made_by, str):
                if self.key(spec) == base.name:
                    raise FrameFormatError("its record carries no checksums")
                return EntryStatus(base.name, True, "stale (older format, never served)")
            if meta.get("key") != base.name:
                raise FrameFormatError(f"it holds the entry {meta.get('key')!r} (another "
                                       "entry's file put in its place)")
            if _key(spec.content_hash(), made_by) != base.name:
                raise FrameFormatError("its spec is not the one its key was made from")
            load_frame(base, expect_key=base.name)  # every array against its checksum
        except _READ_ERRORS as exc:
            return EntryStatus(base.name, False, f"{type(exc).__name__}: {exc}")
        stale = made_by != render_fingerprint()
        return EntryStatus(base.name, True, "stale (other renderer code)" if stale else "")

    def _remove(self, status: EntryStatus) -> None:
        if status.kind == "array":
            (self.root / "arrays" / f"{status.key}{MEMO_SUFFIX}").unlink(missing_ok=True)
            return
        base = self.root / "frames" / status.key[:2] / status.key
        for suffix in (".npz", ".json"):
            base.with_suffix(suffix).unlink(missing_ok=True)

    def clear(self) -> int:
        """Delete every frame and memoised array; return how many entries went."""
        n = len(list(self.entries())) + len(self.arrays())
        for sub in ("frames", "arrays"):
            shutil.rmtree(self.root / sub, ignore_errors=True)
        return n
