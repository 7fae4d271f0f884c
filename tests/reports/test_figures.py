"""Report figures: PNGs that decode to a sensible size, no global matplotlib state, tick
labels that do not overlap, keys that cover no data."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

import reports.edges
import reports.figures
import reports.holes
from reports.figures import (
    DPI,
    IMAGE_DPI,
    detection_panels,
    fn_fp_bars,
    fn_fp_figure,
    image_grid,
)
from tests.limits import SHORT_S

ROOT = Path(__file__).resolve().parents[2]
#: The methods of a Table 1 run, in the report's order.
METHODS = ["1.0", "2.0", "4.0", "all", "variable", "lindeberg", "0.8", "1.6", "3.2"]
#: Olson (2000), Table 1, for the five methods it has.
PAPER = {"1.0": (12, 28), "2.0": (11, 28), "4.0": (13, 14), "all": (7, 45),
         "variable": (8, 18)}
BANDS = ["2-4 m", "4-6 m", "6-10 m", "10-16 m", "16-40 m"]


def _decode(png: bytes) -> np.ndarray:
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img is not None and img.ndim in (2, 3)
    return img


def _in(value: float, low: float, high: float) -> bool:
    return low <= value <= high


def _table(methods: list[str], rng: np.random.Generator) -> pd.DataFrame:
    return pd.DataFrame({
        "method": methods, "frames": 6, "objects": 6,
        "false_negatives": rng.integers(0, 5, len(methods)),
        "false_positives": rng.integers(0, 8, len(methods)),
        "paper_fn": [PAPER.get(m, (np.nan, np.nan))[0] for m in methods],
        "paper_fp": [PAPER.get(m, (np.nan, np.nan))[1] for m in methods]})


def _capture(monkeypatch, module) -> list:
    """Keep every figure ``module`` encodes (the figure functions return only bytes)."""
    figures = []
    real = reports.figures._png

    def keep(fig, **kw):
        figures.append(fig)
        return real(fig, **kw)

    monkeypatch.setattr(module, "_png", keep)
    return figures


def _key_clear_of_axes(fig) -> None:
    """The figure's keys (axes or figure legends) share no pixel with any data axes."""
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    legends = [*fig.legends, *(a.get_legend() for a in fig.axes if a.get_legend())]
    assert legends, "the figure has no key"
    for legend, ax in itertools.product(legends, fig.axes):
        if not ax.axison and not ax.images:
            continue
        assert not legend.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))


# ---- no global state -----------------------------------------------------------------

def test_importing_and_drawing_leaves_pyplot_and_the_backend_alone():
    """With the backend set to svg by the environment, importing every report module and
    drawing a figure neither imports pyplot nor switches the backend to Agg."""
    code = (
        "import sys, matplotlib\n"
        "before = matplotlib.get_backend(auto_select=False)\n"
        "import reports.figures, reports.edges, reports.holes, reports.recognition, "
        "reports.salience\n"
        "import pandas as pd\n"
        "png = reports.figures.fn_fp_bars(pd.DataFrame({'method': ['a', 'b'], "
        "'false_negatives': [1, 2], 'false_positives': [0, 3]}))\n"
        "assert png[:4] == b'\\x89PNG'\n"
        "print(before, matplotlib.get_backend(auto_select=False), "
        "'matplotlib.pyplot' in sys.modules)\n")
    env = {**os.environ, "MPLBACKEND": "svg", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True, timeout=SHORT_S).stdout.split()
    assert out == ["svg", "svg", "False"], out


# ---- fn_fp_bars ----------------------------------------------------------------------

def test_fn_fp_png_size(rng):
    img = _decode(fn_fp_bars(_table(METHODS, rng)))
    h, w = img.shape[:2]
    # 0.75 in per method + 1.4 in, at DPI, give or take the tight crop and the key.
    assert _in(w, 0.8 * DPI * (1.4 + 0.75 * 9), 1.15 * DPI * (1.4 + 0.75 * 9)), w
    assert _in(h, 0.8 * DPI * 3.6, 1.25 * DPI * 3.6), h


def test_fn_fp_width_grows_with_the_methods(rng):
    widths = [_decode(fn_fp_bars(_table([f"m{i}" for i in range(n)], rng))).shape[1]
              for n in (3, 9, 20)]
    assert widths[0] < widths[1] < widths[2]


def _tick_boxes(fig):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    return [t.get_window_extent(renderer) for t in ax.get_xticklabels() if t.get_text()]


@pytest.mark.parametrize("methods", [
    METHODS,
    # Long names force the labels to turn.
    [f"lindeberg-{i}-normalised" for i in range(14)],
    ["variable (nearest fill)", "variable (inpaint fill)", "lindeberg", *METHODS],
])
def test_fn_fp_tick_labels_do_not_overlap(methods, rng):
    fig = fn_fp_figure(_table(methods, rng))
    boxes = _tick_boxes(fig)
    assert len(boxes) == len(methods)
    for a, b in itertools.combinations(boxes, 2):
        assert not a.overlaps(b), (a, b)
    # Every label stays inside the saved image.
    canvas = fig.bbox
    assert all(b.x0 >= canvas.x0 - 1 and b.x1 <= canvas.x1 + 1 for b in boxes[:1] + boxes[-1:])


def test_fn_fp_real_names_stay_horizontal(rng):
    """Nine short names have room side by side; turning them would be needless."""
    fig = fn_fp_figure(_table(METHODS, rng))
    assert {t.get_rotation() for t in fig.axes[0].get_xticklabels()} == {0.0}


def test_fn_fp_hollow_bars_only_where_the_paper_has_numbers(rng):
    table = _table(METHODS, rng)
    ax = fn_fp_figure(table).axes[0]
    hollow = [p for p in ax.patches if not p.get_fill()]
    filled = [p for p in ax.patches if p.get_fill()]
    assert len(filled) == 2 * len(METHODS)
    assert len(hollow) == 2 * len(PAPER)
    assert sorted(p.get_height() for p in hollow) == sorted(
        v for pair in PAPER.values() for v in pair)


def test_fn_fp_axes_labelled_and_key_clear(rng):
    fig = fn_fp_figure(_table(METHODS, rng))
    ax = fig.axes[0]
    assert ax.get_xlabel() and "6 frames" in ax.get_ylabel()
    _key_clear_of_axes(fig)


def test_fn_fp_without_paper_columns(rng):
    table = _table(METHODS, rng).drop(columns=["paper_fn", "paper_fp"])
    ax = fn_fp_figure(table).axes[0]
    assert all(p.get_fill() for p in ax.patches)


def test_fn_fp_missing_column_raises(rng):
    with pytest.raises(ValueError, match="false_positives"):
        fn_fp_bars(_table(METHODS, rng).drop(columns=["false_positives"]))


# ---- edges ---------------------------------------------------------------------------

def _band_table(methods, rng):
    return pd.DataFrame({"method": methods,
                         **{b: rng.uniform(0, 1, len(methods)).round(3) for b in BANDS}})


def test_f_versus_range(monkeypatch, rng):
    methods = ["1.0", "2.0", "4.0", "variable", "lindeberg", "sobel", "prewitt", "scharr",
               "roberts", "log", "dog", "canny-opencv", "x1", "x2"]
    figs = _capture(monkeypatch, reports.edges)
    img = _decode(reports.edges.f_versus_range(_band_table(methods, rng)))
    assert _in(img.shape[1], 500, 1200) and _in(img.shape[0], 280, 520), img.shape
    (fig,) = figs
    _key_clear_of_axes(fig)
    lines = fig.axes[0].get_lines()
    # No two methods drawn alike (there are more methods than default colours).
    looks = {(ln.get_color(), ln.get_marker(), ln.get_linestyle()) for ln in lines}
    assert len(looks) == len(methods)
    bold = [ln.get_label() for ln in lines if ln.get_linewidth() > 2]
    assert bold == ["variable"]


def _corner_results(density: dict[str, list[float]]) -> pd.DataFrame:
    return pd.DataFrame([{"method": m, "density": json.dumps(d)}
                         for m, d in density.items() for _ in range(2)])


def test_density_versus_range_marks_empty_bands(monkeypatch):
    bands = [3, 5, 8, 12, 18, 27, 40]
    density = {"2.0": [37, 0.5, 0.14, 0.16, 0.025, 0.0],
               "variable": [8, 0.17, 0.08, 0.15, 0.025, 0.002],
               "4.0": [8, 0.17, 0.08, 0.03, 0.0, 0.0]}
    figs = _capture(monkeypatch, reports.edges)
    table, png = reports.edges.density_versus_range(_corner_results(density), bands)
    img = _decode(png)
    assert _in(img.shape[1], 500, 1200) and _in(img.shape[0], 280, 520), img.shape
    np.testing.assert_allclose(table.loc[table["method"] == "4.0", "18-27 m"], 0.0)
    (fig,) = figs
    ax = fig.axes[0]
    _key_clear_of_axes(fig)
    by_label = {ln.get_label(): ln for ln in ax.get_lines()}
    y = np.asarray(by_label["4.0"].get_ydata(), float)
    # Zero on a log axis: a gap in the line, not a point at -infinity.
    assert np.isnan(y[4:]).all() and np.isfinite(y[:4]).all()
    markers = [ln for ln in ax.get_lines() if ln.get_marker() == "v" and len(ln.get_xdata())]
    assert sum(len(ln.get_xdata()) for ln in markers) == 3
    assert "no corners" in by_label
    low, high = ax.get_ylim()
    assert 1e-4 < low < 0.002 and high > 37


# ---- holes ---------------------------------------------------------------------------

def _hole_results(rng) -> pd.DataFrame:
    rows = []
    for model, fill, fraction, _frame in itertools.product(
            ["dropout", "blobs", "texture", "occlusion", "margin", "matcher"],
            ["nearest", "inpaint", "diffusion", "none"], [0.0, 0.1, 0.3], range(2)):
        if model == "matcher":
            # Measured, not designed, fractions: they must not reach the x axis.
            fraction = round(0.2765 + 0.1 * fraction, 4)
        rows.append({"model": model, "fill": fill, "fraction": fraction,
                     "edge_f": 0.6 + 0.1 * rng.random(),
                     "false_negatives": float(rng.integers(0, 2)) if fill != "none" else np.nan})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("metric", ["edge_f", "false_negatives"])
def test_hole_curves(monkeypatch, rng, metric):
    figs = _capture(monkeypatch, reports.holes)
    img = _decode(reports.holes.curves(_hole_results(rng), metric))
    # Five panels of 2.6 in plus the key.
    assert _in(img.shape[1], 0.8 * DPI * 14.3, 1.2 * DPI * 14.3), img.shape
    assert _in(img.shape[0], 250, 420), img.shape
    (fig,) = figs
    _key_clear_of_axes(fig)
    assert [a.get_title() for a in fig.axes] == ["dropout", "blobs", "texture", "occlusion",
                                                 "margin"]
    for ax in fig.axes:
        np.testing.assert_allclose(ax.get_xticks(), [0.0, 0.1, 0.3])
    fills = [t.get_text() for t in fig.legends[0].get_texts()]
    assert fills == (["nearest", "inpaint", "diffusion", "none"] if metric == "edge_f"
                     else ["nearest", "inpaint", "diffusion"])
    if metric == "false_negatives":
        ticks = fig.axes[0].get_yticks()
        assert np.allclose(ticks, np.round(ticks)) and fig.axes[0].get_ylim()[0] == 0


def test_hole_curves_unknown_metric(rng):
    with pytest.raises(ValueError, match="metric"):
        reports.holes.curves(_hole_results(rng), "f1")


# ---- detection panels and image grids ------------------------------------------------

def _panel(rng, ends, *, correct=True):
    return {"image": rng.uniform(0, 1, (500, 750)), "title": "variable: 8.2 m",
            "candidates": [{"ends": ends, "correct": correct}], "truth": [ends]}


def test_detection_panels(monkeypatch, rng):
    figs = _capture(monkeypatch, reports.figures)
    small = [[600, 120], [640, 135]]
    large = [[100, 100], [600, 400]]
    img = _decode(detection_panels([_panel(rng, small), _panel(rng, large, correct=False)]))
    # Two panels 4.6 in wide, as tall as a 3:2 frame, plus the key.
    assert _in(img.shape[1], 0.85 * IMAGE_DPI * 9.2, 1.1 * IMAGE_DPI * 9.2), img.shape
    assert _in(img.shape[0], 0.8 * IMAGE_DPI * 3.57, 1.25 * IMAGE_DPI * 3.57), img.shape
    (fig,) = figs
    main = [a for a in fig.axes if a.get_title()]
    # Small detections get a magnified inset that shows them; a large one does not.
    assert [len(a.child_axes) for a in main] == [1, 0]
    inset = main[0].child_axes[0]
    x0, x1 = inset.get_xlim()
    assert x0 < 600 and x1 > 640 and x1 - x0 < 750 / 3


def test_detection_panels_honour_crop(rng):
    p = _panel(rng, [[600, 120], [640, 135]])
    p["crop"] = (550, 80, 700, 180)
    img = _decode(detection_panels([p]))
    # The panel takes the crop's aspect (1.5 : 1 too, here) and one panel's width.
    assert _in(img.shape[1], 0.7 * IMAGE_DPI * 4.6, 1.15 * IMAGE_DPI * 4.6), img.shape


def _runs(row: np.ndarray) -> int:
    dark = row < 200
    return int(np.count_nonzero(dark[1:] & ~dark[:-1]) + dark[0])


def test_image_grid_keeps_one_pixel_edges():
    """A bool map of 37 one-pixel vertical lines, shrunk to about half: every line still
    shows (nearest-neighbour resampling drops about half of them)."""
    edges = np.zeros((500, 750), bool)
    edges[:, 10:740:20] = True
    img = _decode(image_grid([[edges]], [""], [""]))
    grey = img if img.ndim == 2 else cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2GRAY)
    assert _in(grey.shape[1], 0.9 * IMAGE_DPI * 3.0, 1.1 * IMAGE_DPI * 3.3), grey.shape
    # The middle row crosses every line and both side spines.
    assert _in(_runs(grey[grey.shape[0] // 2]), 37, 37 + 2)


def test_image_grid_shape_titles_and_blank_cells(monkeypatch, rng):
    square = rng.uniform(0, 1, (400, 400))
    wide = rng.uniform(0, 1, (300, 600))
    figs = _capture(monkeypatch, reports.figures)
    img = _decode(image_grid([[square, square > 0.5, None], [wide, wide > 0.5, None]],
                             ["left image / 1.0 / 2.0", "variable / ground truth"],
                             ["", "", ""], titles=[["a", "b", ""], ["c", "d", ""]]))
    # Rows as tall as their images: 3 in and 1.5 in, plus titles.
    assert _in(img.shape[1], 0.85 * IMAGE_DPI * 9, 1.1 * IMAGE_DPI * 9), img.shape
    assert _in(img.shape[0], 0.9 * IMAGE_DPI * 4.5, 1.15 * IMAGE_DPI * 5.7), img.shape
    (fig,) = figs
    drawn = [a for a in fig.axes if a.images]
    assert [a.get_title() for a in drawn] == ["a", "b", "c", "d"]
    # Long row titles are written across the row, not squeezed up its side.
    assert [s._suptitle.get_text() for s in fig.subfigs] == ["left image / 1.0 / 2.0",
                                                             "variable / ground truth"]
    assert all(not a.get_ylabel() for a in fig.axes)


def test_image_grid_short_row_titles_label_the_side(monkeypatch, rng):
    figs = _capture(monkeypatch, reports.figures)
    im = rng.uniform(0, 1, (100, 150))
    image_grid([[im, im], [im, im]], ["astronaut", "camera"], ["photograph", "sigma 1.0"])
    (fig,) = figs
    assert [a.get_ylabel() for a in fig.axes if a.get_ylabel()] == ["astronaut", "camera"]
    assert [a.get_title() for a in fig.axes if a.get_title()] == ["photograph", "sigma 1.0"]


def test_image_grid_bad_titles(rng):
    im = rng.uniform(0, 1, (10, 10))
    with pytest.raises(ValueError, match="col_titles"):
        image_grid([[im, im]], ["r"], ["only one"])
    with pytest.raises(ValueError, match="images"):
        image_grid([], [], [])
