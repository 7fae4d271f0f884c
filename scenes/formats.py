"""The file formats other stereo tools read: Middlebury 2014 and KITTI 2015 layouts.

What is written, and how it encodes the frame's arrays:

- **images**: 8-bit grey PNG, ``round(255 * clip(I, 0, 1) ** (1 / 2.2))`` of the linear
  grey image ``I`` (noise included: what the matcher sees), 2.2 being the renderer's
  display gamma; :func:`decode_image` inverts it (to 8-bit precision).
- **PFM** (Middlebury's disparity and our range maps): ``Pf``, width and height, scale
  ``-1.0`` (little-endian float32), then the rows *bottom to top*, as the format says;
  ``inf`` where there is no value.
- **KITTI disparity PNG**: uint16, ``round(disparity * 256)``, 0 = no value.
- **calibration**: Middlebury's ``calib.txt`` (``cam0``, ``cam1``, ``doffs``,
  ``baseline`` in mm, ``width``, ``height``, ``ndisp``, ``isint``, ``vmin``, ``vmax``)
  and KITTI's ``calib_cam_to_cam`` file with the rectified projection matrices
  ``P_rect_02`` / ``P_rect_03`` of the left and right cameras. Both give the disparity
  offset ``doffs = cx_right - cx_left``, so depth is ``Z = fx * B / (d + doffs)``.

The layouts' file names are templates filled in one place (:class:`Layout`); results of a
matcher follow each benchmark's own convention (Middlebury ``NAME/disp0.pfm``, KITTI
``disp_0/NNNNNN_10.png``). Pure I/O with numpy and OpenCV: nothing here renders.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rangescale.camera import PinholeCamera, StereoRig
from scenes.render import DISPLAY_GAMMA

#: KITTI's fixed-point scale of a disparity PNG: value = disparity * 256.
KITTI_SCALE = 256.0
#: Mask values of Middlebury's ``mask0nocc.png``.
MASK_VISIBLE, MASK_OCCLUDED, MASK_UNKNOWN = 255, 128, 0


# --- PFM ----------------------------------------------------------------------------------

def encode_pfm(array: ArrayLike) -> bytes:
    """A float map as the bytes of a grey PFM file (``Pf``, little-endian, rows bottom
    to top).

    Parameters
    ----------
    array : (H, W) array_like of float
        Stored as float32; NaN is written as ``inf`` (PFM's "no value").

    Returns
    -------
    bytes

    Raises
    ------
    ValueError
        When ``array`` is not 2-dimensional or is empty.
    TypeError
        When it is not real-valued.

    Examples
    --------
    >>> encode_pfm([[1.0, 2.0]])[:11]
    b'Pf\\n2 1\\n-1.0\\n'
    """
    a = _float_map(array, "array")
    h, w = a.shape
    body = np.where(np.isnan(a), np.float32(np.inf), a)[::-1].astype("<f4").tobytes()
    return f"Pf\n{w} {h}\n-1.0\n".encode("ascii") + body


def decode_pfm(data: bytes, *, source: str = "PFM data") -> NDArray[np.float32]:
    """The float32 map of a PFM file's bytes, top row first.

    Grey (``Pf``) gives (H, W), colour (``PF``) (H, W, 3). A negative scale means
    little-endian, a positive one big-endian. ``source`` names the file in errors.

    Raises
    ------
    ValueError
        For a header that is not PFM or data of the wrong length, naming ``source``.
    """
    if not isinstance(data, bytes | bytearray | memoryview):
        raise TypeError(f"`data` must be bytes, got {type(data).__name__}")
    data = bytes(data)
    # Three whitespace-separated header fields after the magic, then one whitespace byte.
    m = re.match(rb"(P[fF])\s+(\d+)\s+(\d+)\s+(\S+)\s", data)
    if m is None:
        raise ValueError(f"{source} is not a PFM file (header {data[:16]!r})")
    channels = 1 if m[1] == b"Pf" else 3
    w, h = int(m[2]), int(m[3])
    try:
        scale = float(m[4])
    except ValueError:
        raise ValueError(f"{source}: PFM scale {m[4]!r} is not a number") from None
    if w == 0 or h == 0 or scale == 0 or not math.isfinite(scale):
        raise ValueError(f"{source}: PFM header gives {w}x{h}, scale {scale}")
    body = data[m.end():]
    need = w * h * channels * 4
    if len(body) != need:
        raise ValueError(f"{source}: {len(body)} bytes of PFM data, the header's {w}x{h} "
                         f"needs {need}")
    a = np.frombuffer(body, "<f4" if scale < 0 else ">f4").reshape(h, w, channels)[::-1]
    a = a.astype(np.float32)
    return a[..., 0] if channels == 1 else a


def read_pfm(path: str | Path) -> NDArray[np.float32]:
    """:func:`decode_pfm` of a file; ``FileNotFoundError`` naming it when missing."""
    return decode_pfm(_read_bytes(path), source=str(path))


# --- PNG ----------------------------------------------------------------------------------

def encode_png(array: ArrayLike) -> bytes:
    """A uint8 or uint16 image, (H, W) grey or (H, W, 3) BGR, as PNG bytes."""
    a = np.asarray(array)
    if a.dtype not in (np.uint8, np.uint16):
        raise TypeError(f"`array` must be uint8 or uint16 for PNG, got {a.dtype}")
    if a.ndim not in (2, 3) or a.size == 0:
        raise ValueError(f"`array` must be a non-empty (H, W) or (H, W, 3) image, got shape "
                         f"{a.shape}")
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(a))
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 / uint16 image
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def read_png(path: str | Path, *, grey: bool = False) -> NDArray:
    """A PNG (or any image OpenCV reads) with its own bit depth (``IMREAD_UNCHANGED``);
    with ``grey``, colour is converted to grey (OpenCV's luma of the stored values).

    Raises
    ------
    FileNotFoundError
        When the file is missing.
    ValueError
        When OpenCV cannot decode it, naming the file.
    """
    data = np.frombuffer(_read_bytes(path), np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path} is not an image OpenCV can read")
    if grey and img.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        img = cv2.cvtColor(img, code)
    return img


def encode_image(image: ArrayLike) -> NDArray[np.uint8]:
    """Linear grey in [0, 1] as the 8-bit gamma-encoded image a camera would deliver:
    ``round(255 * clip(I, 0, 1) ** (1 / 2.2))``.

    Examples
    --------
    >>> encode_image([[0.0, 0.5, 1.0]]).tolist()
    [[0, 186, 255]]
    """
    a = _float_map(image, "image")
    if np.isnan(a).any():
        raise ValueError("`image` contains NaN")
    return np.rint(255.0 * np.clip(a, 0, 1) ** (1.0 / DISPLAY_GAMMA)).astype(np.uint8)


def decode_image(image: ArrayLike) -> NDArray[np.float32]:
    """An 8- or 16-bit gamma-encoded grey image as linear float32 in [0, 1] (the inverse
    of :func:`encode_image`, to the precision of the integers)."""
    a = np.asarray(image)
    if a.dtype not in (np.uint8, np.uint16) or a.ndim != 2:
        raise TypeError(f"`image` must be a (H, W) uint8 or uint16 image, got {a.dtype} "
                        f"{a.shape}")
    top = float(np.iinfo(a.dtype).max)
    return ((a.astype(np.float64) / top) ** DISPLAY_GAMMA).astype(np.float32)


def encode_kitti_disparity(disparity: ArrayLike,
                           valid: ArrayLike | None = None) -> tuple[NDArray[np.uint16], int]:
    """Disparity as KITTI's uint16 map, ``round(d * 256)``, 0 where there is none.

    Parameters
    ----------
    disparity : (H, W) array_like
        Disparity in pixels; non-finite or non-positive values have none.
    valid : (H, W) array_like of bool, optional
        Where to write a value (default: where ``disparity`` is finite and positive).

    Returns
    -------
    png : (H, W) ndarray of uint16
        Values below 1/512 px are stored as 1 (the smallest disparity KITTI can hold).
    unrepresentable : int
        Pixels with a disparity of 65535.5 / 256 px or more, which the format cannot hold:
        they are stored as 0 (no value).
    """
    d = _float_map(disparity, "disparity").astype(np.float64)
    ok = np.isfinite(d) & (d > 0)
    if valid is not None:
        v = np.asarray(valid)
        if v.shape != d.shape or v.dtype != bool:
            raise ValueError(f"`valid` must be a bool mask of shape {d.shape}, got "
                             f"{v.dtype} {v.shape}")
        ok &= v
    scaled = np.rint(np.where(ok, d, 0.0) * KITTI_SCALE)
    too_big = ok & (scaled > np.iinfo(np.uint16).max)
    out = np.where(ok & ~too_big, np.clip(scaled, 1, None), 0).astype(np.uint16)
    return out, int(too_big.sum())


def decode_kitti_disparity(png: ArrayLike, *, source: str = "disparity") -> NDArray[np.float32]:
    """KITTI's uint16 disparity map in pixels, NaN where it holds 0 (no value)."""
    a = np.asarray(png)
    if a.dtype != np.uint16 or a.ndim != 2:
        raise ValueError(f"{source} must be a 16-bit grey PNG (KITTI disparity * 256), got "
                         f"{a.dtype} with shape {a.shape}")
    return np.where(a > 0, a.astype(np.float32) / np.float32(KITTI_SCALE),
                    np.float32(np.nan)).astype(np.float32)


# --- calibration --------------------------------------------------------------------------

@dataclass(frozen=True)
class Calibration:
    """A rectified pair's calibration, as both benchmarks' files state it.

    ``cx_right - cx`` is Middlebury's ``doffs``; depth is ``Z = fx * B / (d + doffs)``.
    ``ndisp`` bounds the disparity search (``0 .. ndisp - 1``); ``vmin`` / ``vmax`` bound
    the true disparities (Middlebury's values for display; 0 when unknown).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    cx_right: float
    baseline_m: float
    width: int
    height: int
    ndisp: int = 0
    vmin: float = 0.0
    vmax: float = 0.0

    @property
    def doffs(self) -> float:
        return self.cx_right - self.cx

    @property
    def camera(self) -> PinholeCamera:
        """The left camera."""
        return PinholeCamera(self.fx, self.fy, self.cx, self.cy, self.width, self.height)

    @property
    def rig(self) -> StereoRig:
        return StereoRig(self.camera, self.baseline_m)

    def range_from_disparity(self, disparity: ArrayLike) -> NDArray[np.float64]:
        """Range along each left pixel's ray, ``fx B / (d + doffs)`` times the ray's
        length per unit depth; NaN where ``d + doffs`` is not positive or not finite."""
        d = np.asarray(disparity, np.float64) + self.doffs
        return self.camera.depth_to_range(self.rig.disparity_to_depth(d))

    @classmethod
    def of_rig(cls, rig: dict, *, ndisp: int = 0, vmin: float = 0.0,
               vmax: float = 0.0) -> Calibration:
        """The calibration of a frame's ``rig`` record (same intrinsics both sides)."""
        return cls(float(rig["fx"]), float(rig["fy"]), float(rig["cx"]), float(rig["cy"]),
                   float(rig["cx"]), float(rig["baseline"]), int(rig["width"]),
                   int(rig["height"]), int(ndisp), float(vmin), float(vmax))


def _num(x: float) -> str:
    """The shortest text that reads back as the same float (``700``, ``374.5``)."""
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


def middlebury_calib(cal: Calibration) -> str:
    """Middlebury 2014's ``calib.txt`` of ``cal`` (baseline in millimetres)."""
    def cam(cx: float) -> str:
        return (f"[{_num(cal.fx)} 0 {_num(cx)}; 0 {_num(cal.fy)} {_num(cal.cy)}; 0 0 1]")

    lines = [f"cam0={cam(cal.cx)}", f"cam1={cam(cal.cx_right)}", f"doffs={_num(cal.doffs)}",
             f"baseline={_num(cal.baseline_m * 1000.0)}", f"width={cal.width}",
             f"height={cal.height}", f"ndisp={cal.ndisp}", "isint=0",
             f"vmin={_num(cal.vmin)}", f"vmax={_num(cal.vmax)}"]
    return "\n".join(lines) + "\n"


def _matrix(text: str, rows: int, cols: int, what: str) -> NDArray[np.float64]:
    values = [float(v) for v in re.split(r"[\s;,\[\]]+", text.strip()) if v]
    if len(values) != rows * cols:
        raise ValueError(f"{what}: expected {rows * cols} numbers, got {len(values)}")
    return np.array(values).reshape(rows, cols)


def parse_middlebury_calib(text: str, *, source: str = "calib.txt") -> Calibration:
    """Read a Middlebury 2014 ``calib.txt``; ``ValueError`` naming ``source`` and the key
    when one is missing or unreadable."""
    keys = {}
    for line in text.splitlines():
        k, sep, v = line.partition("=")
        if sep:
            keys[k.strip()] = v.strip()
    try:
        cam0 = _matrix(keys["cam0"], 3, 3, f"{source}: cam0")
        # cam1's principal point gives doffs; a file with doffs alone says it directly.
        cx_right = (_matrix(keys["cam1"], 3, 3, f"{source}: cam1")[0, 2] if "cam1" in keys
                    else cam0[0, 2] + float(keys["doffs"]))
        cal = Calibration(
            fx=cam0[0, 0], fy=cam0[1, 1], cx=cam0[0, 2], cy=cam0[1, 2], cx_right=cx_right,
            baseline_m=float(keys["baseline"]) / 1000.0, width=int(keys["width"]),
            height=int(keys["height"]), ndisp=int(keys.get("ndisp", 0)),
            vmin=float(keys.get("vmin", 0)), vmax=float(keys.get("vmax", 0)))
    except KeyError as exc:
        raise ValueError(f"{source} lacks the key {exc.args[0]!r}") from None
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}".splitlines()[0]) from None
    _check_calibration(cal, source)
    return cal


def kitti_calib(cal: Calibration) -> str:
    """A KITTI ``calib_cam_to_cam`` file of ``cal``: size, rectifying rotation and
    projection of camera 02 (left, the reference: no translation) and 03 (right,
    ``P[0, 3] = -fx * B``)."""
    def p(cx: float, tx: float) -> str:
        return " ".join(_num(v) for v in (cal.fx, 0, cx, tx, 0, cal.fy, cal.cy, 0, 0, 0, 1, 0))

    size = f"{cal.width} {cal.height}"
    eye = "1 0 0 0 1 0 0 0 1"
    return "\n".join([
        f"S_rect_02: {size}", f"R_rect_02: {eye}", f"P_rect_02: {p(cal.cx, 0.0)}",
        f"S_rect_03: {size}", f"R_rect_03: {eye}",
        f"P_rect_03: {p(cal.cx_right, -cal.fx * cal.baseline_m)}"]) + "\n"


def parse_kitti_calib(text: str, *, source: str = "calib_cam_to_cam") -> Calibration:
    """Read the rectified cameras 02 and 03 of a KITTI ``calib_cam_to_cam`` file.

    The baseline is ``(P_rect_02[0, 3] - P_rect_03[0, 3]) / fx`` (both matrices project
    from the rectified reference camera); the size is ``S_rect_02``.
    """
    keys = {}
    for line in text.splitlines():
        k, sep, v = line.partition(":")
        if sep:
            keys[k.strip()] = v.strip()
    try:
        p2 = _matrix(keys["P_rect_02"], 3, 4, f"{source}: P_rect_02")
        p3 = _matrix(keys["P_rect_03"], 3, 4, f"{source}: P_rect_03")
        w, h = (round(float(v)) for v in keys["S_rect_02"].split())
    except KeyError as exc:
        raise ValueError(f"{source} lacks the key {exc.args[0]!r}") from None
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}".splitlines()[0]) from None
    fx = p2[0, 0]
    cal = Calibration(fx=fx, fy=p2[1, 1], cx=p2[0, 2], cy=p2[1, 2], cx_right=p3[0, 2],
                      baseline_m=(p2[0, 3] - p3[0, 3]) / fx if fx else float("nan"),
                      width=w, height=h)
    _check_calibration(cal, source)
    return cal


def _check_calibration(cal: Calibration, source: str) -> None:
    try:
        cal.rig  # noqa: B018 - builds the camera and rig, which validate themselves
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {exc}") from None


# --- layouts ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Layout:
    """The file names of one benchmark's layout, as templates of a frame's ``name``.

    ``files`` maps a role (``left``, ``right``, ``disparity``, ...) to a path relative to
    the set's folder; ``result`` is where a matcher's disparity for the frame goes,
    relative to a results folder, in the benchmark's own convention.
    """

    name: str
    files: dict[str, str]
    result: str
    disparity_format: str  # "pfm" or "kitti-png"

    def path(self, role: str, name: str) -> str:
        return self.files[role].format(name=name)

    def result_path(self, name: str) -> str:
        return self.result.format(name=name)

    def result_file(self, results: str | Path, name: str) -> Path:
        """The matcher's file for frame ``name`` in a results folder: the layout's
        ``result_path``, or for KITTI a bare ``NNNNNN_10.png`` at the folder's top (as
        some tools write them) when only that exists."""
        path = Path(results) / self.result_path(name)
        bare = Path(results) / Path(self.result_path(name)).name
        return bare if self is KITTI and not path.is_file() and bare.is_file() else path

    def frame_names(self, root: str | Path) -> list[str]:
        """The names of the frames in a folder of this layout (sorted): Middlebury's
        sub-folders with an ``im0.png``, KITTI's ``image_2/NNNNNN_10.png``."""
        root = Path(root)
        left = self.files["left"]
        if self.name == "middlebury":
            return sorted(p.parent.name for p in root.glob(f"*/{Path(left).name}"))
        folder, _, pattern = left.partition("/")
        suffix = pattern.replace("{name}", "")
        return sorted(p.name[:-len(suffix)] for p in (root / folder).glob(f"*{suffix}"))

    def read_disparity(self, path: str | Path) -> NDArray[np.float32]:
        """A disparity file of this layout in pixels, NaN where it has no value (PFM:
        non-finite; KITTI: 0)."""
        if self.disparity_format == "pfm":
            d = read_pfm(path)
            if d.ndim != 2:
                raise ValueError(f"{path} is a colour PFM; a disparity map is grey (Pf)")
            return np.where(np.isfinite(d), d, np.float32(np.nan)).astype(np.float32)
        return decode_kitti_disparity(read_png(path), source=str(path))

    def encode_disparity(self, disparity: ArrayLike) -> bytes:
        """A matcher's disparity (NaN where none) as this layout's result file."""
        if self.disparity_format == "pfm":
            return encode_pfm(disparity)
        return encode_png(encode_kitti_disparity(disparity)[0])


MIDDLEBURY = Layout(
    "middlebury",
    {"left": "{name}/im0.png", "right": "{name}/im1.png", "disparity": "{name}/disp0.pfm",
     "mask": "{name}/mask0nocc.png", "calib": "{name}/calib.txt",
     "range": "{name}/range0.pfm", "instance": "{name}/instance0.png",
     "record": "{name}/frame.json"},
    result="{name}/disp0.pfm", disparity_format="pfm")
KITTI = Layout(
    "kitti",
    {"left": "image_2/{name}_10.png", "right": "image_3/{name}_10.png",
     "disparity": "disp_occ_0/{name}_10.png", "disparity_noc": "disp_noc_0/{name}_10.png",
     "calib": "calib_cam_to_cam/{name}.txt", "objects": "obj_map/{name}_10.png",
     "range": "range_2/{name}_10.pfm", "instance": "instance_2/{name}_10.png",
     "record": "frames/{name}.json"},
    result="disp_0/{name}_10.png", disparity_format="kitti-png")
#: The layouts by name (``--format``).
LAYOUTS = {"middlebury": MIDDLEBURY, "kitti": KITTI}


def layout(name: str) -> Layout:
    """The layout called ``name``; ``ValueError`` listing the known ones otherwise."""
    if name not in LAYOUTS:
        raise ValueError(f"unknown layout {name!r}; choose one of {sorted(LAYOUTS)}")
    return LAYOUTS[name]


def detect_layout(root: str | Path) -> Layout:
    """The layout of a folder of pairs: KITTI when it has ``image_2/``, Middlebury when a
    sub-folder has an ``im0.png``; ``ValueError`` naming the folder otherwise."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"no folder {str(root)!r}")
    if (root / "image_2").is_dir():
        return KITTI
    if MIDDLEBURY.frame_names(root):
        return MIDDLEBURY
    raise ValueError(f"{root} holds neither layout: no image_2/ (KITTI 2015) and no "
                     "sub-folder with im0.png (Middlebury 2014)")


def read_calibration(lay: Layout, root: str | Path, name: str) -> Calibration:
    """The calibration of frame ``name`` of a set in layout ``lay``."""
    path = Path(root) / lay.path("calib", name)
    text = _read_bytes(path).decode("utf-8", errors="replace")
    if lay is MIDDLEBURY:
        return parse_middlebury_calib(text, source=str(path))
    return parse_kitti_calib(text, source=str(path))


# --- helpers ------------------------------------------------------------------------------

def _read_bytes(path: str | Path) -> bytes:
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no file {str(p)!r}")
    return p.read_bytes()


def _float_map(array: ArrayLike, name: str) -> NDArray[np.float32]:
    a = np.asarray(array)
    if a.dtype.kind not in "buif":
        raise TypeError(f"`{name}` must be a real-valued array, got dtype {a.dtype}")
    if a.ndim != 2 or a.size == 0:
        raise ValueError(f"`{name}` must be a non-empty 2-dimensional array, got shape "
                         f"{a.shape}")
    return a.astype(np.float32)
