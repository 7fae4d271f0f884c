"""``harness compare``: is method B better or worse than method A on the same scenes?

A and B are ``RUN`` or ``RUN:METHOD`` (``runs/x:2.0`` is method ``2.0`` of run ``runs/x``):
the same method in two runs of the same scenes, two methods of one run, or, with a bare
``RUN`` on both sides, every method present in both runs. Each run folder is read and
validated as ``harness check`` reads it (:mod:`harness.runfolder`: the manifest,
``results.csv`` and the tidy per-item tables, checked against each other), and a partial
run is refused unless ``allow_partial``. The per-item tables:

- ``outcomes.csv``, one row per frame x object x method: ``experiment, seed, scene,
  scene_hash, frame_seed, method, object_id, range_m, yaw_deg, los_angle_deg, hit,
  candidate``;
- ``false_positives.csv``, one row per false positive: ``experiment, seed, scene,
  scene_hash, frame_seed, method, candidate, x, y, range_m``. A frame is the pair
  ``(seed, scene_hash)``; the frames are those of ``outcomes.csv``.

For each pair of methods the comparison gives the change in misses and in false positives,
the exact McNemar test on the objects that one method finds and the other misses, paired
bootstrap intervals over frames for the change in misses per frame and in false positives
per frame, Wilson intervals for both miss rates, bootstrap intervals for both methods'
false positives per frame, a verdict, and the objects B newly misses. See
:func:`compare_methods` for the verdict rule.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
from numpy.typing import NDArray

from harness.runfolder import (
    FALSE_POSITIVE_COLUMNS,
    FRAME,
    OBJECT,
    OUTCOME_COLUMNS,
    RunFiles,
    as_hits,
    load_recognition_run,
    require_complete,
)
from harness.stats import (
    RESAMPLES,
    BootstrapInterval,
    McNemar,
    bootstrap_mean,
    mcnemar_paired,
    paired_bootstrap,
    wilson_interval,
)
from rangescale._validate import positive
from reports.tables import to_markdown as table_markdown

VERDICTS = ("improved", "regressed", "no significant change")


# --- reading -----------------------------------------------------------------------------

@dataclass(frozen=True)
class RunRef:
    """A parsed ``RUN`` or ``RUN:METHOD`` argument (``method`` is ``None`` for a bare run)."""

    run: Path
    method: str | None = None

    def label(self, method: str | None = None) -> str:
        m = method if method is not None else self.method
        return f"{self.run}:{m}" if m is not None else str(self.run)


def parse_ref(text: str) -> RunRef:
    """Parse ``RUN`` or ``RUN:METHOD``.

    An existing folder is a bare run even when its name holds a colon; otherwise the text
    after the last colon is the method (``runs/x:2.0`` -> run ``runs/x``, method ``2.0``).
    """
    if not isinstance(text, str | Path):
        raise TypeError(f"a run must be given as 'RUN' or 'RUN:METHOD', got {text!r}")
    text = str(text)
    if not text:
        raise ValueError("a run must be given as 'RUN' or 'RUN:METHOD', got ''")
    if Path(text).is_dir() or ":" not in text:
        return RunRef(Path(text))
    run, method = text.rsplit(":", 1)
    if not run or not method:
        raise ValueError(f"a run must be given as 'RUN' or 'RUN:METHOD', got {text!r}")
    return RunRef(Path(run), method)


def validate_table(table: pd.DataFrame, columns: Sequence[str], *, name: str) -> pd.DataFrame:
    """Check that ``table`` has ``columns``; return it with ``method``, ``scene_hash`` and
    ``object_id`` as strings and ``hit`` as bool (when present)."""
    if not isinstance(table, pd.DataFrame):
        raise TypeError(f"`{name}` must be a pandas DataFrame, got {type(table).__name__}")
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise ValueError(f"{name} lacks columns {missing}")
    return as_hits(table, name)


#: A run's tables as compare reads them (:class:`harness.runfolder.RunFiles`).
RunTables = RunFiles


def load_run(run_dir: str | Path) -> RunFiles:
    """Read and validate a run folder: the manifest and the three tables, each checked
    and checked against the others (:func:`harness.runfolder.load_recognition_run`, the
    reader ``harness check`` uses too)."""
    return load_recognition_run(run_dir)


# --- one pair of methods -----------------------------------------------------------------

def _rate(k: int, n: int, alpha: float) -> dict:
    lo, hi = wilson_interval(k, n, confidence=1 - alpha)
    return {"misses": k, "objects": n, "rate": k / n, "low": lo, "high": hi}


@dataclass(frozen=True)
class MethodComparison:
    """Method B against method A on the same objects.

    Changes are B minus A. ``mcnemar.b`` is the number of objects A finds and B misses
    (``newly_missed``), ``mcnemar.c`` those B finds and A misses. ``misses_per_frame`` and
    ``false_positives_per_frame`` are paired bootstrap intervals of the mean change per
    frame; ``false_positives_per_frame_a`` / ``_b`` are each method's own interval;
    ``miss_rate_a`` / ``_b`` hold the Wilson interval of each miss rate.
    """

    a: str
    b: str
    frames: int
    objects: int
    misses_a: int
    misses_b: int
    false_positives_a: int
    false_positives_b: int
    mcnemar: McNemar
    misses_per_frame: BootstrapInterval
    false_positives_per_frame: BootstrapInterval
    false_positives_per_frame_a: BootstrapInterval
    false_positives_per_frame_b: BootstrapInterval
    miss_rate_a: dict
    miss_rate_b: dict
    alpha: float
    verdict: str
    newly_missed: tuple[dict, ...] = field(default_factory=tuple)

    @property
    def regressed(self) -> bool:
        return self.verdict == "regressed"

    def to_dict(self) -> dict:
        out = {k: getattr(self, k) for k in (
            "a", "b", "frames", "objects", "misses_a", "misses_b", "false_positives_a",
            "false_positives_b", "miss_rate_a", "miss_rate_b", "alpha", "verdict")}
        out["change_misses"] = self.misses_b - self.misses_a
        out["change_false_positives"] = self.false_positives_b - self.false_positives_a
        out["mcnemar"] = {"newly_missed": self.mcnemar.b, "newly_found": self.mcnemar.c,
                          "pvalue": self.mcnemar.pvalue}
        for k in ("misses_per_frame", "false_positives_per_frame",
                  "false_positives_per_frame_a", "false_positives_per_frame_b"):
            out[k] = getattr(self, k).to_dict()
        out["newly_missed"] = [dict(r) for r in self.newly_missed]
        return _jsonable(out)


def _jsonable(value):
    """Plain Python values (NaN -> None), so that ``json.dumps(allow_nan=False)`` works."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def compare_methods(outcomes_a: pd.DataFrame, false_positives_a: pd.DataFrame,
                    outcomes_b: pd.DataFrame, false_positives_b: pd.DataFrame, *,
                    method_a: str, method_b: str, label_a: str = "A", label_b: str = "B",
                    alpha: float = 0.05, resamples: int = RESAMPLES,
                    seed: int = 0) -> MethodComparison:
    """Compare method ``method_b`` of tables B with ``method_a`` of tables A.

    Parameters
    ----------
    outcomes_a, outcomes_b : DataFrame
        ``outcomes.csv`` tables (see the module docstring); other methods' rows are ignored.
    false_positives_a, false_positives_b : DataFrame
        ``false_positives.csv`` tables.
    method_a, method_b : str
        The method compared on each side.
    label_a, label_b : str, optional
        Names for the report (``runs/x:2.0``).
    alpha : float, optional
        Significance level, in (0, 1); the intervals have coverage ``1 - alpha``.
    resamples : int, optional
        Bootstrap resamples (default 10,000).
    seed : int, optional
        Bootstrap seed; every interval of the comparison uses it, so the result is
        deterministic.

    Returns
    -------
    MethodComparison

    Raises
    ------
    ValueError
        In one line, when a method has no rows, when the two sides do not hold the same
        objects (the set of ``(seed, scene_hash, object_id)``), when an object appears twice,
        or when a false positive lies on a frame that has no object.

    Notes
    -----
    The verdict, at level ``alpha``:

    - **regressed** when B misses significantly more objects (the exact McNemar p-value
      of the discordant objects is below ``alpha`` and B newly misses more than it newly
      finds), or B has significantly more false positives per frame (the paired bootstrap
      interval of the change lies entirely above 0);
    - otherwise **improved** when B misses significantly fewer objects or has
      significantly fewer false positives per frame (the same tests, the other side);
    - otherwise **no significant change**.

    A B that trades significantly fewer misses for significantly more false positives is
    a regression: nothing that is significantly worse passes. The bootstrap interval of
    the change in misses per frame is reported, but the miss verdict is McNemar's, which
    is exact on the paired objects.

    The percentile bootstrap is too narrow on few frames (its coverage falls short of
    ``1 - alpha`` below some 20 frames): on a CI-size run of 6 frames read its verdict as a
    hint; the 48-frame table1 run is the size it is meant for.
    """
    alpha = positive(alpha, "alpha")
    if alpha >= 1:
        raise ValueError(f"`alpha` must be in (0, 1), got {alpha!r}")
    oa = validate_table(outcomes_a, OUTCOME_COLUMNS, name="outcomes_a")
    ob = validate_table(outcomes_b, OUTCOME_COLUMNS, name="outcomes_b")
    fa = validate_table(false_positives_a, FALSE_POSITIVE_COLUMNS, name="false_positives_a")
    fb = validate_table(false_positives_b, FALSE_POSITIVE_COLUMNS, name="false_positives_b")
    sides = []
    for outcomes, fps, method, label in ((oa, fa, method_a, label_a),
                                         (ob, fb, method_b, label_b)):
        rows = outcomes[outcomes["method"] == method]
        if rows.empty:
            known = list(dict.fromkeys(outcomes["method"]))
            raise ValueError(f"method {method!r} has no outcomes in {label}; it has {known}")
        if rows.duplicated(OBJECT).any():
            dup = rows[rows.duplicated(OBJECT)].iloc[0]
            raise ValueError(f"{label}: object {dup['object_id']} of scene {dup['scene']} "
                             f"appears twice for method {method!r}")
        sides.append((rows, fps[fps["method"] == method]))
    (ra, fpa), (rb, fpb) = sides
    keys_a = set(ra[OBJECT].itertuples(index=False, name=None))
    keys_b = set(rb[OBJECT].itertuples(index=False, name=None))
    if keys_a != keys_b:
        only_a, only_b = sorted(keys_a - keys_b), sorted(keys_b - keys_a)
        first = (only_a or only_b)[0]
        raise ValueError(
            f"{label_a} and {label_b} are not the same scenes: {len(keys_a)} and "
            f"{len(keys_b)} objects, {len(only_a)} only in {label_a} and {len(only_b)} only "
            f"in {label_b} (first: seed {first[0]} scene {first[1]} object {first[2]})")

    merged = ra.merge(rb[[*OBJECT, "hit"]], on=OBJECT, suffixes=("_a", "_b"))
    merged = merged.sort_values(["range_m", *OBJECT], kind="stable").reset_index(drop=True)
    miss_a, miss_b = ~merged["hit_a"].to_numpy(), ~merged["hit_b"].to_numpy()
    test = mcnemar_paired(miss_b, miss_a)  # b: B misses, A finds; c: the reverse

    frames = pd.MultiIndex.from_frame(
        merged[FRAME].drop_duplicates().sort_values(FRAME).reset_index(drop=True))
    per_frame = merged.assign(miss_a=miss_a, miss_b=miss_b).groupby(FRAME)[
        ["miss_a", "miss_b"]].sum().reindex(frames)
    fp_counts = []
    for fps, label in ((fpa, label_a), (fpb, label_b)):
        counts = fps.groupby(FRAME).size()
        stray = counts.index.difference(frames)
        if len(stray):
            raise ValueError(f"{label}: {len(stray)} frame(s) have false positives but no "
                             f"objects in outcomes.csv (first: seed {stray[0][0]} scene "
                             f"{stray[0][1]})")
        fp_counts.append(counts.reindex(frames, fill_value=0).to_numpy())
    boot = {"resamples": resamples, "confidence": 1 - alpha, "seed": seed}
    d_miss = paired_bootstrap(per_frame["miss_a"].to_numpy(), per_frame["miss_b"].to_numpy(),
                              **boot)
    d_fp = paired_bootstrap(fp_counts[0], fp_counts[1], **boot)

    significant = test.pvalue < alpha
    worse = (significant and test.b > test.c) or d_fp.low > 0
    better = (significant and test.c > test.b) or d_fp.high < 0
    verdict = "regressed" if worse else "improved" if better else "no significant change"

    new = merged[~miss_a & miss_b]
    newly = tuple({"scene": r.scene, "scene_hash": r.scene_hash, "seed": r.seed,
                   "frame_seed": r.frame_seed, "object_id": r.object_id,
                   "range_m": r.range_m, "yaw_deg": r.yaw_deg,
                   "los_angle_deg": r.los_angle_deg} for r in new.itertuples(index=False))
    n = len(merged)
    return MethodComparison(
        a=label_a, b=label_b, frames=len(frames), objects=n,
        misses_a=int(miss_a.sum()), misses_b=int(miss_b.sum()),
        false_positives_a=int(fp_counts[0].sum()), false_positives_b=int(fp_counts[1].sum()),
        mcnemar=test, misses_per_frame=d_miss, false_positives_per_frame=d_fp,
        false_positives_per_frame_a=bootstrap_mean(fp_counts[0], **boot),
        false_positives_per_frame_b=bootstrap_mean(fp_counts[1], **boot),
        miss_rate_a=_rate(int(miss_a.sum()), n, alpha),
        miss_rate_b=_rate(int(miss_b.sum()), n, alpha),
        alpha=alpha, verdict=verdict, newly_missed=tuple(_jsonable(r) for r in newly))


# --- runs --------------------------------------------------------------------------------

@dataclass(frozen=True)
class Comparison:
    """Every compared pair of methods, B against A.

    ``exit_code`` is 1 when any pair regressed (B significantly worse than A), else 0.
    """

    a: str
    b: str
    alpha: float
    resamples: int
    seed: int
    pairs: tuple[MethodComparison, ...]
    partial: Mapping[str, str] = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        return 1 if any(p.regressed for p in self.pairs) else 0

    def to_dict(self) -> dict:
        return {"a": self.a, "b": self.b, "alpha": self.alpha, "resamples": self.resamples,
                "seed": self.seed, "exit_code": self.exit_code,
                "partial": dict(self.partial), "pairs": [p.to_dict() for p in self.pairs]}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, allow_nan=False)

    def to_markdown(self) -> str:
        conf = f"{100 * (1 - self.alpha):g} %"
        rows = []
        for p in self.pairs:
            m, f = p.misses_per_frame, p.false_positives_per_frame
            rows.append({
                "A": p.a, "B": p.b, "frames": str(p.frames), "objects": str(p.objects),
                "misses A -> B": f"{p.misses_a} -> {p.misses_b}",
                "newly missed / found": f"{p.mcnemar.b} / {p.mcnemar.c}",
                "McNemar p": f"{p.mcnemar.pvalue:.3g}",
                f"change in misses per frame [{conf}]": _ci(m),
                "FPs A -> B": f"{p.false_positives_a} -> {p.false_positives_b}",
                f"change in FPs per frame [{conf}]": _ci(f),
                "verdict": p.verdict})
        lines = [f"# {self.b} against {self.a}", ""]
        lines += [f"> **{run}: {note}** (compared with --allow-partial)\n"
                  for run, note in self.partial.items()]
        lines += [table_markdown(pd.DataFrame(rows)),
                 f"Regressed: B misses significantly more (exact McNemar p < {self.alpha:g}) "
                 f"or its {conf} paired bootstrap interval of the change in false positives "
                 f"per frame lies above 0 ({self.resamples} resamples over frames, seed "
                 f"{self.seed}). Improved: the same on the other side, with nothing worse.",
                 ""]
        for p in self.pairs:
            ra, rb = p.miss_rate_a, p.miss_rate_b
            fa, fb = p.false_positives_per_frame_a, p.false_positives_per_frame_b
            lines += [f"## {p.b} against {p.a}: {p.verdict}", "",
                      f"- miss rate A {ra['rate']:.3f} [{ra['low']:.3f}, {ra['high']:.3f}], "
                      f"B {rb['rate']:.3f} [{rb['low']:.3f}, {rb['high']:.3f}] (Wilson, {conf})",
                      f"- false positives per frame A {_ci(fa, sign='')}, B "
                      f"{_ci(fb, sign='')} (bootstrap, {conf})",
                      ""]
            if p.newly_missed:
                lines += ["Objects B newly misses:", "",
                          table_markdown(pd.DataFrame([
                              {"scene": r["scene"], "object": str(r["object_id"]),
                               "range m": f"{r['range_m']:.1f}",
                               "yaw deg": f"{r['yaw_deg']:.0f}"} for r in p.newly_missed]))]
            else:
                lines += ["B misses no object that A finds.", ""]
        return "\n".join(lines)


def _ci(ci: BootstrapInterval, *, sign: str = "+") -> str:
    f = f"{sign}.3f"
    return f"{ci.estimate:{f}} [{ci.low:{f}}, {ci.high:{f}}]"


def _pairs(ra: RunRef, rb: RunRef, a: RunTables, b: RunTables) -> list[tuple[str, str]]:
    if ra.method is not None or rb.method is not None:
        # a bare side takes the other side's method
        ma = ra.method if ra.method is not None else rb.method
        mb = rb.method if rb.method is not None else ra.method
        for m, ref, tables in ((ma, ra, a), (mb, rb, b)):
            if m not in tables.methods:
                raise ValueError(f"method {m!r} is not in run {str(ref.run)!r}; it has "
                                 f"{tables.methods}")
        return [(ma, mb)]
    common = [m for m in a.methods if m in set(b.methods)]
    if not common:
        raise ValueError(f"runs {str(ra.run)!r} and {str(rb.run)!r} have no method in "
                         f"common ({a.methods} and {b.methods})")
    return [(m, m) for m in common]


def compare(a: str, b: str, *, alpha: float = 0.05, resamples: int = RESAMPLES,
            seed: int = 0, allow_partial: bool = False) -> Comparison:
    """Compare B with A, where each is ``RUN`` or ``RUN:METHOD``.

    Parameters
    ----------
    a, b : str
        ``RUN:METHOD`` for one method; a bare ``RUN`` means the other side's method, or,
        when both are bare, every method present in both runs (in A's order).
    alpha, resamples, seed
        As in :func:`compare_methods`; checked before any run is read.
    allow_partial : bool
        Compare a run that did not finish (interrupted, tasks or methods failed); by
        default that is refused, since a verdict on part of the scenes is not the
        verdict on the run. The comparison then says which side is partial and why.

    Returns
    -------
    Comparison
        With ``to_markdown()``, ``to_dict()`` and ``exit_code`` (1 when B is significantly
        worse than A for any pair, else 0).

    Raises
    ------
    ValueError
        A one-line message when a method is unknown, the runs share no method, the two
        sides are not the same scenes, a table is damaged or disagrees with the others,
        or a run is partial (:class:`harness.runfolder.PartialRun`, unless
        ``allow_partial``); ``FileNotFoundError`` for a missing run or table.
    """
    from harness.stats import MAX_RESAMPLES

    alpha = positive(alpha, "alpha")
    if alpha >= 1:
        raise ValueError(f"`alpha` must be in (0, 1), got {alpha!r}")
    resamples = positive(resamples, "resamples", integer=True, maximum=MAX_RESAMPLES)
    seed = positive(seed, "seed", integer=True, allow_zero=True)
    if not isinstance(allow_partial, bool):
        raise TypeError(f"`allow_partial` must be a bool, got {allow_partial!r}")
    ra, rb = parse_ref(a), parse_ref(b)
    ta = load_run(ra.run)
    tb = ta if rb.run.resolve() == ra.run.resolve() else load_run(rb.run)
    for t in (ta, tb):
        require_complete(t, allow_partial=allow_partial, what="harness compare")
    partial = {str(t.path): t.status.note for t in (ta, tb) if not t.status.complete}
    pairs = tuple(
        compare_methods(ta.outcomes, ta.false_positives, tb.outcomes, tb.false_positives,
                        method_a=ma, method_b=mb, label_a=ra.label(ma), label_b=rb.label(mb),
                        alpha=alpha, resamples=resamples, seed=seed)
        for ma, mb in _pairs(ra, rb, ta, tb))
    return Comparison(str(a), str(b), float(alpha), int(resamples), int(seed), pairs, partial)


# --- a sheet of the newly missed objects --------------------------------------------------

Loader = Callable[[str, int], tuple[NDArray, list[dict]]]


def missed_sheet(missed: MethodComparison | Iterable[Mapping], load: Loader, *,
                 tile: int = 160, columns: int = 4, margin: float = 0.6,
                 min_half_px: int = 24) -> NDArray[np.uint8]:
    """A grid of crops (BGR, uint8) around the objects B newly misses.

    Parameters
    ----------
    missed : MethodComparison or iterable of dict
        A comparison (its ``newly_missed``) or rows with ``scene_hash``, ``seed``,
        ``object_id`` and optionally ``scene`` and ``range_m``.
    load : callable
        ``load(scene_hash, seed) -> (left, records)``: the frame's left image, (H, W)
        float in [0, 1], and its object records, dicts with ``"id"`` and ``"axis_px"``
        ``[[u0, v0], [u1, v1]]``. ``seed`` is the ``seed`` column of outcomes.csv (the
        experiment seed); each frame is loaded once.
    tile : int, optional
        Side of each square tile, pixels.
    columns : int, optional
        Tiles per row.
    margin : float, optional
        Half the crop side, as a fraction of the projected axis length (at least
        ``min_half_px``).
    min_half_px : int, optional
        Smallest half side of a crop, pixels.

    Returns
    -------
    (rows * tile, columns * tile, 3) ndarray of uint8
        Each tile the gamma-encoded crop, scaled to ``tile`` x ``tile``, with the object's
        axis drawn in red and a label (scene, object, range); ``(1, 1, 3)`` zeros when no
        object was newly missed (as ``reports.sheets.contact_sheet`` for no frames). Write
        it with ``cv2.imencode(".png", sheet)``.

    Notes
    -----
    ``reports.sheets.contact_sheet`` lays out whole frames with their depth and edge maps;
    a crop has neither, so the tiles are laid out here.
    """
    rows = list(missed.newly_missed if isinstance(missed, MethodComparison) else missed)
    tile = positive(tile, "tile", integer=True)
    columns = positive(columns, "columns", integer=True)
    margin = positive(margin, "margin")
    min_half_px = positive(min_half_px, "min_half_px", integer=True)
    if not rows:
        return np.zeros((1, 1, 3), np.uint8)
    frames: dict[tuple[str, int], tuple[NDArray, dict[str, dict]]] = {}
    tiles = []
    for r in rows:
        key = (str(r["scene_hash"]), int(r["seed"]))
        if key not in frames:
            left, records = load(*key)
            left = np.asarray(left, dtype=np.float32)
            if left.ndim != 2 or left.size == 0:
                raise ValueError(f"the loader's left image of scene {key[0]} must be a "
                                 f"non-empty (H, W) array, got shape {left.shape}")
            frames[key] = (left, {str(rec["id"]): rec for rec in records})
        left, by_id = frames[key]
        rec = by_id.get(str(r["object_id"]))
        if rec is None or "axis_px" not in rec:
            raise ValueError(f"object {r['object_id']!r} has no record with 'axis_px' in "
                             f"scene {r.get('scene', key[0])!r}")
        tiles.append(_crop_tile(left, np.asarray(rec["axis_px"], float), r, tile=tile,
                                margin=margin, min_half=min_half_px))
    while len(tiles) % columns:
        tiles.append(np.zeros_like(tiles[0]))
    grid = [np.concatenate(tiles[i:i + columns], axis=1) for i in range(0, len(tiles), columns)]
    return np.concatenate(grid, axis=0)


def _crop_tile(left: NDArray, axis: NDArray, row: Mapping, *, tile: int, margin: float,
               min_half: int) -> NDArray[np.uint8]:
    if axis.shape != (2, 2) or not np.isfinite(axis).all():
        raise ValueError(f"`axis_px` of object {row['object_id']!r} must be [[u0, v0], "
                         f"[u1, v1]], got {axis.tolist()}")
    centre = axis.mean(axis=0)
    half = max(float(min_half), margin * float(np.hypot(*(axis[1] - axis[0]))))
    h = math.ceil(half)
    u, v = (round(float(c)) for c in centre)
    # pad so that crops at the border keep the object centred
    padded = cv2.copyMakeBorder(left, h, h, h, h, cv2.BORDER_CONSTANT, value=0.0)
    crop = padded[v:v + 2 * h + 1, u:u + 2 * h + 1]
    grey = (np.clip(crop, 0, 1) ** (1 / 2.2) * 255).astype(np.uint8)  # linear -> display
    out = cv2.resize(cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), (tile, tile),
                     interpolation=cv2.INTER_AREA if 2 * h + 1 > tile else cv2.INTER_LINEAR)
    scale = tile / (2 * h + 1)
    origin = np.array([u - h, v - h], float)
    ends = [tuple(round(float(x)) for x in (p - origin) * scale) for p in axis]
    cv2.line(out, ends[0], ends[1], (0, 0, 255), 1, cv2.LINE_AA)
    label = f"{row.get('scene', row['scene_hash'])} #{row['object_id']}"
    if row.get("range_m") is not None:
        label += f" {float(row['range_m']):.1f} m"
    cv2.putText(out, label, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 255, 255), 1,
                cv2.LINE_AA)
    return out
