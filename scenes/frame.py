"""The rendered frame and its on-disk format: one compressed ``.npz`` and one ``.json``.

``NAME.npz`` holds the arrays; ``NAME.json`` the spec, the rig and the object records.
Both are written to a temporary file and renamed, so a reader never sees half a frame.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from rangescale.camera import PinholeCamera, StereoRig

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


def _atomic_write(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and a rename."""
    _atomic_write(Path(path), lambda fh: fh.write(data))


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file and a rename."""
    atomic_write_bytes(path, text.encode())


def save_frame(frame: Frame, path: str | os.PathLike) -> Path:
    """Write ``frame`` as ``path.npz`` and ``path.json`` (``path`` without suffix)."""
    base = Path(path)
    base = base.with_suffix("") if base.suffix in (".npz", ".json") else base
    meta = {"spec": frame.spec, "rig": frame.rig, "records": frame.records}
    # The arrays first: a .json beside a frame means the frame is complete.
    stored = {k: v for k, v in frame.arrays.items() if k not in DERIVED}
    _atomic_write(base.with_suffix(".npz"), lambda fh: _savez(fh, stored))
    atomic_write_text(base.with_suffix(".json"), json.dumps(meta, indent=1, sort_keys=True))
    return base


#: Arrays recomputed from depth on load rather than stored (they are exact functions of it).
DERIVED = ("range", "disparity")


def _savez(fh, arrays: dict[str, NDArray]) -> None:
    # np.savez_compressed at zlib's fastest level: a third of the time of the default
    # level for about 10% more bytes.
    with zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, array in arrays.items():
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


def load_frame(path: str | os.PathLike) -> Frame:
    """Read a frame written by :func:`save_frame`."""
    base = Path(path)
    base = base.with_suffix("") if base.suffix in (".npz", ".json") else base
    if not base.with_suffix(".json").exists() or not base.with_suffix(".npz").exists():
        raise FileNotFoundError(f"no frame at {base} (expected {base.name}.npz and .json)")
    meta = json.loads(base.with_suffix(".json").read_text())
    with np.load(base.with_suffix(".npz")) as data:
        arrays = with_derived({k: data[k] for k in data.files}, meta["rig"])
    missing = set(ARRAYS) - set(arrays)
    if missing:
        raise ValueError(f"frame {base} lacks arrays {sorted(missing)}")
    return Frame(arrays, meta["spec"], meta["rig"], meta["records"])
