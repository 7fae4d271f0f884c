"""Atomic file writes for report outputs (reports depends on no other package of ours)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np


def write_atomic(path: str | os.PathLike, data: bytes | str) -> None:
    """Write to a temporary file beside ``path``, then rename it into place.

    The file gets the mode an ordinary ``open()`` would give (``0o666`` less the umask);
    ``mkstemp`` alone would make every report 0600. Only a regular file is replaced: a
    symbolic link, a device or a folder at ``path`` is a ``ValueError``, so that a report
    never lands outside its run folder nor replaces a device node.
    """
    path = Path(path)
    if path.is_symlink():
        raise ValueError(f"{path} is a symbolic link; refusing to replace it")
    if path.exists() and not path.is_file():
        raise ValueError(f"{path} is not a regular file; refusing to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
        umask = os.umask(0o022)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_json(path: str | os.PathLike):
    """A JSON file's content, or a one-line ``ValueError`` naming the file and what is
    wrong: not UTF-8 (with the offset of the first bad byte), or not valid JSON (where).
    A leading UTF-8 byte-order mark is read past."""
    path = Path(path)
    raw = path.read_bytes().removeprefix(b"\xef\xbb\xbf")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is damaged: not UTF-8 text (byte 0x{raw[exc.start]:02x} "
                         f"at offset {exc.start})") from None
    try:
        return json.loads(text)
    except ValueError as exc:
        raise ValueError(f"{path} is damaged: not valid JSON ({exc})") from None


def read_manifest(run: str | os.PathLike) -> dict:
    """A run folder's ``manifest.json``, or a one-line ``FileNotFoundError`` /
    ``ValueError`` saying why it cannot serve."""
    path = Path(run) / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"no manifest.json in {Path(run)} (run `harness run` first)")
    manifest = read_json(path)
    if not isinstance(manifest, dict):
        raise ValueError(f"{path} is not a run manifest (a JSON object), got "
                         f"{type(manifest).__name__}")
    return manifest


def encode_png(image: np.ndarray) -> bytes:
    """A uint8 image, (H, W) grey or (H, W, 3) BGR, as PNG bytes (OpenCV)."""
    ok, buf = cv2.imencode(".png", image)
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise ValueError("PNG encoding failed")
    return buf.tobytes()
