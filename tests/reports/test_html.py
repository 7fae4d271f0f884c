"""reports.html: self-contained pages of a run and of a comparison, checked by parsing them
(and, where Chromium is installed, by rendering them)."""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from reports.html import PNG_SIGNATURE, comparison_html, run_crops, run_html, write_run_html
from tests.limits import SHORT_S

VOID = {"img", "meta", "br", "hr", "link", "input", "source", "wbr"}
DATA_PNG = "data:image/png;base64,"


class Page(HTMLParser):
    """The parts of a page the tests look at: title, tables, images (with the card and
    the ``<details>`` they sit in), every attribute, and whether every tag was closed."""

    def __init__(self, text: str):
        super().__init__(convert_charrefs=True)
        self.title = ""
        self.tables: list[list[list[str]]] = []
        self.images: list[dict] = []
        self.attrs: list[tuple[str, str, str]] = []
        self.tags: list[str] = []
        self.details: list[dict] = []
        self.texts: list[str] = []
        self.unbalanced: list[str] = []
        self._stack: list[tuple[str, dict]] = []
        self._cell: list[str] | None = None
        self.feed(text)
        self.close()

    def _inside(self, tag: str, cls: str | None = None) -> dict | None:
        for t, a in reversed(self._stack):
            if t == tag and (cls is None or cls in (a.get("class") or "").split()):
                return a
        return None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        self.attrs += [(tag, k, v or "") for k, v in attrs]
        if tag == "table":
            self.tables.append([])
        elif tag == "tr" and self.tables:
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell = []
        elif tag == "details":
            self.details.append({"id": a.get("id"), "open": "open" in a, "summary": ""})
        elif tag == "img":
            card, det = self._inside("div", "card"), self._inside("details")
            self.images.append({**a, "card": None if card is None else card.get("id"),
                                "details": None if det is None else det.get("id")})
        if tag not in VOID:
            self._stack.append((tag, a))

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self._stack or self._stack[-1][0] != tag:
            self.unbalanced.append(tag)
            return
        self._stack.pop()
        if tag in ("td", "th") and self._cell is not None and self.tables:
            self.tables[-1][-1].append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data):
        self.texts.append(data)
        if self._inside("title") is not None:
            self.title += data
        if self._cell is not None:
            self._cell.append(data)
        if self._inside("summary") is not None and self.details:
            self.details[-1]["summary"] += data

    @property
    def text(self) -> str:
        return "".join(self.texts)

    def cards(self) -> dict[str, list[dict]]:
        out: dict[str, list[dict]] = {}
        for img in self.images:
            if img["card"]:
                out.setdefault(img["card"], []).append(img)
        return out


def decode(src: str) -> tuple[bytes, np.ndarray]:
    assert src.startswith(DATA_PNG), src[:40]
    data = base64.b64decode(src[len(DATA_PNG):], validate=True)
    assert data[:8] == PNG_SIGNATURE
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert image is not None and image.size > 0
    return data, image


def png(image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", image)
    assert ok
    return buf.tobytes()


# --- a synthetic recognition run -------------------------------------------------------

SCENE_A, HASH_A = "table<1>/00", "a1a1a1a1a1a1a1a1"
SCENE_B, HASH_B = "plain/01", "b2b2b2b2b2b2b2b2"
METHODS = ["1.0", "b&c"]
#: Objects: (scene, hash, id, axis [[u0, v0], [u1, v1]], range m); A's crop is scaled down.
OBJECTS = [(SCENE_A, HASH_A, 2, [[40.0, 100.0], [230.0, 150.0]], 9.5),
           (SCENE_B, HASH_B, 2, [[50.0, 50.0], [90.0, 60.0]], 14.0),
           (SCENE_B, HASH_B, 3, [[200.0, 180.0], [260.0, 170.0]], 21.0)]
#: (hash, object id) -> the methods that missed it.
MISSED = {(HASH_A, 2): {"1.0", "b&c"}, (HASH_B, 3): {"b&c"}}


def _frame(axes: list, rng: np.random.Generator) -> np.ndarray:
    """A linear grey frame: noise around 0.35 with a bright bar along each axis."""
    img = np.clip(0.35 + 0.03 * rng.standard_normal((240, 320)), 0, 1).astype(np.float32)
    for (u0, v0), (u1, v1) in axes:
        cv2.line(img, (round(u0), round(v0)), (round(u1), round(v1)), 0.95, 5)
    return img


def _crop(frame: np.ndarray, axis: list) -> tuple[list[int], bytes]:
    """As the harness crops an object: a padded box, gamma-encoded, at most 128 px."""
    h, w = frame.shape
    (u0, v0), (u1, v1) = axis
    pad = 16.0
    x0, x1 = int(max(0, min(u0, u1) - pad)), int(min(w, max(u0, u1) + pad + 1))
    y0, y1 = int(max(0, min(v0, v1) - pad)), int(min(h, max(v0, v1) + pad + 1))
    crop = (np.clip(frame[y0:y1, x0:x1], 0, 1) ** (1 / 2.2) * 255).astype(np.uint8)
    scale = 128 / max(crop.shape)
    if scale < 1:
        crop = cv2.resize(crop, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return [x0, y0, x1, y1], png(crop)


def make_run(root: Path, *, report: bool = True, all_found: bool = False) -> Path:
    rng = np.random.default_rng(7)
    run = root / "run"
    (run / "tasks").mkdir(parents=True)
    (run / "figures" / "crops").mkdir(parents=True)
    scenes = {HASH_A: SCENE_A, HASH_B: SCENE_B}
    frames = {h: _frame([o[3] for o in OBJECTS if o[1] == h], rng) for h in scenes}
    outcomes, boxes = [], {}
    for scene, h, oid, axis, rng_m in OBJECTS:
        box, crop = _crop(frames[h], axis)
        boxes[(h, oid)] = box
        (run / "figures" / "crops" / f"{h}-0-{oid}.png").write_bytes(crop)
        for m in METHODS:
            hit = all_found or m not in MISSED.get((h, oid), set())
            outcomes.append({"seed": 0, "experiment": "synth", "scene": scene, "scene_hash": h,
                             "frame_seed": 11, "method": m, "object_id": oid,
                             "range_m": rng_m, "yaw_deg": 120.0, "los_angle_deg": 60.0,
                             "object_pixels": 300, "hit": hit, "candidate": 0 if hit else -1,
                             "crop_box": json.dumps(box)})
    pd.DataFrame(outcomes).to_csv(run / "outcomes.csv", index=False)
    # candidates: in A, 1.0 has a false one along the object, b&c a false one far away
    far = {"ends": [[290.0, 10.0], [310.0, 15.0]], "centre": [300.0, 12.5]}
    along = {"ends": OBJECTS[0][3], "centre": [135.0, 125.0]}
    near_b2 = {"ends": OBJECTS[1][3], "centre": [70.0, 55.0]}
    near_b3 = {"ends": OBJECTS[2][3], "centre": [230.0, 175.0]}
    tasks = {
        HASH_A: {"candidates": {"1.0": [along], "b&c": [far]},
                 "correct": {"1.0": [False], "b&c": [False]}, "truth": [OBJECTS[0][3]]},
        HASH_B: {"candidates": {"1.0": [near_b2, near_b3], "b&c": [near_b2, far]},
                 "correct": {"1.0": [True, True], "b&c": [True, False]},
                 "truth": [OBJECTS[1][3], OBJECTS[2][3]]},
    }
    for h, t in tasks.items():
        (run / "tasks" / f"{h}.json").write_text(json.dumps(
            {"scene": scenes[h], "scene_hash": h, "seed": 0, "figures": [], **t}))
    fps = [{"seed": 0, "experiment": "synth", "scene": SCENE_A, "scene_hash": HASH_A,
            "frame_seed": 11, "method": m, "candidate": 0, "x": x, "y": y, "range_m": 8.0}
           for m, x, y in (("1.0", 135.0, 125.0), ("b&c", 300.0, 12.5))]
    fps.append({"seed": 0, "experiment": "synth", "scene": SCENE_B, "scene_hash": HASH_B,
                "frame_seed": 12, "method": "b&c", "candidate": 1, "x": 300.0, "y": 12.5,
                "range_m": None})
    pd.DataFrame(fps).to_csv(run / "false_positives.csv", index=False)
    rows = [{"seed": 0, "experiment": "synth", "scene": scenes[h], "scene_hash": h,
             "method": m, "objects": sum(o[1] == h for o in OBJECTS),
             "false_negatives": sum(m in MISSED.get((h, o[2]), ()) for o in OBJECTS
                                    if o[1] == h),
             "false_positives": sum(f["method"] == m and f["scene_hash"] == h for f in fps),
             "range_m": min(o[4] for o in OBJECTS if o[1] == h)}
            for h in scenes for m in METHODS]
    pd.DataFrame(rows).to_csv(run / "results.csv", index=False)
    manifest = {
        "experiment": "synth<run>", "kind": "recognition", "seed": 0, "seeds": [0, 1],
        "methods": METHODS, "config_hash": "c0ffee",
        "config": {"description": "a synthetic run & its <misses>"},
        "tasks": {"expected": [HASH_A, HASH_B], "finished": [HASH_A, HASH_B], "failed": [],
                  "missing": []},
        "failures": [{"scene": "table1/09", "scene_hash": "f" * 16, "seed": 0,
                      "type": "RuntimeError", "message": "render <failed>\nsecond line",
                      "traceback": "Traceback: <frame>"}],
        "code": {"digest": "d1g3st0000000000", "git_revision": "0123456789abcdef" * 2 + "01234567",
                 "uncommitted_changes": True},
        "git_revision": "0123456789abcdef" * 2 + "01234567",
        "packages": {"numpy": "2.4"}, "timings": {"wall_s": 3.25, "tasks_run": 2,
                                                 "tasks_reused": 0},
    }
    (run / "manifest.json").write_text(json.dumps(manifest))
    figure = rng.integers(0, 255, (60, 90, 3), dtype=np.uint8)
    (run / "fn_fp.png").write_bytes(png(figure))
    (run / "extra.png").write_bytes(png(255 - figure))
    if report:
        table = ("| method | false_negatives | false_positives |\n|---|---|---|\n"
                 "| 1.0 | 1 | 1 |\n| b&c | 2 | 2 |\n")
        bands = "| method | 4-10 m | 10-30 m |\n|---|---|---|\n| 1.0 | 1 | 0 |\n| b&c | 1 | 1 |\n"
        (run / "table1.md").write_text(table)
        (run / "bands.md").write_text(bands)
        (run / "report.md").write_text(
            "# synth<run>: ordnance recognition (seed 0)\n\n"
            "Text with `code <x>`, a [local link](table1.md) and an "
            "[outside link](https://example.com/x).\n\n## Table 1 (all methods)\n\n"
            f"{table}\n![bars & counts](fn_fp.png)\n\n- a list item **bold**\n")
    return run


@pytest.fixture
def run(tmp_path) -> Path:
    return make_run(tmp_path)


@pytest.fixture
def page(run) -> tuple[str, Page]:
    text = run_html(run)
    return text, Page(text)


def test_page_is_well_formed_and_titled(page):
    text, p = page
    assert text.startswith("<!DOCTYPE html>")
    assert not p.unbalanced and not p._stack
    assert "synth<run>" in p.title  # the report's heading names the experiment
    assert "script" not in p.tags and "link" not in p.tags and "style" in p.tags


def test_facts(page):
    _, p = page
    text = p.text
    for fact in ("0, 1", "0123456789ab", "d1g3st0000000000", "c0ffee", "3.2 s",
                 "uncommitted changes", "2 of 2"):
        assert fact in text, fact
    # the failure is shown with its first line, its traceback folded
    assert "render <failed>" in text and "second line" not in text
    assert "Traceback: <frame>" in text
    assert any(d["summary"] == "traceback" for d in p.details)


def test_every_table_of_the_run(run, page):
    _, p = page
    html_tables = [t for t in p.tables if t]
    for name in ("table1.md", "bands.md"):
        lines = (run / name).read_text().splitlines()
        expected = [[c.strip() for c in line.strip("|").split("|")]
                    for i, line in enumerate(lines) if i != 1]
        assert expected in html_tables, name


def test_every_figure_inlined_as_png(run, page):
    text, p = page
    srcs = [img["src"] for img in p.images]
    assert srcs and all(s.startswith(DATA_PNG) for s in srcs)
    decoded = {decode(s)[0] for s in srcs}
    for f in run.glob("*.png"):
        assert f.read_bytes() in decoded, f.name
    assert "bars &amp; counts" in text  # the figure's caption, escaped


def test_nothing_external(page):
    text, p = page
    for _tag, name, value in p.attrs:
        if name in ("src", "href"):
            assert not value.lower().startswith(("http:", "https:", "//", "file:")), value
        if name == "href":
            assert value.startswith("#") or "/" not in value, value
    assert "https://example.com/x" in p.text  # shown as text, not linked
    assert "@import" not in text and "url(" not in text


def test_text_is_escaped(page):
    text, p = page
    assert "table<1>/00" in p.text and "table&lt;1&gt;/00" in text
    assert "<1>" not in text and "<run>" not in text and "<misses>" not in text
    assert "b&c" not in text and "b&amp;c" in text
    assert "code <x>" in p.text


def test_one_drill_down_entry_per_miss(run, page):
    _, p = page
    cards = p.cards()
    slug = {"1.0": "1-0", "b&c": "b-c"}
    expected = {f"miss-{slug[m]}-{h}-0-{oid}" for (h, oid), ms in MISSED.items() for m in ms}
    miss_cards = {k for k in cards if k.startswith("miss-")}
    assert miss_cards == expected
    for key, imgs in cards.items():
        _, h, seed, oid = key.rsplit("-", 3)
        crop = (run / "figures" / "crops" / f"{h}-{seed}-{oid}.png").read_bytes()
        by_class = {img.get("class"): decode(img["src"]) for img in imgs}
        assert by_class["crop"][0] == crop  # the saved crop itself ...
        assert by_class["overlay"][1].ndim == 3  # ... and the drawing on it
        # each card sits in its method's folded details
        method = "1-0" if key.startswith("miss-1-0-") else "b-c"
        assert {img["details"] for img in imgs} == {f"method-{method}"}
    summaries = {d["id"]: d["summary"] for d in p.details if d["id"]}
    assert "1 missed of 3" in summaries["method-1-0"]
    assert "2 missed of 3" in summaries["method-b-c"]
    assert not any(d["open"] for d in p.details)
    assert all(d["open"] for d in Page(run_html(run, expand=True)).details if d["id"])


def _colour_masks(image: np.ndarray) -> dict[str, np.ndarray]:
    b, g, r = (image[..., i].astype(int) for i in range(3))
    return {"red": (r > 150) & (g < 110) & (b < 110),
            "green": (g > 140) & (r < 120) & (b < 100),
            "yellow": (r > 180) & (g > 140) & (b < 90)}


def _bright_distance(card: list[dict]) -> tuple[np.ndarray, int]:
    """Distance (display pixels) to the object's bright bar in the enlarged crop."""
    imgs = {img["class"]: decode(img["src"])[1] for img in card}
    crop, over = imgs["crop"], imgs["overlay"]
    k = over.shape[1] // crop.shape[1]
    assert over.shape[:2] == (crop.shape[0] * k, crop.shape[1] * k)
    big = cv2.resize(crop, (over.shape[1], over.shape[0]), interpolation=cv2.INTER_NEAREST)
    bar = big > 215
    assert bar.sum() > 50
    return cv2.distanceTransform((~bar).astype(np.uint8), cv2.DIST_L2, 3), k


def test_overlay_lies_on_the_object(page):
    """The candidate drawn along the object (A, method 1.0: false, so red) and the true
    axis lie on the bright bar in the crop, which the harness scaled down: the mapping from
    image to crop coordinates is right."""
    _, p = page
    cards = p.cards()
    card = cards[f"miss-1-0-{HASH_A}-0-2"]
    dist, k = _bright_distance(card)
    over = next(decode(i["src"])[1] for i in card if i["class"] == "overlay")
    masks = _colour_masks(over)
    red = masks["red"]
    assert red.sum() > 100 and not masks["green"].any()
    assert np.percentile(dist[red], 90) <= 2 * k + 1
    # it spans the bar: from end to end, not a fraction or a multiple of it
    bar_x = np.flatnonzero((dist == 0).any(axis=0))
    red_x = np.flatnonzero(red.any(axis=0))
    assert abs(red_x.min() - bar_x.min()) <= 4 * k and abs(red_x.max() - bar_x.max()) <= 4 * k
    # b&c's only candidate in A lies far away: the crop shows the true axis alone
    card = cards[f"miss-b-c-{HASH_A}-0-2"]
    over = next(decode(i["src"])[1] for i in card if i["class"] == "overlay")
    masks = _colour_masks(over)
    assert not masks["red"].any() and not masks["green"].any() and masks["yellow"].sum() > 20
    dist, k = _bright_distance(card)
    assert np.percentile(dist[masks["yellow"]], 90) <= 2 * k + 1


def test_misses_matrix_and_false_positives(page):
    _, p = page
    tables = [t for t in p.tables if t]
    misses = next(t for t in tables if t[0][:2] == ["scene", "object"])
    assert [r[0] for r in misses[1:]] == [SCENE_A, SCENE_B]  # nearest first
    assert misses[1][4:] == ["✗", "✗", "2 of 2"] and misses[2][4:] == ["·", "✗", "1 of 2"]
    fp = next(t for t in tables if t[0][:2] == ["scene", "seed"] and t[0][-1] == "total")
    assert fp[1:] == [[SCENE_A, "0", "1", "1", "2"], [SCENE_B, "0", "", "1", "1"]]
    per_method = [t for t in tables if t[0][-1] == "where (x, y) px and range"]
    assert [len(t) - 1 for t in per_method] == [1, 2]  # frames with false positives


def test_no_misses(tmp_path):
    p = Page(run_html(make_run(tmp_path, all_found=True)))
    assert "No method missed any of the 3 objects." in p.text
    assert not [k for k in p.cards() if k.startswith("miss-")]


def test_run_without_report_shows_results(tmp_path):
    run = make_run(tmp_path, report=False)
    p = Page(run_html(run))
    results = pd.read_csv(run / "results.csv")
    table = next(t for t in p.tables if t and t[0] == list(results.columns))
    assert len(table) - 1 == len(results)
    decoded = {decode(i["src"])[0] for i in p.images}
    assert (run / "extra.png").read_bytes() in decoded


def test_other_kinds(tmp_path):
    run = tmp_path / "edges"
    run.mkdir()
    (run / "manifest.json").write_text(json.dumps({"experiment": "edges-ci", "kind": "edges",
                                                   "seed": 3}))
    pd.DataFrame({"method": ["a"], "f": [0.5]}).to_csv(run / "results.csv", index=False)
    (run / "edges.md").write_text("| method | f |\n|---|---|\n| a | 0.5 |\n")
    (run / "report.md").write_text("# edges-ci: edges\n\n![F](f_vs_range.png)\n")
    (run / "f_vs_range.png").write_bytes(png(np.full((20, 30), 128, np.uint8)))
    p = Page(run_html(run))
    assert "edges-ci" in p.title and "Misses" not in p.text
    assert [["method", "f"], ["a", "0.5"]] in p.tables
    assert len(p.images) == 1 and decode(p.images[0]["src"])[0] == (
        run / "f_vs_range.png").read_bytes()


def test_write_run_html_is_atomic(run):
    path = write_run_html(run)
    assert path == run / "report.html"
    assert path.read_text() == run_html(run)
    assert not [f for f in run.iterdir() if f.name.startswith(".report.html")]


def test_bad_runs(tmp_path):
    with pytest.raises(FileNotFoundError, match="run_dir"):
        run_html(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match=r"manifest\.json"):
        run_html(tmp_path)
    (tmp_path / "manifest.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="manifest"):
        run_html(tmp_path)


# --- comparisons --------------------------------------------------------------------

def _interval(est, low, high):
    return {"estimate": est, "low": low, "high": high, "confidence": 0.95,
            "resamples": 1000, "seed": 0}


def make_comparison() -> dict:
    rate = {"misses": 1, "objects": 6, "rate": 1 / 6, "low": 0.03, "high": 0.56}
    newly = [{"scene": "s<1>", "scene_hash": "h1", "seed": 0, "frame_seed": 5, "object_id": 2,
              "range_m": 12.25, "yaw_deg": 30.0, "los_angle_deg": 30.0},
             {"scene": "s2", "scene_hash": "h2", "seed": 0, "frame_seed": 6, "object_id": 4,
              "range_m": 25.0, "yaw_deg": None, "los_angle_deg": None}]
    base = {"frames": 6, "objects": 6, "misses_a": 1, "false_positives_a": 2,
            "miss_rate_a": rate, "alpha": 0.05,
            "misses_per_frame": _interval(0.25, 0.0, 0.5),
            "false_positives_per_frame": _interval(0.0, -0.5, 0.5),
            "false_positives_per_frame_a": _interval(0.33, 0.0, 0.67),
            "false_positives_per_frame_b": _interval(None, None, None)}
    return {"a": "runs/x:2.0", "b": "runs/y:2.0&more", "alpha": 0.05, "resamples": 1000,
            "seed": 0, "exit_code": 1, "pairs": [
                {**base, "a": "runs/x:2.0", "b": "runs/y:2.0&more", "misses_b": 3,
                 "false_positives_b": 2, "miss_rate_b": {**rate, "misses": 3, "rate": 0.5},
                 "verdict": "regressed", "change_misses": 2, "change_false_positives": 0,
                 "mcnemar": {"newly_missed": 2, "newly_found": 0, "pvalue": 0.0312},
                 "newly_missed": newly},
                {**base, "a": "runs/x:4.0", "b": "runs/y:4.0", "misses_b": 1,
                 "false_positives_b": 2, "miss_rate_b": rate, "verdict": "no significant change",
                 "change_misses": 0, "change_false_positives": 0,
                 "mcnemar": {"newly_missed": 0, "newly_found": 0, "pvalue": 1.0},
                 "newly_missed": []}]}


def test_comparison_page():
    crop = png(np.arange(40 * 50, dtype=np.uint8).reshape(40, 50) % 251)
    text = comparison_html(make_comparison(), crops={"h1-0-2": crop})
    p = Page(text)
    assert not p.unbalanced and not p._stack and "script" not in p.tags
    assert "runs/y:2.0&more against runs/x:2.0" in p.title
    assert "2.0&more" not in text and "s<1>" not in text and "s&lt;1&gt;" in text
    assert "1 of 2 regressed" in p.text
    summary = next(t for t in p.tables if t and t[0][0] == "verdict")
    assert [r[0] for r in summary[1:]] == ["regressed", "no significant change"]
    assert summary[1][1:6] == ["runs/x:2.0", "runs/y:2.0&more", "1 → 3", "2 / 0", "0.0312"]
    assert summary[2][5] == "1"
    assert "+0.250 [+0.000, +0.500]" in p.text  # the change in misses per frame
    assert "0.167 [0.030, 0.560]" in p.text  # a Wilson interval
    assert "- [-, -]" in p.text  # NaN (None) values shown as "-"
    cards = {img["card"]: img for img in p.images}
    assert set(cards) == {"new-h1-0-2"} and decode(cards["new-h1-0-2"]["src"])[0] == crop
    assert "no crop" in p.text and "B misses no object that A finds." in p.text
    assert "25.0 m" in p.text and "-°" not in p.text  # absent angles are left out
    for _, name, value in p.attrs:
        if name in ("src", "href"):
            assert value.startswith(("#", DATA_PNG)), value


def test_comparison_improved_and_crops_from_a_run(run):
    comp = make_comparison()
    comp["pairs"] = comp["pairs"][1:]
    comp["pairs"][0]["verdict"] = "improved"
    crops = run_crops(run)
    assert set(crops) == {f"{h}-0-{oid}" for _, h, oid, _, _ in OBJECTS}
    p = Page(comparison_html(comp, crops=crops))
    assert "Improved" in p.text and not p.images


def test_comparison_bad_input():
    with pytest.raises(TypeError, match="comparison"):
        comparison_html([1, 2])
    with pytest.raises(ValueError, match="pairs"):
        comparison_html({"a": "x"})
    with pytest.raises(TypeError, match="crops"):
        comparison_html(make_comparison(), crops={"h1-0-2": "not bytes"})
    with pytest.raises(ValueError, match="crops"):
        comparison_html(make_comparison(), crops={"h1-0-2": b"GIF89a......"})


# --- in a browser -------------------------------------------------------------------

CHROMIUM = shutil.which("chromium")


def _screenshot(page: Path, tmp_path: Path) -> np.ndarray:
    shot = tmp_path / "shot.png"
    profile = tmp_path / "profile"
    profile.mkdir()
    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                    "--no-first-run", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync",
                    f"--user-data-dir={profile}", f"--screenshot={shot}",
                    "--window-size=1280,2000", page.resolve().as_uri()],
                   check=True, capture_output=True, timeout=SHORT_S)
    image = cv2.imread(str(shot), cv2.IMREAD_COLOR)
    assert image is not None, "no screenshot"
    return image


@pytest.mark.browser
@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_run_page_renders_in_chromium(run, tmp_path):
    image = _screenshot(write_run_html(run), tmp_path)
    assert image.shape[:2] == (2000, 1280)
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50  # not blank: text, figures
    # the failure box (light red) and the complete badge are painted
    b, g, r = (image[..., i].astype(int) for i in range(3))
    assert ((r > 240) & (g < 240) & (b < 240) & (r - g > 10)).sum() > 500


@pytest.mark.browser
@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_comparison_page_renders_in_chromium(tmp_path):
    page = tmp_path / "compare.html"
    page.write_text(comparison_html(make_comparison()))
    image = _screenshot(page, tmp_path)
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20
    assert image.std() > 5
