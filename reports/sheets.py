"""Contact sheets: a grid of (left image, depth, ground-truth edges) rows, one per frame."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray


def _display(image: NDArray) -> NDArray[np.uint8]:
    """Linear [0, 1] grey to gamma-encoded 8-bit BGR."""
    g = (np.clip(image, 0, 1) ** (1 / 2.2) * 255).astype(np.uint8)
    return cv2.cvtColor(g, cv2.COLOR_GRAY2BGR)


def _depth(depth: NDArray) -> NDArray[np.uint8]:
    d = np.where(np.isfinite(depth), depth, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = 1.0 / d  # near is bright, far dark; a fixed scale of 0.5-50 m
    scaled = np.clip((np.nan_to_num(inv, nan=0.0) - 0.02) / (2.0 - 0.02), 0, 1) ** 0.5
    out = cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    out[~np.isfinite(d)] = 0
    return out


def contact_sheet(rows: list[dict], *, width: int = 300) -> NDArray[np.uint8]:
    """A BGR image: per frame, its left image, depth and edge map side by side.

    ``rows`` are dicts with ``left``, ``depth`` and ``edges`` arrays and a ``label``.
    """
    tiles = []
    for row in rows:
        h, w = row["left"].shape
        size = (width, round(h * width / w))
        panels = [_display(row["left"]), _depth(row["depth"]),
                  cv2.cvtColor((row["edges"] * 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)]
        panels = [cv2.resize(p, size, interpolation=cv2.INTER_AREA) for p in panels]
        strip = np.concatenate(panels, axis=1)
        cv2.putText(strip, str(row.get("label", "")), (5, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (0, 255, 255), 1, cv2.LINE_AA)
        tiles.append(strip)
    return np.concatenate(tiles, axis=0) if tiles else np.zeros((1, 1, 3), np.uint8)
