"""A real rectified pair in the Middlebury 2014 layout, from scikit-image's bundled copy of
Middlebury's Motorcycle (down-sampled by 4, with its ground-truth disparity), for
``[scenes] source = "files"``::

    python examples/motorcycle.py runs/pairs
    harness run examples/motorcycle-edges.toml --out runs/motorcycle-edges
    harness report runs/motorcycle-edges

Writes ``OUT/motorcycle/im0.png``, ``im1.png`` (the colour photographs as shipped),
``disp0.pfm`` (the ground truth, ``inf`` where unknown) and ``calib.txt`` with the
calibration scikit-image documents for the down-sampled images (focal length 994.978 px,
principal point (311.193, 254.877), doffs 31.086 px, baseline 193.001 mm).
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
from skimage import data

from scenes.formats import Calibration, encode_pfm, encode_png, middlebury_calib
from scenes.store import atomic_write_bytes, atomic_write_text

#: ``skimage.data.stereo_motorcycle``'s calibration, from its docstring.
CALIBRATION = {"fx": 994.978, "cx": 311.193, "cy": 254.877, "doffs": 31.086,
               "baseline_mm": 193.001}


def write_motorcycle(out: Path) -> Path:
    """The pair's folder under ``out``."""
    left, right, disp = data.stereo_motorcycle()
    h, w = disp.shape
    c = CALIBRATION
    finite = disp[np.isfinite(disp)]
    cal = Calibration(c["fx"], c["fx"], c["cx"], c["cy"], c["cx"] + c["doffs"],
                      c["baseline_mm"] / 1000.0, w, h, ndisp=64,
                      vmin=float(np.floor(finite.min())), vmax=float(np.ceil(finite.max())))
    folder = out / "motorcycle"
    for name, rgb in (("im0.png", left), ("im1.png", right)):
        atomic_write_bytes(folder / name, encode_png(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)))
    atomic_write_bytes(folder / "disp0.pfm", encode_pfm(np.where(np.isfinite(disp), disp,
                                                                 np.inf)))
    atomic_write_text(folder / "calib.txt", middlebury_calib(cal))
    return folder


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__.splitlines()[0] + "\nusage: python examples/motorcycle.py OUT",
              file=sys.stderr)
        sys.exit(2)
    print(f"pair written: {write_motorcycle(Path(sys.argv[1]))}")
