"""Self-contained HTML pages: a run's report and a comparison of two methods or runs.

One file per page: every figure is inlined as a ``data:image/png;base64,...`` URI and the
style sheet is inline, so a page can be mailed, archived or opened offline. No
JavaScript: the drill-downs are ``<details>`` elements.

The run page reads the run folder only (``manifest.json``, the CSV tables, the Markdown
tables and PNG figures the report wrote, ``tasks/*.json`` and ``figures/crops/``);
nothing is detected or matched again. Every text taken from a file is escaped.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from reports._io import encode_png, partial_note, read_manifest, write_atomic

#: The eight bytes every PNG file starts with.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

#: Overlay colours (BGR): the true axis, a correct and a false candidate.
TRUTH_BGR = (0, 215, 255)
CORRECT_BGR = (60, 200, 40)
FALSE_BGR = (40, 40, 230)

#: Drill-down crops are enlarged (by a whole factor) to about this many pixels.
CROP_DISPLAY_PX = 200

_CSS = """
:root{--fg:#1f2328;--muted:#656d76;--line:#d0d7de;--zebra:#f6f8fa;--accent:#0969da;
--bad:#cf222e;--bad-bg:#ffebe9;--good:#1a7f37;--good-bg:#dafbe1;--warn:#9a6700;
--warn-bg:#fff8c5;--plain-bg:#eaeef2}
*{box-sizing:border-box}
body{margin:0;font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,"Helvetica Neue",
Arial,sans-serif;color:var(--fg);background:#fff}
main{max-width:1180px;margin:0 auto;padding:20px 28px 60px}
h1{font-size:24px;margin:4px 0 6px}
h2{font-size:18px;margin:30px 0 8px;padding-bottom:4px;border-bottom:1px solid var(--line)}
h3{font-size:15px;margin:18px 0 6px}
p{margin:6px 0 10px}
a{color:var(--accent);text-decoration:none}
a:hover{text-decoration:underline}
code{font:12px ui-monospace,SFMono-Regular,Menlo,Consolas,monospace;background:var(--zebra);
padding:1px 4px;border-radius:4px}
pre{font:12px ui-monospace,SFMono-Regular,Menlo,Consolas,monospace;background:var(--zebra);
padding:8px 10px;border-radius:6px;overflow-x:auto;white-space:pre-wrap}
nav{font-size:13px;margin:8px 0 4px;color:var(--muted)}
nav a{margin-right:14px}
.sub{color:var(--muted);margin:0 0 10px}
.badge{display:inline-block;font-size:12px;font-weight:600;padding:2px 9px;border-radius:12px;
margin:0 6px 4px 0;background:var(--plain-bg);color:var(--fg);white-space:nowrap}
.badge.good{background:var(--good-bg);color:var(--good)}
.badge.bad{background:var(--bad-bg);color:var(--bad)}
.badge.warn{background:var(--warn-bg);color:var(--warn)}
.facts{display:grid;grid-template-columns:repeat(auto-fill,minmax(170px,1fr));gap:6px 14px;
margin:10px 0 4px;padding:10px 12px;border:1px solid var(--line);border-radius:8px}
.facts div{min-width:0}
.facts dt{font-size:11px;text-transform:uppercase;letter-spacing:.04em;color:var(--muted)}
.facts dd{margin:0;font-weight:600;overflow-wrap:anywhere}
.alert{border-radius:8px;padding:10px 14px;margin:12px 0}
.alert.bad{background:var(--bad-bg);border:1px solid #ffcecb}
.alert.good{background:var(--good-bg);border:1px solid #aceebb}
.alert.plain{background:var(--zebra);border:1px solid var(--line)}
.verdict{font-size:17px;font-weight:700}
.alert.bad .verdict{color:var(--bad)}
.alert.good .verdict{color:var(--good)}
table{border-collapse:collapse;margin:8px 0 14px;font-size:13px}
caption{caption-side:top;text-align:left;font-size:12px;color:var(--muted);padding:0 0 3px}
th,td{padding:4px 10px;border-bottom:1px solid var(--line);text-align:left;vertical-align:top}
th{background:var(--zebra);font-weight:600;border-bottom:2px solid var(--line);
white-space:nowrap}
table.wrap th{white-space:normal;vertical-align:bottom}
table.wrap td.num{white-space:nowrap}
tbody tr:nth-child(even){background:var(--zebra)}
tbody tr:hover{background:#eef4fd}
td.num,th.num{text-align:right;font-variant-numeric:tabular-nums}
td.miss{text-align:center;font-weight:700}
td.miss a{color:var(--bad)}
td.hit{color:#8c959f;text-align:center}
.scroll{overflow-x:auto}
figure{margin:10px 0 18px}
figure img{max-width:100%;height:auto;border:1px solid var(--line);border-radius:4px}
figure.wide img{width:auto;max-width:min(100%,860px)}
figcaption{font-size:12px;color:var(--muted);margin-top:2px}
details{border:1px solid var(--line);border-radius:8px;margin:8px 0;background:#fff}
details>summary{cursor:pointer;padding:8px 12px;font-weight:600;list-style-position:inside}
details[open]>summary{border-bottom:1px solid var(--line);background:var(--zebra);
border-radius:8px 8px 0 0}
details>.body{padding:8px 14px 12px}
summary .count{font-weight:400;color:var(--muted);margin-left:8px}
summary .count b{color:var(--bad)}
.cards{display:grid;grid-template-columns:repeat(auto-fill,minmax(270px,1fr));gap:12px;
margin:8px 0}
.card{border:1px solid var(--line);border-radius:8px;padding:8px;background:#fff}
.card .pics{display:flex;gap:6px;align-items:flex-start}
.card .pics img{min-width:0;flex:0 1 auto;max-width:calc(50% - 3px)}
.card img{display:block;max-width:100%;height:auto;image-rendering:pixelated;
border-radius:3px;background:#000}
.card .title{font-weight:600;margin:6px 0 2px;overflow-wrap:anywhere}
.card .meta{font-size:12px;color:var(--muted)}
.none{color:var(--muted);font-style:italic}
.legend span{display:inline-block;margin-right:14px;font-size:12px}
.legend i{display:inline-block;width:18px;height:3px;vertical-align:middle;margin-right:5px}
footer{margin-top:40px;font-size:12px;color:var(--muted)}
"""


# --- small helpers ----------------------------------------------------------------------

def _e(value) -> str:
    """Text for HTML: escaped, quotes included (safe in attributes too)."""
    return html.escape(str(value), quote=True)


def _num(value, fmt: str = ".3g", *, missing: str = "-") -> str:
    """A number as text; None, NaN and non-numbers as ``missing``."""
    if value is None or isinstance(value, bool):
        return missing if value is None else str(value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not math.isfinite(v):
        return missing
    return f"{v:{fmt}}"


def _is_png(data: bytes) -> bool:
    return isinstance(data, bytes | bytearray) and bytes(data[:8]) == PNG_SIGNATURE


def data_uri(png: bytes) -> str:
    """``data:image/png;base64,...`` for PNG bytes.

    Raises
    ------
    ValueError
        When ``png`` does not start with the PNG signature.
    """
    if not _is_png(png):
        raise ValueError(f"`png` must be PNG bytes, got {bytes(png[:8])!r}...")
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _img(png: bytes, alt: str, *, cls: str = "", width: int | None = None) -> str:
    attrs = f' class="{_e(cls)}"' if cls else ""
    attrs += f' width="{int(width)}"' if width else ""
    return f'<img src="{data_uri(png)}" alt="{_e(alt)}"{attrs}>'


def _slug(text: str) -> str:
    s = re.sub(r"[^a-z0-9]+", "-", str(text).lower()).strip("-")
    return s or "section"


def _page(title: str, body: str) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{_e(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n<main>\n"
            f"{body}\n</main>\n</body>\n</html>\n")


def _cell_class(text: str) -> str:
    t = text.strip().replace(",", "")
    if t in ("-", ""):
        return ' class="num"'
    try:
        float(t.removesuffix(" %"))
    except ValueError:
        return ""
    return ' class="num"'


def _table(header: list[str], rows: Iterable[list[str]], *, caption: str = "",
           raw: bool = False, cls: str = "") -> str:
    """An HTML table; cells are escaped unless ``raw`` (then they are HTML already)."""
    cells = [[str(c) for c in r] for r in rows]
    # a column whose every body cell is numeric is right-aligned, header included
    numeric = [bool(cells) and all(_cell_class(r[i]) for r in cells if i < len(r))
               for i in range(len(header))] if not raw else [False] * len(header)
    table_attr = f' class="{_e(cls)}"' if cls else ""
    out = [f'<div class="scroll"><table{table_attr}>']
    if caption:
        out.append(f"<caption>{caption}</caption>")
    num = ' class="num"'
    out.append("<thead><tr>" + "".join(
        f"<th{num if numeric[i] else ''}>{h if raw else _e(h)}</th>"
        for i, h in enumerate(header)) + "</tr></thead><tbody>")
    for r in cells:
        tds = []
        for i, c in enumerate(r):
            if raw:
                tds.append(c if c.startswith("<td") else f"<td>{c}</td>")
            else:
                cls = ' class="num"' if i < len(numeric) and numeric[i] else ""
                tds.append(f"<td{cls}>{_e(c)}</td>")
        out.append("<tr>" + "".join(tds) + "</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def _frame_table(df: pd.DataFrame, *, caption: str = "") -> str:
    """A pandas table (any dtypes) as an HTML table, numbers formatted compactly."""
    rows = [[_num(v, ".4g") if isinstance(v, float | np.floating) else str(v) for v in row]
            for row in df.itertuples(index=False, name=None)]
    return _table([str(c) for c in df.columns], rows, caption=caption)


# --- a small Markdown subset (what reports/*.py write) ----------------------------------

_INLINE = re.compile(r"`([^`]+)`|!\[([^\]]*)\]\(([^)\s]+)\)|\[([^\]]+)\]\(([^)\s]+)\)"
                     r"|\*\*(.+?)\*\*")


def _parse_md_table(lines: list[str]) -> tuple[list[str], list[list[str]]]:
    def split(line: str) -> list[str]:
        s = line.strip()
        s = s[1:] if s.startswith("|") else s
        s = s[:-1] if s.endswith("|") and not s.endswith("\\|") else s
        # Cells as reports.tables.to_markdown escaped them: `\|` and entities undone
        # here, so that the page escapes each character once.
        return [html.unescape(c.strip().replace("\\|", "|"))
                for c in re.split(r"(?<!\\)\|", s)]

    header = split(lines[0])
    body = [split(x) for x in lines[2:]]
    return header, body


def _is_table_start(lines: list[str], i: int) -> bool:
    return (lines[i].lstrip().startswith("|") and i + 1 < len(lines)
            and re.fullmatch(r"\s*\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*", lines[i + 1])
            is not None)


def md_tables(text: str) -> list[tuple[list[str], list[list[str]]]]:
    """The pipe tables of a Markdown text, as ``(header, rows)`` of strings."""
    lines = text.splitlines()
    out, i = [], 0
    while i < len(lines):
        if _is_table_start(lines, i):
            j = i + 2
            while j < len(lines) and lines[j].lstrip().startswith("|"):
                j += 1
            out.append(_parse_md_table(lines[i:j]))
            i = j
        else:
            i += 1
    return out


class _Markdown:
    """Markdown of the run's reports to HTML: headings, paragraphs, lists, pipe tables,
    inline code, bold, links and images (figures of the run folder, inlined)."""

    def __init__(self, run: Path, table_names: dict[tuple, str]):
        self.run = run.resolve()
        self.table_names = table_names  # (header, rows) key -> the .md file holding it
        self.figures: list[str] = []  # figure files inlined, in order
        self.headings: list[tuple[str, str]] = []  # (id, text) of h2 headings

    def figure_bytes(self, name: str) -> bytes | None:
        if "://" in name or name.startswith(("/", "data:")):
            return None
        path = (self.run / name).resolve()
        if path.parent != self.run or path.suffix.lower() != ".png" or not path.is_file():
            return None
        data = path.read_bytes()
        return data if _is_png(data) else None

    def inline(self, text: str) -> str:
        out, pos = [], 0
        for m in _INLINE.finditer(text):
            out.append(_e(text[pos:m.start()]))
            code, alt, src, label, href, bold = m.groups()
            if code is not None:
                out.append(f"<code>{_e(code)}</code>")
            elif src is not None:
                data = self.figure_bytes(src)
                if data is None:
                    out.append(f'<span class="none">[figure {_e(src)} missing]</span>')
                else:
                    self.figures.append(src)
                    out.append(_img(data, alt or src))
            elif href is not None:
                if re.match(r"[a-z][a-z0-9+.-]*:", href, re.I):  # no links off the page
                    out.append(f"{self.inline(label)} ({_e(href)})")
                else:
                    out.append(f'<a href="{_e(href)}">{self.inline(label)}</a>')
            else:
                out.append(f"<strong>{self.inline(bold)}</strong>")
            pos = m.end()
        out.append(_e(text[pos:]))
        return "".join(out)

    def convert(self, text: str, *, skip_title: bool = True) -> tuple[str, str | None]:
        """HTML of ``text`` and its first level-1 heading (dropped from the HTML when
        ``skip_title``)."""
        lines = text.splitlines()
        out: list[str] = []
        para: list[str] = []
        items: list[str] = []
        title = None

        def flush():
            if para:
                out.append("<p>" + self.inline(" ".join(para)) + "</p>")
                para.clear()
            if items:
                out.append("<ul>" + "".join(f"<li>{self.inline(x)}</li>" for x in items)
                           + "</ul>")
                items.clear()

        i = 0
        while i < len(lines):
            line = lines[i]
            s = line.strip()
            heading = re.match(r"(#{1,6})\s+(.*)", s)
            if not s:
                flush()
            elif heading:
                flush()
                level, content = len(heading.group(1)), heading.group(2).strip()
                if level == 1 and title is None:
                    title = content
                    if skip_title:
                        i += 1
                        continue
                level = max(level, 2)
                anchor = _slug(content)
                if level == 2:  # the nav names a section without its parenthesis
                    self.headings.append((anchor, re.sub(r"\s*\(.*\)\s*$", "", content)
                                          or content))
                out.append(f'<h{level} id="{_e(anchor)}">{self.inline(content)}</h{level}>')
            elif _is_table_start(lines, i):
                flush()
                j = i + 2
                while j < len(lines) and lines[j].lstrip().startswith("|"):
                    j += 1
                header, rows = _parse_md_table(lines[i:j])
                name = self.table_names.get(_table_key(header, rows), "")
                cap = f'<a href="{_e(name)}">{_e(name)}</a>' if name else ""
                out.append(_table(header, rows, caption=cap))
                i = j
                continue
            elif re.fullmatch(r"!\[[^\]]*\]\([^)\s]+\)", s):
                flush()
                m = re.fullmatch(r"!\[([^\]]*)\]\(([^)\s]+)\)", s)
                alt, src = m.groups()
                data = self.figure_bytes(src)
                if data is None:
                    out.append(f'<p class="none">[figure {_e(src)} missing]</p>')
                else:
                    self.figures.append(src)
                    out.append(f'<figure class="wide">{_img(data, alt or src)}'
                               f"<figcaption>{_e(alt)} ({_e(src)})</figcaption></figure>")
            elif re.match(r"[-*]\s+", s):
                if para:
                    flush()
                items.append(re.sub(r"^[-*]\s+", "", s))
            else:
                if items:
                    flush()
                para.append(s)
            i += 1
        flush()
        return "\n".join(out), title


def _table_key(header: list[str], rows: list[list[str]]) -> tuple:
    return (tuple(header), tuple(tuple(r) for r in rows))


# --- the run page -----------------------------------------------------------------------

def _read_csv(path: Path) -> pd.DataFrame | None:
    if not path.is_file():
        return None
    try:
        return pd.read_csv(path, dtype={"method": str, "scene": str, "scene_hash": str})
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None


def _facts(manifest: dict, results: pd.DataFrame | None) -> tuple[str, str]:
    """The badges under the title and the grid of facts."""
    tasks = manifest.get("tasks") or {}
    expected = list(tasks.get("expected") or [])
    finished, failed = list(tasks.get("finished") or []), list(tasks.get("failed") or [])
    missing = list(tasks.get("missing") or [])
    failures = manifest.get("failures") or []
    code = manifest.get("code") or {}
    timings = manifest.get("timings") or {}
    seeds = manifest.get("seeds") or ([manifest["seed"]] if "seed" in manifest else [])
    frames = len(expected) if expected else (
        results["scene"].nunique() if results is not None and "scene" in results else None)
    git = manifest.get("git_revision") or code.get("git_revision") or ""
    dirty = code.get("uncommitted_changes", manifest.get("uncommitted_changes"))

    badges = [f'<span class="badge">{_e(manifest.get("kind", "run"))}</span>']
    if failed or missing or failures:
        badges.append(f'<span class="badge bad">{len(failed) or len(failures)} failed, '
                      f"{len(missing)} missing</span>")
    elif expected:
        badges.append(f'<span class="badge good">complete: {len(finished)} of '
                      f"{len(expected)} tasks</span>")
    if manifest.get("stopped_early") or manifest.get("interrupted"):
        badges.append('<span class="badge bad">stopped early</span>')
    if dirty:
        badges.append('<span class="badge warn">uncommitted changes</span>')
    elif dirty is not None:
        badges.append('<span class="badge">committed code</span>')

    wall = timings.get("wall_s")
    facts = [
        ("experiment", manifest.get("experiment", "?")),
        ("kind", manifest.get("kind", "?")),
        ("seeds", ", ".join(str(s) for s in seeds) or "-"),
        ("frames", "-" if frames is None else str(frames)),
        ("tasks finished", f"{len(finished)} of {len(expected)}" if expected else "-"),
        ("failed / missing", f"{len(failed)} / {len(missing)}"),
        ("git revision", git[:12] or "-"),
        ("uncommitted changes", "-" if dirty is None else "yes" if dirty else "no"),
        ("code fingerprint", code.get("digest", "-")),
        ("config hash", manifest.get("config_hash", "-")),
        ("wall time", "-" if wall is None else f"{_num(wall, '.1f')} s"),
        ("tasks run / reused", f"{timings.get('tasks_run', '-')} / "
                               f"{timings.get('tasks_reused', '-')}"),
    ]
    workers = (manifest.get("executor") or {}).get("workers")
    if workers is not None:
        facts[10] = ("wall time", f"{facts[10][1]} on {workers} worker"
                                  f"{'s' if workers != 1 else ''}")
    grid = '<dl class="facts">' + "".join(
        f"<div><dt>{_e(k)}</dt><dd>{_e(v)}</dd></div>" for k, v in facts) + "</dl>"
    return " ".join(badges), grid


def _failures_html(manifest: dict) -> str:
    failures = manifest.get("failures") or []
    if not failures:
        return ""
    rows = []
    for f in failures:
        msg = str(f.get("message", "")).splitlines()
        tb = f.get("traceback")
        detail = (f"<details><summary>traceback</summary><pre>{_e(tb)}</pre></details>"
                  if tb else "")
        rows.append([f"<td>{_e(f.get('scene') or f.get('scene_hash', ''))}</td>",
                     f"<td>{_e(f.get('method') or '')}</td>",
                     f"<td>{_e(f.get('seed', ''))}</td>", f"<td>{_e(f.get('type', ''))}</td>",
                     f"<td>{_e(msg[0] if msg else '')}{detail}</td>"])
    return ('<div class="alert bad" id="failures"><div class="verdict">'
            f"{len(failures)} task failure{'s' if len(failures) != 1 else ''}</div>"
            + _table(["scene", "method", "seed", "type", "message"], rows, raw=True)
            + "</div>")


def _details_facts(manifest: dict) -> str:
    """Packages, the code fingerprint and the configuration, folded."""
    parts = []
    code = manifest.get("code") or {}
    packages = manifest.get("packages") or code.get("libraries") or {}
    if packages:
        parts.append(_table(["package", "version"],
                            [[k, v] for k, v in packages.items()], caption="packages"))
    if code:
        parts.append(_table(["field", "value"], [
            [k, json.dumps(v) if isinstance(v, dict | list) else v] for k, v in code.items()
            if k != "libraries"], caption="code fingerprint"))
    if manifest.get("git_revision"):
        parts.append(f"<p>git revision <code>{_e(manifest['git_revision'])}</code></p>")
    for key in ("config", "evaluation"):
        if manifest.get(key):
            parts.append(f"<h3>{_e(key)}</h3><pre>{_e(json.dumps(manifest[key], indent=1))}"
                         "</pre>")
    return ("<details><summary>Packages, code and configuration</summary>"
            f'<div class="body">{"".join(parts)}</div></details>')


def _zoom(h: int, w: int) -> int:
    """The whole factor that enlarges an (h, w) crop to about CROP_DISPLAY_PX."""
    return int(min(8, max(1, round(CROP_DISPLAY_PX / max(h, w, 1)))))


def _overlay(crop_png: bytes, box: list[float], truth: list, candidates: list[dict],
             correct: list[bool]) -> bytes:
    """The crop enlarged, with the true axes and the candidates that reach into its box
    drawn on it (truth yellow, correct green, false red)."""
    crop = cv2.imdecode(np.frombuffer(crop_png, np.uint8), cv2.IMREAD_GRAYSCALE)
    if crop is None or crop.size == 0:
        raise ValueError("the crop is not a decodable PNG")
    x0, y0, x1, y1 = (float(v) for v in box)
    h, w = crop.shape
    k = _zoom(h, w)
    big = cv2.cvtColor(cv2.resize(crop, (w * k, h * k), interpolation=cv2.INTER_NEAREST),
                       cv2.COLOR_GRAY2BGR)
    # box pixel x -> crop pixel (x - x0 + 0.5) * w / (x1 - x0) - 0.5, then k times larger
    sx, sy = w * k / max(x1 - x0, 1e-9), h * k / max(y1 - y0, 1e-9)
    shift = 4  # sub-pixel drawing: coordinates in 1/16 px

    def pt(p) -> tuple[int, int]:
        return (round(((float(p[0]) - x0 + 0.5) * sx - 0.5) * 2 ** shift),
                round(((float(p[1]) - y0 + 0.5) * sy - 0.5) * 2 ** shift))

    def near(a, b) -> bool:
        lo_x, hi_x = min(a[0], b[0]), max(a[0], b[0])
        lo_y, hi_y = min(a[1], b[1]), max(a[1], b[1])
        return hi_x >= x0 and lo_x <= x1 and hi_y >= y0 and lo_y <= y1

    thick = max(1, k // 2 + 1)
    dash = 2 ** shift * max(4, 2 * k)
    for a, b in truth:
        if near(a, b):
            # dashed, so that the object under it stays visible
            p0, p1 = np.array(pt(a), float), np.array(pt(b), float)
            n = max(1, int(np.hypot(*(p1 - p0)) // dash))
            for i in range(0, n, 2):
                q0, q1 = p0 + (p1 - p0) * i / n, p0 + (p1 - p0) * min(i + 1, n) / n
                cv2.line(big, tuple(int(v) for v in q0), tuple(int(v) for v in q1),
                         TRUTH_BGR, max(1, thick - 1), cv2.LINE_AA, shift)
    for c, ok in zip(candidates, correct, strict=False):
        a, b = c["ends"]
        if near(a, b):
            cv2.line(big, pt(a), pt(b), CORRECT_BGR if ok else FALSE_BGR, thick, cv2.LINE_AA,
                     shift)
    return encode_png(big)


def _hit_mask(series: pd.Series) -> np.ndarray:
    if series.dtype == bool:
        return series.to_numpy()
    return series.astype(str).str.strip().str.lower().isin(["true", "1", "1.0"]).to_numpy()


class _Tasks:
    """Task files of a run, read once each."""

    def __init__(self, run: Path):
        self.run = run
        self.cache: dict[str, dict] = {}

    def get(self, scene_hash: str) -> dict:
        if scene_hash not in self.cache:
            try:
                data = json.loads((self.run / "tasks" / f"{scene_hash}.json").read_text())
            except (OSError, ValueError):
                data = {}
            self.cache[scene_hash] = data if isinstance(data, dict) else {}
        return self.cache[scene_hash]


def _candidates_near(task: dict, method: str, box: list[float]) -> tuple[list, list, int, int]:
    cands = list((task.get("candidates") or {}).get(method) or [])
    correct = list((task.get("correct") or {}).get(method) or [])
    correct += [False] * (len(cands) - len(correct))
    x0, y0, x1, y1 = box
    n = n_ok = 0
    for c, ok in zip(cands, correct, strict=False):
        (a, b) = c.get("ends", [[np.nan, np.nan], [np.nan, np.nan]])
        if (max(a[0], b[0]) >= x0 and min(a[0], b[0]) <= x1 and max(a[1], b[1]) >= y0
                and min(a[1], b[1]) <= y1):
            n += 1
            n_ok += bool(ok)
    return cands, correct, n, n_ok


def _miss_card(run: Path, tasks: _Tasks, row, method: str) -> str:
    key = f"{row.scene_hash}-{row.seed}-{row.object_id}"
    crop_path = run / "figures" / "crops" / f"{key}.png"
    title = f"{row.scene} · object {row.object_id}"
    meta = (f"{_num(row.range_m, '.1f')} m · {_num(getattr(row, 'los_angle_deg', None), '.0f')}"
            f"° to the line of sight")
    extra = []
    if hasattr(row, "yaw_deg"):
        extra.append(f"yaw {_num(row.yaw_deg, '.0f')}°")
    if hasattr(row, "object_pixels"):
        extra.append(f"{_num(row.object_pixels, '.0f')} px")
    extra.append(f"seed {row.seed}")
    pics = '<p class="none">no crop saved</p>'
    near_text = ""
    crop = crop_path.read_bytes() if crop_path.is_file() else None
    if crop is not None and _is_png(crop):
        try:
            box = [float(v) for v in json.loads(str(row.crop_box))]
            if len(box) != 4:
                raise ValueError
        except (ValueError, TypeError, AttributeError):
            box = None
        shape = cv2.imdecode(np.frombuffer(crop, np.uint8), cv2.IMREAD_GRAYSCALE)
        width = None if shape is None else shape.shape[1] * _zoom(*shape.shape)
        plain = _img(crop, f"crop of {key}", cls="crop", width=width)
        if box is not None:
            task = tasks.get(str(row.scene_hash))
            cands, correct, n, n_ok = _candidates_near(task, method, box)
            try:
                over = _overlay(crop, box, task.get("truth") or [], cands, correct)
                pics = plain + _img(over, f"{key} with {method}'s candidates",
                                    cls="overlay")
            except (ValueError, TypeError, KeyError, IndexError):
                pics = plain
            near_text = (f"{n or 'no'} candidate{'s' if n != 1 else ''} of {method} near "
                         f"it{f' ({n_ok} correct)' if n_ok else ''}")
        else:
            pics = plain
    return (f'<div class="card" id="miss-{_e(_slug(method))}-{_e(key)}">'
            f'<div class="pics">{pics}</div><div class="title">{_e(title)}</div>'
            f'<div class="meta">{_e(meta)}</div>'
            f'<div class="meta">{_e(" · ".join(extra))}</div>'
            + (f'<div class="meta">{_e(near_text)}</div>' if near_text else "") + "</div>")


def _legend() -> str:
    def swatch(bgr):
        return f"#{bgr[2]:02x}{bgr[1]:02x}{bgr[0]:02x}"

    return ('<p class="legend">'
            f'<span><i style="background:{swatch(TRUTH_BGR)}"></i>true axis</span>'
            f'<span><i style="background:{swatch(CORRECT_BGR)}"></i>correct candidate</span>'
            f'<span><i style="background:{swatch(FALSE_BGR)}"></i>false candidate</span>'
            "</p>")


#: Miss cards per method in a run's page (nearest first).
MAX_CARDS = 24


def _recognition_html(run: Path, manifest: dict, *, expand: bool = False
                      ) -> tuple[str, list[tuple[str, str]], str]:
    """The misses and false positives of a recognition run, the nav entries, and a
    one-paragraph summary for the top of the page."""
    outcomes = _read_csv(run / "outcomes.csv")
    if outcomes is None or outcomes.empty or "hit" not in outcomes:
        return "", [], ""
    fps = _read_csv(run / "false_positives.csv")
    if fps is None:
        fps = pd.DataFrame(columns=["seed", "scene", "scene_hash", "method", "candidate",
                                    "x", "y", "range_m"])
    methods = [str(m) for m in manifest.get("methods") or []]
    methods += [m for m in dict.fromkeys(outcomes["method"]) if m not in methods]
    outcomes = outcomes.assign(_hit=_hit_mask(outcomes["hit"]))
    misses = outcomes[~outcomes["_hit"]]
    tasks = _Tasks(run)
    obj = ["seed", "scene_hash", "object_id"]
    n_objects = len(outcomes.drop_duplicates(obj))
    # The nearest MAX_CARDS misses of each method get a card (a ten-seed run has over a
    # thousand misses; every one is in outcomes.csv).
    shown = {m: set(map(tuple, g.sort_values(["range_m", *obj], kind="stable")
                         [obj].head(MAX_CARDS).astype(str).to_numpy()))
             for m, g in misses.groupby(misses["method"].astype(str))}

    parts = ['<h2 id="misses">Misses</h2>']
    if misses.empty:
        parts.append(f'<div class="alert good"><div class="verdict">No method missed any of '
                     f"the {n_objects} objects.</div></div>")
    else:
        # one row per object some method missed, one column per method
        missed_keys = misses.drop_duplicates(obj)
        first = outcomes.drop_duplicates(obj).set_index(obj)
        order = first.loc[pd.MultiIndex.from_frame(missed_keys[obj])].sort_values(
            ["range_m"], kind="stable")
        status = outcomes.set_index([*obj, "method"])["_hit"]
        header = ["scene", "object", "range m", "los angle °", *methods, "missed by"]
        rows = []
        for key, r in order.iterrows():
            cells = [f"<td>{_e(r['scene'])}</td>", f"<td class=\"num\">{_e(key[2])}</td>",
                     f'<td class="num">{_num(r["range_m"], ".1f")}</td>',
                     f'<td class="num">{_num(r.get("los_angle_deg"), ".0f")}</td>']
            k = 0
            for m in methods:
                hit = status.get((*key, m))
                if hit is None:
                    cells.append("<td></td>")
                elif bool(hit):
                    cells.append('<td class="hit">·</td>')
                else:
                    k += 1
                    target = (f"miss-{_slug(m)}-{key[1]}-{key[0]}-{key[2]}"
                              if tuple(map(str, key)) in shown.get(m, ()) else
                              f"method-{_slug(m)}")
                    cells.append(f'<td class="miss"><a href="#{_e(target)}" '
                                 f'title="missed by {_e(m)}">✗</a></td>')
            cells.append(f'<td class="num">{k} of {len(methods)}</td>')
            rows.append(cells)
        parts.append(f"<p>{len(order)} of the {n_objects} objects were missed by at least one "
                     "method (✗: missed; ·: found). Open a method below for the crops.</p>")
        parts.append(_table([_e(h) for h in header], rows, raw=True))
    parts.append(_legend())

    for m in methods:
        mm = misses[misses["method"] == m].sort_values(["range_m", *obj], kind="stable")
        mo = outcomes[outcomes["method"] == m]
        mf = fps[fps["method"].astype(str) == m]
        n_obj = len(mo.drop_duplicates(obj))
        frames_fp = mf.drop_duplicates(["seed", "scene_hash"]) if not mf.empty else mf
        count = (f"<b>{len(mm)}</b> missed" if len(mm) else "0 missed") + (
            f" of {n_obj} · {len(mf)} false positive{'s' if len(mf) != 1 else ''}"
            f"{f' in {len(frames_fp)} frame' if len(mf) else ''}"
            f"{'s' if len(frames_fp) > 1 else ''}")
        body = []
        if mm.empty:
            body.append('<p class="none">No object missed.</p>')
        else:
            body.append('<div class="cards">' + "".join(
                _miss_card(run, tasks, r, m)
                for r in mm.head(MAX_CARDS).itertuples(index=False)) + "</div>")
            if len(mm) > MAX_CARDS:
                body.append(f'<p class="none">The nearest {MAX_CARDS} of {len(mm)} misses; '
                            "every one is in outcomes.csv.</p>")
        body.append(_false_positive_table(mf))
        parts.append(f'<details id="method-{_e(_slug(m))}"{" open" if expand else ""}>'
                     f"<summary>{_e(m)}"
                     f'<span class="count">{count}</span></summary>'
                     f'<div class="body">{"".join(body)}</div></details>')

    parts.append('<h2 id="false-positives">False positives per frame</h2>')
    parts.append(_fp_matrix(fps, outcomes, methods))
    n_missed = len(misses.drop_duplicates(obj))
    per_miss = misses.groupby("method").size().reindex(methods, fill_value=0)
    per_fp = fps.groupby(fps["method"].astype(str)).size().reindex(methods, fill_value=0)

    def best(counts: pd.Series) -> str:
        low = counts.min()
        return f"{', '.join(_e(m) for m in counts.index[counts == low])} ({int(low)})"

    summary = (f'<div class="alert {"good" if n_missed == 0 else "plain"}"><b>{n_missed} of '
               f"{n_objects} objects</b> missed by at least one method · fewest misses: "
               f"{best(per_miss)} · fewest false positives: {best(per_fp)} · "
               '<a href="#misses">the misses</a></div>') if methods else ""
    return ("\n".join(parts), [("misses", "Misses"), ("false-positives", "False positives")],
            summary)


def _false_positive_table(mf: pd.DataFrame) -> str:
    if mf.empty:
        return '<p class="none">No false positive.</p>'
    rows = []
    for (scene, seed), g in mf.groupby(["scene", "seed"], sort=False):
        at = "; ".join(f"({_num(r.x, '.0f')}, {_num(r.y, '.0f')}) at "
                       f"{_num(r.range_m, '.1f')} m" for r in g.itertuples(index=False))
        rows.append([scene, str(seed), str(len(g)), at])
    return ("<h3>False positives</h3>"
            + _table(["scene", "seed", "count", "where (x, y) px and range"], rows))


def _fp_matrix(fps: pd.DataFrame, outcomes: pd.DataFrame, methods: list[str]) -> str:
    frames = outcomes.drop_duplicates(["seed", "scene_hash"])[["seed", "scene_hash", "scene"]]
    if fps.empty:
        return '<p class="none">No false positives in any frame.</p>'
    counts = fps.groupby(["seed", "scene_hash", "method"]).size()
    rows = []
    for r in frames.itertuples(index=False):
        cells = [r.scene, str(r.seed)]
        total = 0
        for m in methods:
            c = int(counts.get((r.seed, r.scene_hash, m), 0))
            total += c
            cells.append(str(c) if c else "")
        cells.append(str(total))
        rows.append(cells)
    return _table(["scene", "seed", *methods, "total"], rows)


def run_html(run_dir: str | Path, *, expand: bool = False) -> str:
    """A self-contained HTML page of a run: its facts, tables, figures and, for a
    recognition run, the misses and false positives of every method.

    Parameters
    ----------
    run_dir : str or Path
        A run folder (``harness run``), best after ``harness report`` wrote its Markdown
        tables and figures; without them the page shows ``results.csv``.
    expand : bool, optional
        Open every drill-down (for printing); by default they are folded, with the counts
        in their titles.

    Returns
    -------
    str
        The page: figures inlined as ``data:`` URIs, no scripts, no remote resources.

    Raises
    ------
    FileNotFoundError
        When ``run_dir`` has no ``manifest.json``.
    ValueError
        When the manifest is not a JSON object.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise FileNotFoundError(f"`run_dir` {str(run)!r} is not a folder")
    manifest = read_manifest(run)
    results = _read_csv(run / "results.csv")
    md_files = sorted(p for p in run.glob("*.md") if p.is_file())
    texts = {p.name: p.read_text(errors="replace") for p in md_files}
    # the file each table came from, to caption the copy the report embeds
    table_names: dict[tuple, str] = {}
    for name, text in texts.items():
        if name != "report.md":
            for header, rows in md_tables(text):
                table_names.setdefault(_table_key(header, rows), name)
    md = _Markdown(run, table_names)

    title = f"{manifest.get('experiment', run.name)}: {manifest.get('kind', 'run')}"
    sections, nav = [], []
    if "report.md" in texts:
        body, heading = md.convert(texts["report.md"])
        title = heading or title
        sections.append(f'<section id="report">{body}</section>')
        nav += md.headings
    shown = {_table_key(h, r) for h, r in md_tables(texts.get("report.md", ""))}
    extra = []
    for name, text in texts.items():
        if name == "report.md":
            continue
        for header, rows in md_tables(text):
            key = _table_key(header, rows)
            if key not in shown:
                shown.add(key)
                extra.append(_table(header, rows,
                                    caption=f'<a href="{_e(name)}">{_e(name)}</a>'))
    if extra:
        sections.append('<h2 id="tables">More tables</h2>' + "".join(extra))
        nav.append(("tables", "More tables"))
    if not texts and results is not None:
        sections.append('<h2 id="results">Results</h2>'
                        '<p class="sub">No report written yet (<code>harness report</code>); '
                        "the rows of results.csv:</p>" + _frame_table(results))
        nav.append(("results", "Results"))

    summary = ""
    if manifest.get("kind") == "recognition":
        rec, rec_nav, summary = _recognition_html(run, manifest, expand=expand)
        if rec:
            sections.append(rec)
            nav += rec_nav

    figures = [p for p in sorted(run.glob("*.png")) if p.name not in set(md.figures)]
    figs = []
    for p in figures:
        data = p.read_bytes()
        if _is_png(data):
            figs.append(f"<figure class=\"wide\">{_img(data, p.stem)}<figcaption>{_e(p.name)}"
                        "</figcaption></figure>")
    if figs:
        sections.append('<h2 id="figures">Figures</h2>' + "".join(figs))
        nav.append(("figures", "Figures"))

    badges, facts = _facts(manifest, results)
    description = (manifest.get("config") or {}).get("description", "")
    nav.append(("run", "Run details"))
    head = [f"<h1>{_e(title)}</h1>"]
    note = partial_note(run, manifest)
    if note:
        head.append(f'<div class="alert bad" id="partial"><div class="verdict">Partial run'
                    f"</div><div>{_e(note)}</div></div>")
    if description:
        head.append(f'<p class="sub">{_e(description)}</p>')
    head += [f"<div>{badges}</div>", facts, _failures_html(manifest), summary,
             "<nav>" + "".join(f'<a href="#{_e(a)}">{_e(t)}</a>' for a, t in nav) + "</nav>"]
    tail = ['<h2 id="run">Run details</h2>', _details_facts(manifest),
            f"<footer>Made from the files of {_e(run.resolve().name)}; figures are inlined, "
            "so this page stands alone.</footer>"]
    return _page(title, "\n".join(head + sections + tail))


def write_run_html(run_dir: str | Path, *, expand: bool = False) -> Path:
    """Write :func:`run_html` of ``run_dir`` to ``run_dir/report.html`` (atomically);
    return its path."""
    run = Path(run_dir)
    page = run_html(run, expand=expand)
    path = run / "report.html"
    write_atomic(path, page)
    return path


def run_crops(run_dir: str | Path) -> dict[str, bytes]:
    """The object crops a recognition run saved, keyed ``"{scene_hash}-{seed}-{object_id}"``
    (the ``crops`` argument of :func:`comparison_html`)."""
    root = Path(run_dir) / "figures" / "crops"
    return {p.stem: p.read_bytes() for p in sorted(root.glob("*.png"))} if root.is_dir() else {}


# --- the comparison page ----------------------------------------------------------------

_VERDICT_CLASS = {"regressed": "bad", "improved": "good"}


def _interval(ci: Mapping | None, *, sign: str = "+", fmt: str = ".3f") -> str:
    if not isinstance(ci, Mapping):
        return "-"
    est = ci.get("estimate", ci.get("rate"))
    return (f"{_num(est, sign + fmt)} [{_num(ci.get('low'), sign + fmt)}, "
            f"{_num(ci.get('high'), sign + fmt)}]")


def _pair_html(p: Mapping, crops: Mapping[str, bytes], conf: str) -> str:
    verdict = str(p.get("verdict", "?"))
    cls = _VERDICT_CLASS.get(verdict, "plain")
    mc = p.get("mcnemar") or {}
    a, b = str(p.get("a", "A")), str(p.get("b", "B"))
    lines = [f'<section id="pair-{_e(_slug(b + "-" + a))}">',
             f'<div class="alert {cls}"><div class="verdict">{_e(b)} against {_e(a)}: '
             f"{_e(verdict)}</div>",
             f"<div>misses {_e(p.get('misses_a'))} → {_e(p.get('misses_b'))} of "
             f"{_e(p.get('objects'))} objects; false positives {_e(p.get('false_positives_a'))}"
             f" → {_e(p.get('false_positives_b'))} on {_e(p.get('frames'))} frames</div></div>"]
    rows = [
        ["miss rate (Wilson)", _interval(p.get("miss_rate_a"), sign=""),
         _interval(p.get("miss_rate_b"), sign=""), _num(p.get("change_misses"), "+.0f")],
        ["false positives per frame (bootstrap)",
         _interval(p.get("false_positives_per_frame_a"), sign=""),
         _interval(p.get("false_positives_per_frame_b"), sign=""),
         _interval(p.get("false_positives_per_frame"))],
        ["misses per frame (paired bootstrap)", "", "", _interval(p.get("misses_per_frame"))],
        ["newly missed / newly found (McNemar)", "", "",
         f"{_e(mc.get('newly_missed', '-'))} / {_e(mc.get('newly_found', '-'))}, "
         f"p = {_num(mc.get('pvalue'), '.3g')}"],
    ]
    lines.append(_table(["", f"A [{conf}]", f"B [{conf}]", "B − A"], rows))
    newly = list(p.get("newly_missed") or [])
    lines.append(f"<h3>Objects {_e(b)} newly misses ({len(newly)})</h3>")
    if not newly:
        lines.append('<p class="none">B misses no object that A finds.</p>')
    else:
        cards = []
        for r in newly:
            key = f"{r.get('scene_hash')}-{r.get('seed')}-{r.get('object_id')}"
            png = crops.get(key)
            pic = '<p class="none">no crop</p>'
            if png is not None:
                shape = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
                width = None if shape is None else shape.shape[1] * _zoom(*shape.shape)
                pic = _img(png, f"crop of {key}", cls="crop", width=width)
            where = [f"{_num(r.get('range_m'), '.1f')} m" if r.get("range_m") is not None
                     else "", f"{_num(r.get('los_angle_deg'), '.0f')}° to the line of sight"
                     if r.get("los_angle_deg") is not None else "",
                     f"yaw {_num(r.get('yaw_deg'), '.0f')}°" if r.get("yaw_deg") is not None
                     else ""]
            cards.append(
                f'<div class="card" id="new-{_e(key)}"><div class="pics">{pic}</div>'
                f'<div class="title">{_e(r.get("scene", r.get("scene_hash")))} · object '
                f'{_e(r.get("object_id"))}</div><div class="meta">'
                f'{_e(" · ".join(w for w in where if w))}</div><div class="meta">seed '
                f'{_e(r.get("seed"))} · frame seed {_e(r.get("frame_seed", "-"))}</div></div>')
        lines.append('<div class="cards">' + "".join(cards) + "</div>")
    lines.append("</section>")
    return "\n".join(lines)


def comparison_html(comparison: dict, *, crops: dict[str, bytes] | None = None) -> str:
    """A self-contained HTML page of a comparison (``Comparison.to_dict()`` of
    ``harness compare``): the verdicts, intervals, p-values and newly missed objects.

    Parameters
    ----------
    comparison : dict
        ``{"a", "b", "alpha", "resamples", "seed", "exit_code", "pairs": [...]}``, each pair
        as ``MethodComparison.to_dict()`` writes it (None where a value was NaN).
    crops : dict of str to bytes, optional
        PNG crops of objects, keyed ``"{scene_hash}-{seed}-{object_id}"`` (see
        :func:`run_crops`); the newly missed objects show theirs.

    Returns
    -------
    str

    Raises
    ------
    TypeError
        When ``comparison`` is not a dict or ``crops`` not a dict of bytes.
    ValueError
        When ``comparison`` has no list of ``pairs`` or a crop is not a PNG.
    """
    if not isinstance(comparison, Mapping):
        raise TypeError(f"`comparison` must be a dict (Comparison.to_dict()), got "
                        f"{type(comparison).__name__}")
    pairs = comparison.get("pairs")
    if not isinstance(pairs, list):
        raise ValueError(f"`comparison` must hold a list of 'pairs', got {pairs!r:.60}")
    crops = {} if crops is None else crops
    if not isinstance(crops, Mapping):
        raise TypeError(f"`crops` must be a dict of PNG bytes, got {type(crops).__name__}")
    for k, v in crops.items():
        if not isinstance(v, bytes | bytearray):
            raise TypeError(f"`crops[{k!r}]` must be PNG bytes, got {type(v).__name__}")
        if not _is_png(v):
            raise ValueError(f"`crops[{k!r}]` is not a PNG (starts {bytes(v[:8])!r})")
    alpha = comparison.get("alpha")
    conf = f"{100 * (1 - float(alpha)):g} %" if isinstance(alpha, int | float) else "CI"
    a, b = str(comparison.get("a", "A")), str(comparison.get("b", "B"))
    title = f"{b} against {a}"
    partial = comparison.get("partial") or {}
    verdicts = [str(p.get("verdict", "?")) for p in pairs]
    worst = ("regressed" if "regressed" in verdicts else "improved" if "improved" in verdicts
             else "no significant change")
    n_reg = verdicts.count("regressed")
    head = [f"<h1>{_e(title)}</h1>",
            f'<p class="sub">{len(pairs)} compared pair{"s" if len(pairs) != 1 else ""}; '
            f"exit code {_e(comparison.get('exit_code', '-'))}; α = {_e(alpha)}, "
            f"{_e(comparison.get('resamples', '-'))} bootstrap resamples over frames, seed "
            f"{_e(comparison.get('seed', '-'))}</p>",
            f'<div class="alert {_VERDICT_CLASS.get(worst, "plain")}"><div class="verdict">'
            + (f"{n_reg} of {len(pairs)} regressed" if n_reg else
               f"{_e(worst[0].upper() + worst[1:])}") + "</div>"
            + "".join(f"<div>{_e(p.get('b'))} against {_e(p.get('a'))}</div>"
                      for p in pairs if p.get("verdict") == "regressed") + "</div>"]
    head += [f'<div class="alert bad"><div class="verdict">Partial run</div><div>{_e(run)}: '
             f"{_e(note)} (compared with --allow-partial)</div></div>"
             for run, note in (partial.items() if isinstance(partial, Mapping) else ())]
    rows = []
    for p in pairs:
        mc = p.get("mcnemar") or {}
        v = str(p.get("verdict", "?"))
        badge = f'<span class="badge {_VERDICT_CLASS.get(v, "")}">{_e(v)}</span>'
        rows.append([
            f"<td>{badge}</td>", f"<td>{_e(p.get('a'))}</td>", f"<td>{_e(p.get('b'))}</td>",
            f'<td class="num">{_e(p.get("misses_a"))} → {_e(p.get("misses_b"))}</td>',
            f'<td class="num">{_e(mc.get("newly_missed", "-"))} / '
            f'{_e(mc.get("newly_found", "-"))}</td>',
            f'<td class="num">{_num(mc.get("pvalue"), ".3g")}</td>',
            f'<td class="num">{_e(_interval(p.get("misses_per_frame")))}</td>',
            f'<td class="num">{_e(p.get("false_positives_a"))} → '
            f'{_e(p.get("false_positives_b"))}</td>',
            f'<td class="num">{_e(_interval(p.get("false_positives_per_frame")))}</td>',
            f'<td class="num">{_e(p.get("frames"))}</td>',
            f'<td class="num">{_e(p.get("objects"))}</td>'])
    header = ["verdict", "A", "B", "misses A → B", "newly missed / found", "McNemar p",
              f"Δ misses per frame [{conf}]", "FPs A → B", f"Δ FPs per frame [{conf}]",
              "frames", "objects"]
    body = ['<h2 id="summary">Summary</h2>',
            _table([_e(h) for h in header], rows, raw=True, cls="wrap"),
            f"<p class=\"sub\">Regressed: B misses significantly more (exact McNemar p &lt; "
            f"{_e(alpha)}) or the {_e(conf)} paired bootstrap interval of the change in false "
            "positives per frame lies above 0. Improved: the same on the other side, with "
            "nothing worse. Few frames make the bootstrap too narrow; read a CI-size verdict "
            "as a hint.</p>"]
    for p in pairs:
        body.append(_pair_html(p, crops, conf))
    return _page(title, "\n".join(head + body))
