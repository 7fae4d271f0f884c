"""``harness score-disparity``: any matcher's disparities against an exported set.

A results folder holds one disparity file per frame, named by the truth set's layout as
the benchmarks name results: Middlebury ``NAME/disp0.pfm`` (float32, ``inf`` = no value),
KITTI ``disp_0/NNNNNN_10.png`` (uint16 disparity * 256, 0 = no value; a bare
``NNNNNN_10.png`` is accepted too). The truth is the set ``harness export`` wrote, or a
genuine Middlebury 2014 / KITTI 2015 folder in the same layout.

Measures, on two regions of each frame: ``all`` (every pixel with ground truth) and
``noc`` (those the right camera sees: Middlebury ``mask0nocc.png`` = 255, KITTI
``disp_noc_0``):

- ``density``: the share of the region's pixels with an estimate;
- Middlebury ``bad0.5``, ``bad1``, ``bad2``, ``bad4``: the share of the estimated pixels
  whose error exceeds 0.5, 1, 2, 4 px (``bad2`` is :func:`rangescale.stereo_metrics`'s
  ``bad2``: invalid pixels are not errors, they lower the density); ``avgerr`` and
  ``rms``, the mean absolute and root-mean-square error; ``a90``, the error that 90 % of
  the estimated pixels do not exceed;
- KITTI ``d1_bg``, ``d1_fg``, ``d1_all``: the share of estimated pixels whose error
  exceeds 3 px *and* 5 % of the true disparity, on the background, the foreground
  (the objects' masks: KITTI ``obj_map`` > 0, or our instance mask's objects) and all.

With ``interpolate`` every hole of the estimate is first filled as KITTI's development
kit does (:func:`interpolate_background`), so that every pixel is scored (the KITTI
server's convention); ``density`` is still that of the map as given.

Over several frames the counts are pooled (each pixel one vote, as KITTI pools);
``a90`` is the mean of the frames' values (as Middlebury's tables average images). The
per-range-band table bands the ``all`` pixels by their true range (the export's range
maps, or the truth's disparity through the calibration) at the export's bands; the
per-object table scores each placed object's pixels (exports only).
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from scenes.formats import (
    KITTI,
    MASK_VISIBLE,
    MIDDLEBURY,
    Layout,
    detect_layout,
    read_calibration,
    read_pfm,
    read_png,
)

#: Middlebury's error thresholds, pixels.
BAD_THRESHOLDS = (0.5, 1.0, 2.0, 4.0)
#: KITTI's outlier: error above this many pixels and above this share of the truth.
D1_PIXELS, D1_RELATIVE = 3.0, 0.05
#: Range bands (metres) for a truth set that names none (a genuine benchmark folder).
DEFAULT_BANDS = (1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0)
#: Instance ids at or above this are objects (0 nothing, 1 terrain).
FIRST_OBJECT_ID = 2
REGIONS = ("all", "noc")


def _bad(t: float) -> str:
    return f"bad{t:g}"


def interpolate_background(disparity: ArrayLike) -> NDArray[np.float32]:
    """Fill the holes (NaN) of a disparity map as KITTI's development kit does.

    Along each row, a run of holes between two valid pixels takes the smaller of their
    disparities (the background's, as an occluded band is); holes before the first and
    after the last valid pixel of a row take that pixel's value. Rows without any value
    above the first row with values take that row's values, rows below the last take the
    last's (the kit's extrapolation up and down each column); one between two such rows
    takes the row above it (where the kit would leave it empty).

    Examples
    --------
    >>> interpolate_background([[np.nan, 5, np.nan, np.nan, 2, np.nan]]).tolist()
    [[5.0, 5.0, 2.0, 2.0, 2.0, 2.0]]
    """
    d = np.array(disparity, np.float32)
    if d.ndim != 2:
        raise ValueError(f"`disparity` must be 2-dimensional, got shape {d.shape}")
    h, w = d.shape
    cols = np.arange(w)
    for row in d:
        ok = np.isfinite(row)
        if not ok.any() or ok.all():
            continue
        idx = np.flatnonzero(ok)
        # The nearest valid column at or before / at or after each column.
        before = np.maximum.accumulate(np.where(ok, cols, -1))
        after = np.minimum.accumulate(np.where(ok, cols, w)[::-1])[::-1]
        inner = ~ok & (before >= 0) & (after < w)
        row[inner] = np.minimum(row[before[inner]], row[after[inner]])
        row[cols < idx[0]] = row[idx[0]]
        row[cols > idx[-1]] = row[idx[-1]]
    empty = ~np.isfinite(d).any(axis=1)
    if empty.any() and not empty.all():
        full = np.flatnonzero(~empty)
        rows = np.arange(h)
        # Above the first valid row: its value; below the last: the last's; between two:
        # the earlier one (the column is extrapolated downwards from it).
        src = full[np.clip(np.searchsorted(full, rows, side="right") - 1, 0, len(full) - 1)]
        d[empty] = d[src[empty]]
    return d


def region_counts(estimate: NDArray, truth: NDArray, region: NDArray[np.bool_]) -> dict:
    """The poolable counts of one region: ``pixels`` (truth known), ``estimated``, the
    counts above each threshold, ``d1``, the sums of absolute and squared error, and the
    region's ``a90`` (NaN without estimates)."""
    sel = region & np.isfinite(truth)
    est = sel & np.isfinite(estimate)
    gt = truth[est].astype(np.float64)
    err = np.abs(estimate[est].astype(np.float64) - gt)
    out = {"pixels": int(sel.sum()), "estimated": int(est.sum())}
    for t in BAD_THRESHOLDS:
        out[_bad(t)] = int(np.count_nonzero(err > t))
    out["d1"] = int(np.count_nonzero((err > D1_PIXELS) & (err > D1_RELATIVE * np.abs(gt))))
    out["abs_sum"] = float(err.sum())
    out["sq_sum"] = float((err**2).sum())
    # The smallest error that at least 90 % of the estimated pixels do not exceed.
    out["a90"] = float(np.quantile(err, 0.9, method="inverted_cdf")) if err.size else math.nan
    return out


def rates(counts: dict) -> dict:
    """Rates of pooled :func:`region_counts` (NaN where nothing was estimated)."""
    n, e = counts["pixels"], counts["estimated"]

    def share(k: int, m: int) -> float:
        return k / m if m else math.nan

    out = {"pixels": n, "density": share(e, n)}
    for t in BAD_THRESHOLDS:
        out[_bad(t)] = share(counts[_bad(t)], e)
    out["avgerr"] = counts["abs_sum"] / e if e else math.nan
    out["rms"] = math.sqrt(counts["sq_sum"] / e) if e else math.nan
    out["a90"] = counts["a90"]
    out["d1"] = share(counts["d1"], e)
    return out


def _pool(parts: list[dict]) -> dict:
    out = {k: sum(p[k] for p in parts) for k in parts[0] if k != "a90"}
    a90 = [p["a90"] for p in parts if np.isfinite(p["a90"])]
    out["a90"] = float(np.mean(a90)) if a90 else math.nan
    return out


def disparity_scores(estimate: ArrayLike, truth: ArrayLike, *, noc: ArrayLike | None = None,
                     foreground: ArrayLike | None = None,
                     interpolate: bool = False) -> dict[str, dict]:
    """The measures of one disparity map (see the module docstring).

    Parameters
    ----------
    estimate : (H, W) array_like
        The matcher's disparity, NaN (or inf) where it has none.
    truth : (H, W) array_like
        True disparity, non-finite where unknown.
    noc : (H, W) array_like of bool, optional
        The non-occluded pixels (default: every pixel with truth).
    foreground : (H, W) array_like of bool, optional
        The objects' pixels, for ``d1_fg`` (default: none, ``d1_fg`` NaN).
    interpolate : bool
        Fill the estimate's holes first (:func:`interpolate_background`).

    Returns
    -------
    dict
        ``{"all": {...}, "noc": {...}}``: ``pixels``, ``density``, ``bad0.5``, ``bad1``,
        ``bad2``, ``bad4``, ``avgerr``, ``rms``, ``a90``, ``d1_bg``, ``d1_fg``,
        ``d1_all``.
    """
    est, gt = _pair(estimate, truth)
    noc_m = np.isfinite(gt) if noc is None else _mask(noc, gt.shape, "noc")
    fg = np.zeros(gt.shape, bool) if foreground is None else _mask(foreground, gt.shape,
                                                                    "foreground")
    counts = frame_counts(est, gt, noc_m, fg, interpolate=interpolate)
    return {region: summary(counts[region]) for region in REGIONS}


def frame_counts(est: NDArray, gt: NDArray, noc: NDArray[np.bool_], fg: NDArray[np.bool_],
                 *, interpolate: bool = False) -> dict[str, dict[str, dict]]:
    """Per region (``all``, ``noc``) the counts of all, background and foreground pixels."""
    density_of = est
    if interpolate:
        est = interpolate_background(est)
    out = {}
    for region, mask in (("all", np.ones(gt.shape, bool)), ("noc", noc)):
        parts = {"all": region_counts(est, gt, mask), "bg": region_counts(est, gt, mask & ~fg),
                 "fg": region_counts(est, gt, mask & fg)}
        if interpolate:  # the density of the map as given
            given = region_counts(density_of, gt, mask)
            parts["all"]["estimated_given"] = given["estimated"]
        out[region] = parts
    return out


def summary(parts: dict[str, dict]) -> dict:
    """One region's row from its counts (all / bg / fg)."""
    row = rates(parts["all"])
    if "estimated_given" in parts["all"]:
        n = parts["all"]["pixels"]
        row["density"] = parts["all"]["estimated_given"] / n if n else math.nan
    row["d1_bg"] = rates(parts["bg"])["d1"]
    row["d1_fg"] = rates(parts["fg"])["d1"]
    row["d1_all"] = row.pop("d1")
    return row


def _pair(estimate: ArrayLike, truth: ArrayLike) -> tuple[NDArray, NDArray]:
    est = np.asarray(estimate, np.float32)
    gt = np.asarray(truth, np.float32)
    if est.ndim != 2 or est.shape != gt.shape:
        raise ValueError(f"`estimate` {est.shape} and `truth` {gt.shape} must be 2-dimensional "
                         "maps of one shape")
    est = np.where(np.isfinite(est), est, np.float32(np.nan))
    return est, gt


def _mask(m: ArrayLike, shape, name: str) -> NDArray[np.bool_]:
    a = np.asarray(m)
    if a.dtype != bool or a.shape != shape:
        raise ValueError(f"`{name}` must be a bool mask of shape {shape}, got {a.dtype} "
                         f"{a.shape}")
    return a


# --- a truth folder ---------------------------------------------------------------------

@dataclass(frozen=True)
class TruthFrame:
    """One frame of a truth set: its name, scene label, ground truth and regions."""

    name: str
    scene: str
    disparity: NDArray[np.float32]  # NaN where unknown
    noc: NDArray[np.bool_]
    foreground: NDArray[np.bool_]
    range_m: NDArray[np.float64]  # NaN where unknown
    instance: NDArray | None = None
    records: list = field(default_factory=list)


def _truth_frame(lay: Layout, root: Path, name: str, entry: dict | None) -> TruthFrame:
    disp_path = root / lay.path("disparity", name)
    gt = lay.read_disparity(disp_path)
    known = np.isfinite(gt)

    def optional(role: str):
        p = root / lay.path(role, name)
        return p if role in lay.files and p.is_file() else None

    def same_shape(a: NDArray, p: Path) -> NDArray:
        if a.shape[:2] != gt.shape:
            raise ValueError(f"{p} is {a.shape[1]}x{a.shape[0]} pixels, {disp_path} is "
                             f"{gt.shape[1]}x{gt.shape[0]}")
        return a

    if lay is MIDDLEBURY:
        p = optional("mask")
        noc = known & (same_shape(read_png(p), p) == MASK_VISIBLE) if p else known
    else:
        p = optional("disparity_noc")
        noc = known & np.isfinite(same_shape(lay.read_disparity(p), p)) if p else known
    instance = None
    if (p := optional("instance")) is not None:
        instance = same_shape(read_png(p), p)
    if lay is KITTI and (p := optional("objects")) is not None:
        fg = same_shape(read_png(p), p) > 0
    else:
        fg = instance >= FIRST_OBJECT_ID if instance is not None else np.zeros(gt.shape, bool)
    if (p := optional("range")) is not None:
        r = same_shape(read_pfm(p), p).astype(np.float64)
        r = np.where(np.isfinite(r), r, np.nan)
    else:
        cal = read_calibration(lay, root, name)
        if (cal.height, cal.width) != gt.shape:
            raise ValueError(f"{root / lay.path('calib', name)} gives {cal.width}x"
                             f"{cal.height} pixels, {disp_path} is {gt.shape[1]}x{gt.shape[0]}")
        r = cal.range_from_disparity(gt)
    records = []
    if (p := optional("record")) is not None:
        try:
            records = json.loads(p.read_text()).get("records", [])
        except (ValueError, AttributeError):
            raise ValueError(f"{p} is not a frame record (JSON object)") from None
    scene = entry.get("scene", name) if entry else name
    return TruthFrame(name, scene, gt, noc, fg & known, r, instance, records)


def _result_file(lay: Layout, results: Path, name: str) -> Path:
    path = lay.result_file(results, name)
    if not path.is_file():
        raise FileNotFoundError(f"missing disparity file {str(path)!r} for frame {name}")
    return path


def read_truth_set(truth: str | Path) -> tuple[Layout, list[str], dict | None]:
    """The layout, frame names and export manifest (``None`` for a folder that is not an
    export) of a truth folder."""
    root = Path(truth)
    lay = detect_layout(root)
    manifest = None
    if (root / "manifest.json").is_file():
        try:
            manifest = json.loads((root / "manifest.json").read_text())
        except ValueError:
            raise ValueError(f"{root / 'manifest.json'} is not valid JSON") from None
    if isinstance(manifest, dict) and manifest.get("layout") == lay.name:
        names = [f["name"] for f in manifest.get("frames", [])]
    else:
        manifest = None
        names = [n for n in lay.frame_names(root)
                 if (root / lay.path("disparity", n)).is_file()]
    if not names:
        raise ValueError(f"{root} holds no frame with ground truth "
                         f"({lay.files['disparity'].format(name='NAME')})")
    return lay, names, manifest


@dataclass(frozen=True)
class DisparityReport:
    """The scores of a results folder: per frame, pooled, per range band, per object."""

    results: str
    truth: str
    layout: str
    interpolate: bool
    bands: tuple[float, ...]
    frames: pd.DataFrame
    pooled: pd.DataFrame
    by_band: pd.DataFrame
    objects: pd.DataFrame

    def to_dict(self) -> dict:
        def records(df: pd.DataFrame) -> list[dict]:
            return json.loads(df.to_json(orient="records"))

        return {"results": self.results, "truth": self.truth, "layout": self.layout,
                "interpolate": self.interpolate, "range_bands": list(self.bands),
                "pooled": records(self.pooled), "bands": records(self.by_band),
                "frames": records(self.frames), "objects": records(self.objects)}

    def to_markdown(self) -> str:
        fill = (" Holes were filled by KITTI's background interpolation before scoring; "
                "density is that of the files.") if self.interpolate else (
                " Pixels without an estimate are not errors: they lower the density.")
        lines = [f"# {self.results} against {self.truth} ({self.layout})", "",
                 f"{self.frames['frame'].nunique()} frames. Fractions (0.0123 = 1.23 %); "
                 "errors in pixels; bad-t and D1 are shares of the estimated pixels, "
                 "pooled over frames (a90: mean over frames). D1: error > 3 px and > 5 % "
                 f"of the true disparity.{fill}", "",
                 _markdown(self.pooled), "## Per range band (all pixels with ground truth)",
                 "", "Bands by the true range, metres.", "", _markdown(self.by_band)]
        if len(self.objects):
            lines += ["## Per object (the placed objects' visible pixels)", "",
                      _markdown(self.objects.drop(columns=["frame"]))]
        return "\n".join(lines)


def _markdown(df: pd.DataFrame) -> str:
    def fmt(v) -> str:
        if isinstance(v, float | np.floating):
            return "-" if not np.isfinite(v) else f"{v:.4g}"
        return str(v)

    cols = list(df.columns)
    out = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    out += ["| " + " | ".join(fmt(v) for v in row) + " |"
            for row in df.itertuples(index=False)]
    return "\n".join(out) + "\n"


def score_folder(results: str | Path, truth: str | Path, *,
                 bands: tuple[float, ...] | None = None,
                 interpolate: bool = False) -> DisparityReport:
    """Score every frame of a truth set against the results folder's files.

    Parameters
    ----------
    results : str or Path
        The matcher's disparities, named as the module docstring says.
    truth : str or Path
        An exported set (``harness export``) or a benchmark folder in the same layout.
    bands : tuple of float, optional
        Range band edges in metres; default the export's (``range_bands`` of its
        manifest), else :data:`DEFAULT_BANDS`.
    interpolate : bool
        Score the estimates after KITTI's background interpolation.

    Raises
    ------
    FileNotFoundError
        Naming the first missing disparity file (results) or truth file.
    ValueError
        Naming a file that is unreadable or of another shape than its frame's truth.
    """
    results, truth = Path(results), Path(truth)
    if not results.is_dir():
        raise FileNotFoundError(f"no results folder {str(results)!r}")
    lay, names, manifest = read_truth_set(truth)
    entries = {f["name"]: f for f in (manifest or {}).get("frames", [])}
    if bands is None:
        bands = tuple((manifest or {}).get("range_bands") or DEFAULT_BANDS)
    if len(bands) < 2 or any(b <= a for a, b in itertools.pairwise(bands)):
        raise ValueError(f"`bands` must be at least two strictly increasing range edges, "
                         f"got {list(bands)}")
    frame_rows, band_parts, object_rows = [], [], []
    pooled: dict[str, list[dict]] = {r: [] for r in REGIONS}
    for name in names:
        t = _truth_frame(lay, truth, name, entries.get(name))
        path = _result_file(lay, results, name)
        est = lay.read_disparity(path)
        if est.shape != t.disparity.shape:
            raise ValueError(f"{path} is {est.shape[1]}x{est.shape[0]} pixels, the truth of "
                             f"frame {name} is {t.disparity.shape[1]}x{t.disparity.shape[0]}")
        counts = frame_counts(est, t.disparity, t.noc, t.foreground, interpolate=interpolate)
        for region in REGIONS:
            pooled[region].append(counts[region])
            frame_rows.append({"frame": name, "scene": t.scene, "region": region,
                               **summary(counts[region])})
        filled = interpolate_background(est) if interpolate else est
        known = np.isfinite(t.disparity)
        band_parts.append([region_counts(filled, t.disparity, known & (t.range_m >= lo)
                                         & (t.range_m < hi))
                           for lo, hi in itertools.pairwise(bands)])
        object_rows += _objects(filled, t)
    rows = []
    for region in REGIONS:
        parts = pooled[region]
        merged = {k: _pool([p[k] for p in parts]) for k in ("all", "bg", "fg")}
        rows.append({"region": region, "frames": len(parts), **summary(merged)})
    band_rows = []
    for k, (lo, hi) in enumerate(itertools.pairwise(bands)):
        r = rates(_pool([p[k] for p in band_parts]))
        band_rows.append({"band": f"{lo:g}-{hi:g} m", "pixels": r["pixels"],
                          "density": r["density"], "bad2": r["bad2"], "d1": r["d1"],
                          "avgerr": r["avgerr"], "a90": r["a90"]})
    return DisparityReport(str(results), str(truth), lay.name, bool(interpolate),
                           tuple(float(b) for b in bands), pd.DataFrame(frame_rows),
                           pd.DataFrame(rows), pd.DataFrame(band_rows),
                           pd.DataFrame(object_rows, columns=_OBJECT_COLUMNS))


_OBJECT_COLUMNS = ["frame", "scene", "object_id", "kind", "range_m", "pixels", "density",
                   "bad2", "d1", "avgerr"]


def _objects(est: NDArray, t: TruthFrame) -> list[dict]:
    """Each placed object's scores on its visible pixels with ground truth."""
    if t.instance is None:
        return []
    out = []
    for rec in t.records:
        if "axis_px" not in rec:  # the pooled rocks and distractors have no single place
            continue
        r = rates(region_counts(est, t.disparity, t.instance == rec["id"]))
        out.append({"frame": t.name, "scene": t.scene, "object_id": rec["id"],
                    "kind": rec.get("kind", ""), "range_m": rec.get("range_m", math.nan),
                    "pixels": r["pixels"], "density": r["density"], "bad2": r["bad2"],
                    "d1": r["d1"], "avgerr": r["avgerr"]})
    return out
