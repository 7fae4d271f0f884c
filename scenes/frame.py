"""The rendered frame and its on-disk format: one compressed ``.npz`` and one ``.json``.

``NAME.npz`` holds the arrays; ``NAME.json`` the spec, the rig, the object records and
the SHA-256 of every stored array, so that a reader can prove the arrays are the ones
written with that record (not damaged, not another frame's). Both are written to a
temporary file and renamed, so a reader never sees half a frame.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from rangescale.camera import PinholeCamera, StereoRig
from scenes.store import array_checksum, atomic_write, atomic_write_bytes, atomic_write_text

__all__ = ["ARRAYS", "Frame", "FrameFormatError", "atomic_write_bytes", "atomic_write_text",
           "load_frame", "read_frame_meta", "save_frame", "with_derived"]

#: Arrays every frame carries, with their dtypes.
ARRAYS = {
    "left": np.float32, "right": np.float32,  # grey, linear, 0..1, noise included
    "left_rgb": np.uint8, "right_rgb": np.uint8,  # rendered colour, before blur and noise
    "depth": np.float32,  # planar Z in metres, NaN where nothing was hit
    "range": np.float32,  # distance along the ray in metres, NaN where nothing was hit
    "disparity": np.float32,  # fx * B / Z, NaN where nothing was hit
    "valid": np.bool_,  # hit in the left image and visible in the right one
    "instance": np.int16,  # 0 nothing, 1 terrain, 2.. objects (see records)
    "edges_occluding": np.bool_,  # silhouettes: instance changes and depth jumps
    "edges_albedo": np.bool_,  # reflectance boundaries (dot edges)
}


@dataclass
class Frame:
    """A rendered stereo pair with exact ground truth (see :data:`ARRAYS`).

    ``records`` has one dict per object: ``id`` (its value in ``instance``), ``kind``,
    ``preset``, ``length``, ``diameter``, ``pose`` (4x4 object-to-world), ``axis_world``
    (2x3 end points), ``axis_px`` (2x2 projected (u, v) end points in the left image),
    ``range_m`` (to the centre), ``yaw_deg``, ``pixels`` (visible pixel count).
    """

    arrays: dict[str, NDArray]
    spec: dict
    rig: dict
    records: list[dict] = field(default_factory=list)

    def __getattr__(self, name: str):
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    @property
    def stereo_rig(self) -> StereoRig:
        return StereoRig(_camera(self.rig), self.rig["baseline"])

    @property
    def edges(self) -> NDArray[np.bool_]:
        """All ground-truth edges: occluding contours and albedo edges."""
        return self.edges_occluding | self.edges_albedo

    def mask(self, object_id: int) -> NDArray[np.bool_]:
        return self.instance == object_id


class FrameFormatError(ValueError):
    """A stored frame is incomplete, damaged, or not the frame that was asked for."""


def save_frame(frame: Frame, path: str | os.PathLike, *, key: str | None = None,
               fingerprint: str | None = None) -> Path:
    """Write ``frame`` as ``path.npz`` and ``path.json`` (``path`` without suffix).

    The JSON records the checksum of every stored array. ``key`` and ``fingerprint`` (the
    renderer's, :func:`scenes.fingerprint.render_fingerprint`), when given, are stored in
    it too, so that a reader can check that the entry is the one it asked for and was made
    by the code it names (see :func:`load_frame` and :meth:`scenes.FrameCache.verify`).
    """
    base = Path(path)
    base = base.with_suffix("") if base.suffix in (".npz", ".json") else base
    stored = {k: v for k, v in frame.arrays.items() if k not in DERIVED}
    meta = {"spec": frame.spec, "rig": frame.rig, "records": frame.records,
            "checksums": {k: array_checksum(v) for k, v in stored.items()}}
    if key is not None:
        meta["key"] = key
    if fingerprint is not None:
        meta["render_fingerprint"] = fingerprint
    # The arrays first: a .json beside a frame means the frame is complete.
    atomic_write(base.with_suffix(".npz"), lambda fh: _savez(fh, stored))
    atomic_write_text(base.with_suffix(".json"), json.dumps(meta, indent=1, sort_keys=True))
    return base


#: Arrays recomputed from depth on load rather than stored (they are exact functions of it).
DERIVED = ("range", "disparity")


#: Arrays stored without compression: sensor noise makes them nearly incompressible
#: (measured: 13 % smaller for 40 ms each, a quarter of a frame's render time).
STORED_UNCOMPRESSED = ("left", "right")


def _savez(fh, arrays: dict[str, NDArray]) -> None:
    # np.savez_compressed at zlib's fastest level: a third of the time of the default
    # level for about 10% more bytes.
    with zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, array in arrays.items():
            # A member takes the archive's current compression when it is opened.
            zf.compression = (zipfile.ZIP_STORED if name in STORED_UNCOMPRESSED
                              else zipfile.ZIP_DEFLATED)
            with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.ascontiguousarray(array),
                                          allow_pickle=False)


def _camera(rig: dict) -> PinholeCamera:
    """The left camera of a frame's ``rig`` record."""
    return PinholeCamera(rig["fx"], rig["fy"], rig["cx"], rig["cy"], rig["width"],
                         rig["height"])


def with_derived(arrays: dict[str, NDArray], rig: dict) -> dict[str, NDArray]:
    """Add ``range`` and ``disparity`` computed from ``depth`` and the rig."""
    depth = arrays["depth"].astype(np.float64)
    cam = _camera(rig)
    out = dict(arrays)
    out["range"] = (depth * cam.ray_norm()).astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        out["disparity"] = (rig["fx"] * rig["baseline"] / depth).astype(np.float32)
    return out


def read_frame_meta(path: str | os.PathLike) -> dict:
    """The ``.json`` record of a stored frame (spec, rig, records, checksums, and the key
    and renderer fingerprint when the cache wrote it), checked for its keys only.

    Raises ``FileNotFoundError`` when it is missing and :class:`FrameFormatError` when it
    is not a JSON object with ``spec``, ``rig`` and ``records``.
    """
    base = Path(path)
    base = base.with_suffix("") if base.suffix in (".npz", ".json") else base
    try:
        meta = json.loads(base.with_suffix(".json").read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FrameFormatError(f"frame {base}: unreadable JSON ({exc})") from None
    if not isinstance(meta, dict) or not {"spec", "rig", "records"} <= set(meta):
        raise FrameFormatError(f"frame {base}: JSON lacks spec, rig or records")
    return meta


def load_frame(path: str | os.PathLike, *, expect_key: str | None = None,
               expect_spec: dict | None = None) -> Frame:
    """Read and check a frame written by :func:`save_frame`.

    Every array is read in full and checked against :data:`ARRAYS` (present, dtype, and
    the rig's (height, width) shape) and against its checksum in the record. With
    ``expect_key`` the stored key must equal it and the record must carry checksums (a
    cache entry proves it is the one asked for); with ``expect_spec`` the stored spec
    must equal it.

    Raises
    ------
    FileNotFoundError
        When either file is missing.
    FrameFormatError
        When the entry is damaged or is another frame; decompression errors of a
        damaged ``.npz`` (``zipfile.BadZipFile``, ``zlib.error``, ``EOFError``) pass
        through unchanged.
    """
    base = Path(path)
    base = base.with_suffix("") if base.suffix in (".npz", ".json") else base
    if not base.with_suffix(".json").exists() or not base.with_suffix(".npz").exists():
        raise FileNotFoundError(f"no frame at {base} (expected {base.name}.npz and .json)")
    meta = read_frame_meta(base)
    if expect_key is not None and meta.get("key") != expect_key:
        raise FrameFormatError(f"frame {base}: stored key {meta.get('key')!r} is not "
                               f"{expect_key!r}")
    if expect_spec is not None and _canonical(meta["spec"]) != _canonical(expect_spec):
        raise FrameFormatError(f"frame {base}: stored spec is another scene's")
    sums = meta.get("checksums")
    if expect_key is not None and not isinstance(sums, dict):
        raise FrameFormatError(f"frame {base}: its record carries no checksums")
    with np.load(base.with_suffix(".npz"), allow_pickle=False) as data:
        stored = {k: data[k] for k in data.files}
    _check_arrays(base, stored, meta["rig"])
    if sums is not None:
        _check_sums(base, stored, sums)
    return Frame(with_derived(stored, meta["rig"]), meta["spec"], meta["rig"], meta["records"])


def _canonical(data: dict) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def _check_arrays(base: Path, arrays: dict[str, NDArray], rig: dict) -> None:
    shape = (int(rig["height"]), int(rig["width"]))
    for name, dtype in ARRAYS.items():
        if name in DERIVED:
            continue
        a = arrays.get(name)
        if a is None:
            raise FrameFormatError(f"frame {base} lacks the array {name!r}")
        if a.dtype != dtype or a.shape[:2] != shape:
            raise FrameFormatError(f"frame {base}: array {name!r} is {a.dtype} {a.shape}, "
                                   f"expected {np.dtype(dtype)} {shape}")


def _check_sums(base: Path, arrays: dict[str, NDArray], sums: object) -> None:
    if not isinstance(sums, dict) or set(sums) != set(arrays):
        raise FrameFormatError(f"frame {base}: its checksums name other arrays than it holds")
    for name, a in arrays.items():
        if array_checksum(a) != sums[name]:
            raise FrameFormatError(f"frame {base}: array {name!r} does not match its "
                                   "checksum (damaged, or another frame's)")
