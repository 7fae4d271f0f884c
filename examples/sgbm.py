"""An outside matcher on an exported set: OpenCV's StereoSGBM (or, for comparison, this
project's own ``stereo_match`` on the same 8-bit files), writing its disparities where
``harness score-disparity`` and ``[pipeline] range_source = "disparity-files"`` look::

    harness export table1 --format kitti --out exports/table1-kitti
    python examples/sgbm.py exports/table1-kitti --out results/sgbm-kitti
    python examples/sgbm.py exports/table1-kitti --out results/ours-kitti --matcher rangescale
    harness score-disparity results/sgbm-kitti --truth exports/table1-kitti

Only OpenCV and numpy are needed to read and write the files, as for any other tool:

- Middlebury 2014 layout: one folder per frame with ``im0.png``, ``im1.png`` and
  ``calib.txt`` (its ``ndisp`` bounds the search); the result is ``NAME/disp0.pfm``,
  float32, ``inf`` where the matcher gives no disparity.
- KITTI 2015 layout: ``image_2/NNNNNN_10.png`` and ``image_3/NNNNNN_10.png``; the result
  is ``disp_0/NNNNNN_10.png``, uint16, ``round(disparity * 256)``, 0 where none.

The images are 8-bit grey, gamma-encoded as a camera delivers them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np


def sgbm(left: np.ndarray, right: np.ndarray, ndisp: int) -> np.ndarray:
    """StereoSGBM with common settings (5x5 blocks, P1/P2 for a grey image, the
    left-right check and speckle filter on): disparity in pixels, NaN where none."""
    ndisp = 16 * -(-ndisp // 16)  # SGBM wants a multiple of 16
    matcher = cv2.StereoSGBM_create(minDisparity=0, numDisparities=ndisp, blockSize=5,
                                    P1=8 * 25, P2=32 * 25, disp12MaxDiff=1,
                                    uniquenessRatio=10, speckleWindowSize=100,
                                    speckleRange=2)
    d = matcher.compute(left, right).astype(np.float32) / 16.0  # fixed point, 4 bits
    return np.where(d > 0, d, np.nan).astype(np.float32)


def ours(left: np.ndarray, right: np.ndarray, ndisp: int) -> np.ndarray:
    """rangescale.stereo_match on the same files, their gamma undone (it works on linear
    intensities, as the harness gives it)."""
    from rangescale import stereo_match

    def linear(u8: np.ndarray) -> np.ndarray:
        return ((u8 / 255.0) ** 2.2).astype(np.float32)

    disp = stereo_match(linear(left), linear(right), ndisp)
    return np.where(disp.valid, disp.values, np.nan).astype(np.float32)


MATCHERS = {"sgbm": sgbm, "rangescale": ours}


def frames(root: Path) -> list[tuple[str, Path, Path, int | None]]:
    """(name, left, right, ndisp or None) of every frame of a set in either layout."""
    if (root / "image_2").is_dir():
        return [(p.name[:-len("_10.png")], p, root / "image_3" / p.name, None)
                for p in sorted((root / "image_2").glob("*_10.png"))]
    out = []
    for calib in sorted(root.glob("*/calib.txt")):
        keys = dict(line.split("=", 1) for line in calib.read_text().splitlines()
                    if "=" in line)
        out.append((calib.parent.name, calib.parent / "im0.png", calib.parent / "im1.png",
                    int(keys["ndisp"])))
    return out


def write(disparity: np.ndarray, path: Path, kitti: bool) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if kitti:
        png = np.where(np.isfinite(disparity), np.rint(disparity * 256), 0)
        ok = cv2.imwrite(str(path), np.clip(png, 0, 65535).astype(np.uint16))
    else:  # OpenCV writes PFM rows bottom to top, little-endian, as the format says
        ok = cv2.imwrite(str(path), np.where(np.isfinite(disparity), disparity,
                                             np.inf).astype(np.float32))
    if not ok:
        raise OSError(f"cannot write {path}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("set", type=Path, help="a folder `harness export` wrote")
    parser.add_argument("--out", type=Path, required=True, help="the results folder")
    parser.add_argument("--matcher", choices=sorted(MATCHERS), default="sgbm")
    parser.add_argument("--ndisp", type=int, default=128,
                        help="disparity search range for KITTI sets (Middlebury's calib.txt "
                             "gives its own)")
    args = parser.parse_args(argv)
    todo = frames(args.set)
    if not todo:
        print(f"{args.set}: no frames in either layout", file=sys.stderr)
        return 2
    kitti = (args.set / "image_2").is_dir()
    match = MATCHERS[args.matcher]
    for name, left_path, right_path, ndisp in todo:
        left = cv2.imread(str(left_path), cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(str(right_path), cv2.IMREAD_GRAYSCALE)
        d = match(left, right, ndisp or args.ndisp)
        write(d, args.out / (f"disp_0/{name}_10.png" if kitti else f"{name}/disp0.pfm"), kitti)
    print(f"{len(todo)} disparity maps from {args.matcher} in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
