"""Real rectified pairs from a folder, as frames without ground truth.

A folder in the Middlebury 2014 layout (``NAME/im0.png``, ``im1.png``, ``calib.txt``) or
the KITTI 2015 layout (``image_2/``, ``image_3/``, ``calib_cam_to_cam/``) holds pairs;
each becomes a :class:`PairSpec` (what identifies it: the folder, its name, a digest of
its files' bytes) and loads as a :class:`~scenes.frame.Frame` with only ``left`` and
``right`` (linear grey, decoded from the gamma-encoded images, :func:`scenes.formats.
decode_image`) and, when the folder has them, the folder's own disparities (``disp0.pfm``
/ ``disp_occ_0/``) as ``disparity``. Its ``rig`` record is the calibration's, with
``doffs`` (depth is ``fx * B / (d + doffs)``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from scenes.formats import (
    Calibration,
    decode_image,
    detect_layout,
    layout,
    read_calibration,
    read_png,
)
from scenes.frame import Frame

#: The ``family`` of every pair's spec (rendered families are named otherwise).
PAIRS_FAMILY = "files"


@dataclass(frozen=True)
class PairSpec:
    """One real pair of a folder: what identifies it, not its pixels.

    ``name`` is the pair's name in its layout (Middlebury folder, KITTI ``NNNNNN``),
    ``digest`` a hash of its files' bytes (so an edited image is another frame). It has
    the parts of :class:`~scenes.spec.SceneSpec` the runner reads: ``content_hash()``,
    ``to_dict()``, ``name``, ``seed`` (0: a pair has no randomness) and no ``objects``.
    """

    layout: str
    root: str
    name: str
    digest: str
    family: str = PAIRS_FAMILY
    seed: int = 0
    objects: tuple = ()

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> PairSpec:
        if not isinstance(data, dict) or data.get("family") != PAIRS_FAMILY:
            raise ValueError(f"not the spec of a real pair: {data!r}"[:200])
        return cls(**{k: (tuple(v) if k == "objects" else v) for k, v in data.items()})

    def content_hash(self) -> str:
        """SHA-256 of the layout, name and file digest (hex, 16 chars); the folder's path
        is left out, so a moved folder is the same data."""
        text = json.dumps([self.layout, self.name, self.digest])
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _files(lay, name: str) -> list[str]:
    roles = ["left", "right", "calib", "disparity"]
    return [lay.path(r, name) for r in roles]


def pair_specs(root: str | Path) -> list[PairSpec]:
    """The pairs of a folder in either layout, by name.

    Raises
    ------
    FileNotFoundError
        When the folder, or a pair's right image or calibration, is missing.
    ValueError
        When the folder is in neither layout or holds no pair.
    """
    root = Path(root).resolve()
    lay = detect_layout(root)
    specs = []
    for name in lay.frame_names(root):
        h = hashlib.sha256()
        for rel in _files(lay, name):
            p = root / rel
            if not p.is_file():
                if rel == lay.path("disparity", name):
                    continue  # the folder's disparities are optional
                raise FileNotFoundError(f"pair {name} of {root} lacks {rel}")
            h.update(rel.encode() + b"\0" + p.read_bytes() + b"\0")
        specs.append(PairSpec(lay.name, str(root), name, h.hexdigest()[:16]))
    if not specs:
        raise ValueError(f"{root} holds no pair")
    return specs


def pair_calibration(rig: dict) -> Calibration:
    """The calibration of a pair's ``rig`` record."""
    return Calibration(rig["fx"], rig["fy"], rig["cx"], rig["cy"], rig["cx"] + rig["doffs"],
                       rig["baseline"], rig["width"], rig["height"], rig.get("ndisp", 0))


def load_pair(spec: PairSpec) -> Frame:
    """The pair as a frame: ``left``, ``right`` and, when the folder has them, its own
    ``disparity`` (NaN where it holds none); ``rig`` from the calibration.

    Raises
    ------
    ValueError
        When the images differ in size from each other or from the calibration, naming
        the file.
    """
    if not isinstance(spec, PairSpec):
        raise TypeError(f"`spec` must be a PairSpec, got {type(spec).__name__}")
    lay = layout(spec.layout)
    root = Path(spec.root)
    cal = read_calibration(lay, root, spec.name)
    arrays = {}
    for role in ("left", "right"):
        path = root / lay.path(role, spec.name)
        img = read_png(path, grey=True)
        if img.dtype not in ("uint8", "uint16"):
            raise ValueError(f"{path} is {img.dtype}; images are 8- or 16-bit")
        arrays[role] = decode_image(img)
    disp = root / lay.path("disparity", spec.name)
    if disp.is_file():
        arrays["disparity"] = lay.read_disparity(disp)
    shape = (cal.height, cal.width)
    for role, a in arrays.items():
        if a.shape != shape:
            raise ValueError(f"{root / lay.path(role, spec.name)} is {a.shape[1]}x"
                             f"{a.shape[0]} pixels; its calibration says "
                             f"{cal.width}x{cal.height}")
    rig = {"fx": cal.fx, "fy": cal.fy, "cx": cal.cx, "cy": cal.cy, "width": cal.width,
           "height": cal.height, "baseline": cal.baseline_m, "doffs": cal.doffs,
           "ndisp": cal.ndisp}
    return Frame(arrays, spec.to_dict(), rig, [])
