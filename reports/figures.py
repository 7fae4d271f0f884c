"""Figures from results: bar charts, detection panels and image grids, as PNG bytes.

Every figure is made with matplotlib's object API (:class:`matplotlib.figure.Figure` on
its own Agg canvas): nothing here touches ``pyplot``, the global backend or ``rcParams``,
so importing this module changes no state of the importing program, and a figure is
garbage as soon as the function that made it returns.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from itertools import pairwise

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

#: Resolution of the charts (dots per inch); image panels use :data:`IMAGE_DPI`.
DPI = 110
#: Resolution of figures that show frames, so that one-pixel edges survive.
IMAGE_DPI = 130
#: Tick-label angles tried in turn until neighbouring labels no longer touch.
_ROTATIONS = (0, 30, 90)
#: Smallest gap, in pixels, between two neighbouring tick labels.
_LABEL_GAP_PX = 2.0
#: Colours of the run's bars and the paper's hollow bars.
_FN_COLOUR, _FP_COLOUR = "#c0504d", "#4f81bd"


def _figure(width: float, height: float) -> Figure:
    """A new figure of ``width`` x ``height`` inches with constrained layout, drawn by Agg.

    The canvas is attached here so that ``fig.canvas.get_renderer()`` works before saving
    (label fitting measures text with it).
    """
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig: Figure, *, dpi: int = DPI) -> bytes:
    """PNG bytes of ``fig`` (the one way every report figure is encoded).

    Parameters
    ----------
    fig : Figure
        Any figure; it is not kept or closed (there is no pyplot state to release).
    dpi : int, optional
        Dots per inch of the image.

    Returns
    -------
    bytes
        The PNG file, cropped to the drawn content with a small margin.
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", pad_inches=0.05,
                facecolor="white")
    return buf.getvalue()


def _labels_collide(fig: Figure, labels: Sequence) -> bool:
    """Whether any two neighbouring tick labels (drawn) come within ``_LABEL_GAP_PX``."""
    renderer = fig.canvas.get_renderer()
    boxes = [t.get_window_extent(renderer) for t in labels if t.get_text()]
    return any(a.x1 + _LABEL_GAP_PX > b.x0 and a.x0 < b.x1 + _LABEL_GAP_PX
               for a, b in pairwise(boxes))


def fit_xticklabels(fig: Figure, ax) -> int:
    """Rotate the x tick labels of ``ax`` by the first angle of 0, 30 or 90 degrees at
    which neighbouring labels leave a gap; return the angle.

    Rotated labels are anchored at their right end so that each one still ends under its
    tick.
    """
    for angle in _ROTATIONS:
        slanted = 0 < angle < 90
        for t in ax.get_xticklabels():
            t.set_rotation(angle)
            t.set_rotation_mode("anchor" if slanted else "default")
            t.set_horizontalalignment("right" if slanted else "center")
        fig.draw_without_rendering()
        if not _labels_collide(fig, ax.get_xticklabels()):
            return angle
    return _ROTATIONS[-1]


def method_styles(methods: Sequence[str], *, highlight: str = "variable") -> list[dict]:
    """Line keywords (``color``, ``marker``, ``ls``, ``lw``, ``label``, ...) per method:
    ten colours, then the same colours dashed, each with its own marker, so no two of up
    to twenty methods look alike; ``highlight`` (the paper's method) is black and bold."""
    colours = [f"C{i}" for i in range(10)]
    markers = "osD^vP*Xph"
    out = []
    others = 0
    for m in methods:
        if m == highlight:
            out.append({"color": "black", "marker": "o", "ms": 5, "lw": 2.6, "ls": "-",
                        "label": m, "zorder": 5})
            continue
        i = others
        others += 1
        out.append({"color": colours[i % 10], "marker": markers[i % len(markers)], "ms": 4,
                    "lw": 1.2, "ls": "-" if i < 10 else "--", "label": m, "zorder": 3})
    return out


def fn_fp_figure(table: pd.DataFrame) -> Figure:
    """The figure of :func:`fn_fp_bars`, unencoded (for measuring its layout).

    Parameters
    ----------
    table : DataFrame
        One row per method: ``method``, ``false_negatives``, ``false_positives``; optional
        ``paper_fn`` / ``paper_fp`` (NaN where the paper has no number) and ``frames``.

    Returns
    -------
    Figure
        Width grows with the number of methods (0.75 in each, at least 4.5 in).
    """
    for col in ("method", "false_negatives", "false_positives"):
        if col not in table:
            raise ValueError(f"table must have a column {col!r}; it has {list(table.columns)}")
    methods = [str(m) for m in table["method"]]
    n = len(methods)
    x = np.arange(n)
    width = max(4.5, 1.4 + 0.75 * n)
    fig = _figure(width, 3.6)
    ax = fig.subplots()
    w = 0.38
    fn = ax.bar(x - w / 2, table["false_negatives"], w, color=_FN_COLOUR,
                label="false negatives (this run)")
    fp = ax.bar(x + w / 2, table["false_positives"], w, color=_FP_COLOUR,
                label="false positives (this run)")
    for bars in (fn, fp):
        ax.bar_label(bars, fontsize=7, padding=1)
    handles, _ = ax.get_legend_handles_labels()
    paper = [pd.to_numeric(table[c], errors="coerce").to_numpy(float) if c in table
             else np.full(n, np.nan) for c in ("paper_fn", "paper_fp")]
    for offset, values in zip((-w / 2, w / 2), paper, strict=True):
        has = np.isfinite(values)
        # Only where the paper has a number: a zero-height outline would read as "0".
        ax.bar(x[has] + offset, values[has], w, fill=False, edgecolor="0.15", lw=1.0,
               linestyle="--", zorder=3)
    if any(np.isfinite(v).any() for v in paper):
        handles.append(Patch(fill=False, edgecolor="0.15", linestyle="--",
                             label="Olson (2000), Table 1: 48 real images"))
    ax.set_xticks(x, methods, fontsize=9)
    ax.set_xlim(-0.6, n - 0.4)
    ax.set_xlabel("smoothing scale (pixels) or method")
    frames = (f" over {int(table['frames'].iloc[0])} frames"
              if "frames" in table and n and pd.notna(table["frames"].iloc[0]) else "")
    ax.set_ylabel(f"objects missed / false detections{frames}", fontsize=9)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.margins(y=0.08)
    ax.spines[["top", "right"]].set_visible(False)
    # Above the axes, so it covers no bar; on one line when it fits (about 1.9 in an
    # entry), else stacked.
    ax.legend(handles=handles, loc="lower left", bbox_to_anchor=(0, 1.01),
              ncol=len(handles) if 1.9 * len(handles) < width - 0.6 else 1,
              frameon=False, fontsize=8, borderaxespad=0, handlelength=1.4,
              columnspacing=1.2)
    fit_xticklabels(fig, ax)
    return fig


def fn_fp_bars(table: pd.DataFrame) -> bytes:
    """Grouped bars of false negatives and false positives per method, with the paper's
    numbers as hollow dashed bars where it has them (PNG bytes).

    See :func:`fn_fp_figure` for ``table``.
    """
    return _png(fn_fp_figure(table))


def _inset_box(p: dict, shape: tuple[int, int], *, margin: float = 0.6,
               smallest: float = 40.0) -> tuple[float, float, float, float] | None:
    """Bounds (x0, y0, x1, y1) of a zoom around every truth and candidate segment of a
    panel, or None when they already fill a third of the frame or there are none."""
    pts = [xy for seg in p.get("truth", []) for xy in seg]
    pts += [xy for c in p["candidates"] for xy in c["ends"]]
    if not pts:
        return None
    pts = np.asarray(pts, float)
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    h, w = shape
    size = max(x1 - x0, (y1 - y0) * w / h, smallest) * (1 + 2 * margin)
    if size > w / 3:
        return None
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    half_w, half_h = size / 2, size / 2 * h / w
    cx = min(max(cx, half_w), w - half_w)
    cy = min(max(cy, half_h), h - half_h)
    return cx - half_w, cy - half_h, cx + half_w, cy + half_h


def _draw_detections(ax, p: dict) -> None:
    for c in p["candidates"]:
        (x0, y0), (x1, y1) = c["ends"]
        ax.plot([x0, x1], [y0, y1], color="lime" if c["correct"] else "red", lw=2.0,
                solid_capstyle="butt")
    # The true axis on top, thin and dotted, so a correct detection does not hide it.
    for (x0, y0), (x1, y1) in p.get("truth", []):
        ax.plot([x0, x1], [y0, y1], color="yellow", lw=1.0, ls=":", zorder=3)


def detection_panels(panels: list[dict]) -> bytes:
    """Frames with detections drawn, like the paper's Fig. 7 (PNG bytes).

    Parameters
    ----------
    panels : list of dict
        Each: ``image`` (H, W) linear grey in [0, 1], ``title``, ``candidates`` (dicts
        with ``ends`` [[x0, y0], [x1, y1]] and ``correct``), optional ``truth`` (end-point
        pairs) and ``crop`` (x0, y0, x1, y1). A frame whose detections are small gets a
        magnified inset of them.

    Returns
    -------
    bytes
        One row of panels, 4.6 in each, as tall as the frames' aspect asks, with a key.
    """
    n = max(1, len(panels))
    aspect = 0.75
    if panels:
        h, w = np.shape(panels[0]["image"])[:2]
        if "crop" in panels[0]:
            x0, y0, x1, y1 = panels[0]["crop"]
            h, w = y1 - y0, x1 - x0
        aspect = h / w if w else aspect
    fig = _figure(4.6 * n, 4.6 * aspect + 0.5)
    axes = fig.subplots(1, n, squeeze=False)[0]
    for ax, p in zip(axes, panels, strict=False):
        img = np.clip(p["image"], 0, 1) ** (1 / 2.2)
        ax.imshow(img, cmap="gray", vmin=0, vmax=1)
        _draw_detections(ax, p)
        if "crop" in p:
            x0, y0, x1, y1 = p["crop"]
            ax.set_xlim(x0, x1)
            ax.set_ylim(y1, y0)
        else:
            box = _inset_box(p, img.shape[:2])
            if box is not None:
                # Lower left corner, away from the horizon where the detections usually are.
                ins = ax.inset_axes((0.01, 0.01, 0.36, 0.36))
                ins.imshow(img, cmap="gray", vmin=0, vmax=1)
                _draw_detections(ins, p)
                ins.set_xlim(box[0], box[2])
                ins.set_ylim(box[3], box[1])
                ins.set_xticks([])
                ins.set_yticks([])
                for s in ins.spines.values():
                    s.set_edgecolor("white")
                ax.indicate_inset_zoom(ins, edgecolor="white", alpha=0.9)
        ax.set_title(p.get("title", ""), fontsize=9)
        ax.axis("off")
    for ax in axes[len(panels):]:
        ax.axis("off")
    key = [Line2D([], [], color="lime", lw=2, label="correct detection"),
           Line2D([], [], color="red", lw=2, label="false detection"),
           Line2D([], [], color="goldenrod", lw=1.2, ls=":", label="true axis")]
    fig.legend(handles=key, loc="outside lower center", ncol=3, frameon=False, fontsize=8)
    return _png(fig, dpi=IMAGE_DPI)


def image_grid(images: list[list[np.ndarray | None]], row_titles: list[str],
               col_titles: list[str], *, titles: list[list[str]] | None = None) -> bytes:
    """A grid of grey images (edge maps or photographs), titled by row and column.

    Parameters
    ----------
    images : list of list of (H, W) ndarray or None
        Rows of images: floats in [0, 1], or bool maps (drawn black on white). ``None``
        leaves a cell blank.
    row_titles, col_titles : list of str
        One per row, one per column. A short row title labels the row on its left; when
        any is longer than 16 characters, every row title is written above its row.
    titles : list of list of str, optional
        A title per cell (same shape as ``images``), written over each image.

    Returns
    -------
    bytes
        Cells 3.0 in wide, as tall as the first image's aspect asks.
    """
    rows = len(images)
    cols = max((len(r) for r in images), default=0)
    if rows == 0 or cols == 0:
        raise ValueError(f"images must hold at least one image; got {rows} rows")
    if len(row_titles) != rows or len(col_titles) != cols:
        raise ValueError(f"row_titles ({len(row_titles)}) and col_titles ({len(col_titles)}) "
                         f"must match the grid ({rows} x {cols})")
    # Each row as tall as its first image asks (photographs differ in shape).
    aspects = []
    for r in images:
        im = next((i for i in r if i is not None), None)
        aspects.append(im.shape[0] / im.shape[1] if im is not None else 0.75)
    long_rows = any(len(t) > 16 for t in row_titles)
    has_cell_titles = titles is not None or any(col_titles)
    extra = (0.3 if has_cell_titles else 0) + (0.3 if long_rows else 0)
    heights = [3.0 * a + extra for a in aspects]
    fig = _figure(3.0 * cols + (0 if long_rows else 0.3), sum(heights))
    if long_rows:
        subs = fig.subfigures(rows, 1, squeeze=False, height_ratios=heights)[:, 0]
        grids = [sub.subplots(1, cols, squeeze=False)[0] for sub in subs]
    else:
        grids = list(fig.subplots(rows, cols, squeeze=False,
                                  gridspec_kw={"height_ratios": heights}))
    for r in range(rows):
        if long_rows and row_titles[r]:
            subs[r].suptitle(row_titles[r], fontsize=9, x=0.01, ha="left")
        for c in range(cols):
            ax = grids[r][c]
            im = images[r][c] if c < len(images[r]) else None
            if im is None:
                ax.axis("off")
                continue
            edge_map = im.dtype == bool
            # Antialiased resampling: a one-pixel edge shrunk to a third greys out instead
            # of vanishing (nearest-neighbour drops it).
            ax.imshow(im.astype(np.float32) if edge_map else im,
                      cmap="gray_r" if edge_map else "gray", vmin=0, vmax=1,
                      interpolation="antialiased", interpolation_stage="data")
            ax.set_xticks([])
            ax.set_yticks([])
            title = titles[r][c] if titles is not None else (col_titles[c] if r == 0 else "")
            if title:
                ax.set_title(title, fontsize=9)
            if c == 0 and not long_rows and row_titles[r]:
                ax.set_ylabel(row_titles[r], fontsize=9)
    return _png(fig, dpi=IMAGE_DPI)
