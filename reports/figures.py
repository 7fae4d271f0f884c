"""Figures from results: bar charts and detection panels (PNG, matplotlib's Agg backend)."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def fn_fp_bars(table: pd.DataFrame) -> bytes:
    """Grouped bars of false negatives and false positives per method, with the paper's
    numbers as hollow bars where it has them."""
    methods = table["method"].tolist()
    x = np.arange(len(methods))
    fig, ax = plt.subplots(figsize=(max(6, 0.8 * len(methods)), 3.6))
    ax.bar(x - 0.2, table["false_negatives"], 0.38, label="false negatives", color="#c0504d")
    ax.bar(x + 0.2, table["false_positives"], 0.38, label="false positives", color="#4f81bd")
    if "paper_fn" in table:
        ax.bar(x - 0.2, table["paper_fn"].fillna(0), 0.38, fill=False, edgecolor="k",
               linestyle="--", label="paper (Olson 2000)")
        ax.bar(x + 0.2, table["paper_fp"].fillna(0), 0.38, fill=False, edgecolor="k",
               linestyle="--")
    ax.set_xticks(x, methods)
    ax.set_xlabel("smoothing scale (pixels) or method")
    ax.set_ylabel("count")
    ax.legend(frameon=False, fontsize=8)
    ax.spines[["top", "right"]].set_visible(False)
    return _png(fig)


def detection_panels(panels: list[dict]) -> bytes:
    """Frames with detections drawn, like the paper's Fig. 7.

    Each panel: ``image`` (H, W) linear grey, ``title``, ``candidates`` (list of dicts with
    ``ends`` [[x0, y0], [x1, y1]] and ``correct``), optional ``truth`` (list of end-point
    pairs) and ``crop`` (x0, y0, x1, y1).
    """
    n = max(1, len(panels))
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 3.8), squeeze=False)
    for ax, p in zip(axes[0], panels, strict=False):
        img = np.clip(p["image"], 0, 1) ** (1 / 2.2)
        ax.imshow(img, cmap="gray", vmin=0, vmax=1)
        for (x0, y0), (x1, y1) in p.get("truth", []):
            ax.plot([x0, x1], [y0, y1], color="yellow", lw=1, ls=":")
        for c in p["candidates"]:
            (x0, y0), (x1, y1) = c["ends"]
            ax.plot([x0, x1], [y0, y1], color="lime" if c["correct"] else "red", lw=2.2)
        if "crop" in p:
            x0, y0, x1, y1 = p["crop"]
            ax.set_xlim(x0, x1)
            ax.set_ylim(y1, y0)
        ax.set_title(p.get("title", ""), fontsize=9)
        ax.axis("off")
    for ax in axes[0][len(panels):]:
        ax.axis("off")
    return _png(fig)


def image_grid(images: list[list[np.ndarray]], row_titles: list[str],
               col_titles: list[str]) -> bytes:
    """A grid of grey images (edge maps or photographs), titled by row and column."""
    rows, cols = len(images), len(images[0]) if images else 0
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.0 * rows), squeeze=False)
    for r in range(rows):
        for c in range(cols):
            ax = axes[r][c]
            im = images[r][c]
            ax.imshow(im, cmap="gray" if im.dtype != bool else "gray_r",
                      vmin=0, vmax=1, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(col_titles[c], fontsize=8)
            if c == 0:
                ax.set_ylabel(row_titles[r], fontsize=8)
    return _png(fig)
