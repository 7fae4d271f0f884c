"""``harness tune``: the scripted grid search that chooses ``size_fraction``, the threshold
rules and the cue tolerances of an experiment, on development seeds only.

What is searched (a grid file, :func:`load_grid`)::

    size_fraction = [0.15, 0.25, 0.35]      # K = fx * size_fraction * D: `variable` only
    high_quantile = [0.6, 0.7, 0.8]         # adaptive rules: the frame's quantile ...
    high_threshold = [0.01, 0.02]           # ... or absolute ones on sigma * |grad|
    low_ratio = [0.3, 0.4]                  # low = low_ratio * high, for every high rule
    [cues]                                  # recognizer tolerances, shared by all methods
    width_tolerance = [[0.5, 1.5], [0.6, 1.4]]
    angle_tolerance_deg = [10.0, 12.0]

A missing key keeps the experiment's value. The threshold rules are every high rule
(quantiles first, then absolute values, in file order) with every ``low_ratio``.

**One criterion for every method**: ``c = false negatives + false positives`` summed over
all frames of the given seeds; ties go to fewer false negatives, then to the earlier grid
point (file order). **The same budget for every method**: for each cue point, each
``sigma`` method (every constant scale, ``variable``, ``lindeberg``) gets the best threshold
rule of the whole grid; ``variable`` also gets the best ``size_fraction`` (the others take
the one it chose: with ``bank = "cover"`` the bank, and so ``lindeberg``, follow it). The
cue point is the one whose summed criterion over the methods is least. Pooled methods
(``union``, the paper's "all") are not tuned: they pool their members' tuned outputs.
Plug-in detectors take their own thresholds: they get the cue search only.

**Development seeds only**: any seed outside :data:`DEV_SEEDS` (1000-1999) is refused;
the evaluation seeds (0-99) are never seen by tuning.

**Nothing computed twice**: frames and stereo range come from the caches through
:func:`harness.pipeline.frame_range`; per frame, each distinct detector call (a constant
scale does not depend on ``size_fraction``) is filtered once by
:func:`harness.pipeline.run_method`, each threshold rule re-thresholds that one result
(:func:`harness.pipeline.apply_thresholds`), each edge map is cut into segments once, and
only the recognizer runs per cue point. Frames run in parallel through
:func:`harness.executor.run_tasks`.

Writes ``OUT/grid.csv`` (every point and method: false negatives, false positives,
criterion), ``OUT/operating_points.csv`` (each method's fewest misses within budgets of
false positives per frame, :func:`operating_points`), ``OUT/choice.json`` (the choice,
seeds, grid, git revision, code digest) and,
on request, an experiment file with the chosen values (:func:`write_experiment`).
``OUT/frames/`` keeps each finished frame's counts (keyed by the config, grid and code),
so that an interrupted run resumes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
import time
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from harness.config import (
    Experiment,
    load_experiment,
    parse_seeds,
    read_experiment_dict,
    read_toml,
    resolve_bank,
)
from harness.pipeline import (
    Method,
    PipelineConfig,
    Thresholds,
    apply_thresholds,
    frame_range,
    method_call,
    run_method,
)
from harness.scoring import score_frame
from rangescale._validate import positive
from rangescale.edges import nonmax_suppression
from rangescale.ordnance import Cues, find_ordnance
from rangescale.segments import extract_segments, merge_collinear

#: The development seeds, the only ones tuning may see.
DEV_SEEDS = range(1000, 2000)
#: The criterion, as recorded in ``choice.json``.
CRITERION = ("false_negatives + false_positives, summed over every frame of the seeds; "
             "ties: fewer false_negatives, then the earlier grid point")
#: Cue keys a grid may search (the tolerances of :class:`rangescale.ordnance.Cues`).
CUE_KEYS = tuple(f.name for f in dataclasses.fields(Cues)
                 if f.name not in ("length", "diameter"))


# --- the grid -----------------------------------------------------------------------------

Pos = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class _GridFile(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    size_fraction: list[Pos] | None = None
    high_quantile: list[Annotated[float, Field(gt=0, lt=1)]] | None = None
    high_threshold: list[Pos] | None = None
    low_ratio: list[Annotated[float, Field(gt=0, le=1)]] | None = None
    cues: dict[str, list[Any]] | None = None

    @field_validator("size_fraction", "high_quantile", "high_threshold", "low_ratio", "cues")
    @classmethod
    def _not_empty(cls, v: Any) -> Any:
        if not v:
            raise ValueError(f"must list at least one value, got {v!r}")
        items = list(v) if isinstance(v, list) else list(v.values())
        if isinstance(v, list) and len(set(items)) != len(items):
            raise ValueError(f"lists a value twice, got {v!r}")
        return v


@dataclass(frozen=True)
class Grid:
    """The values searched. ``None``: the experiment's value. ``cues`` is a tuple of
    ``(key, values)`` in file order."""

    size_fraction: tuple[float, ...] | None = None
    high_quantile: tuple[float, ...] | None = None
    high_threshold: tuple[float, ...] | None = None
    low_ratio: tuple[float, ...] | None = None
    cues: tuple[tuple[str, tuple], ...] = ()

    def size_fractions(self, exp: Experiment) -> tuple[float, ...]:
        return self.size_fraction or (exp.pipeline.size_fraction,)

    def rules(self, exp: Experiment) -> list[Thresholds]:
        """Every high rule (quantiles, then absolute values) with every ``low_ratio``."""
        cfg = exp.pipeline
        lows = self.low_ratio or (cfg.low_ratio,)
        if self.high_quantile is None and self.high_threshold is None:
            highs = [(None, cfg.high_threshold) if cfg.high_threshold is not None
                     else (cfg.high_quantile, None)]
        else:
            highs = ([(q, None) for q in self.high_quantile or ()]
                     + [(None, t) for t in self.high_threshold or ()])
        return [Thresholds(q, t, low) for (q, t), low in itertools.product(highs, lows)]

    def cue_points(self, exp: Experiment) -> list[Cues]:
        """The product of the cue values, first key slowest."""
        base = exp.pipeline.cues
        keys = [k for k, _ in self.cues]
        return [dataclasses.replace(base, **dict(zip(keys, values, strict=True)))
                for values in itertools.product(*(v for _, v in self.cues))]

    def to_dict(self) -> dict:
        out = {k: list(v) for k in ("size_fraction", "high_quantile", "high_threshold",
                                     "low_ratio") if (v := getattr(self, k)) is not None}
        if self.cues:
            out["cues"] = {k: [list(x) if isinstance(x, tuple) else x for x in v]
                           for k, v in self.cues}
        return out


def load_grid(path: str | Path) -> Grid:
    """Read and validate a grid file (see the module docstring).

    Raises
    ------
    ValueError
        One line per problem, naming the key and the bad value: unknown keys, empty or
        repeated lists, values out of bounds (a cue value is checked by building the
        :class:`~rangescale.ordnance.Cues` it gives).
    """
    path = Path(path)
    data = read_toml(path, name=f"`--grid` {str(path)!r}")
    try:
        model = _GridFile.model_validate(data)
    except ValidationError as exc:
        lines = []
        for e in exc.errors():
            where = ".".join(map(str, e["loc"]))
            msg = e["msg"].replace("Value error, ", "").replace("Input should be", "must be")
            if e["type"] == "extra_forbidden":
                msg = f"unknown key; known keys: {sorted(_GridFile.model_fields)}"
            elif e["type"] != "value_error":
                msg += f", got {e['input']!r}"
            lines.append(f"{path}: {where}: {msg}")
        raise ValueError("\n".join(lines)) from None
    cues: list[tuple[str, tuple]] = []
    problems = []
    for key, values in (model.cues or {}).items():
        if key not in CUE_KEYS:
            problems.append(f"{path}: cues.{key}: unknown cue; tunable: {list(CUE_KEYS)}")
            continue
        if not values:
            problems.append(f"{path}: cues.{key}: must list at least one value, got []")
            continue
        vals = tuple(tuple(v) if isinstance(v, list) else v for v in values)
        for v in vals:
            try:
                Cues(1.0, 0.1, **{key: v})
            except (TypeError, ValueError) as exc:
                problems.append(f"{path}: cues.{key}: bad value {v!r} ({exc})".splitlines()[0])
        cues.append((key, vals))
    if problems:
        raise ValueError("\n".join(problems))
    def tup(v: list[float] | None) -> tuple[float, ...] | None:
        return None if v is None else tuple(float(x) for x in v)

    return Grid(tup(model.size_fraction), tup(model.high_quantile), tup(model.high_threshold),
                tup(model.low_ratio), tuple(cues))


def dev_seeds(text: str) -> tuple[int, ...]:
    """Seeds from ``--seeds`` text, refusing any outside :data:`DEV_SEEDS` in one line."""
    seeds = parse_seeds(text)
    bad = [s for s in seeds if s not in DEV_SEEDS]
    if bad:
        raise ValueError(f"`--seeds` must be development seeds {DEV_SEEDS.start}-"
                         f"{DEV_SEEDS.stop - 1} (evaluation seeds are never tuned on), got "
                         f"{bad[0]} in {text!r}")
    return seeds


# --- one frame ----------------------------------------------------------------------------

@dataclass(frozen=True)
class TuneJob:
    """One frame of a tuning run: the experiment, the frame, the cache's root, the
    pipeline of each ``size_fraction`` of the grid, the rules and the cue points."""

    experiment: Experiment
    spec: Any
    cache_root: str
    configs: tuple[tuple[float, PipelineConfig], ...]
    rules: tuple[Thresholds, ...]
    cues: tuple[Cues, ...]


def _plain(m: Method) -> Method:
    """The method without its own threshold rule: the grid supplies it."""
    return dataclasses.replace(m, high_quantile=None, high_threshold=None, low_ratio=None)


def detector_key(m: Method, cfg: PipelineConfig) -> str:
    """What a method's counts depend on: its detector and its keyword arguments; for a
    ``sigma`` method, whose threshold rule the grid supplies, the arguments other than the
    rule's. A constant ``sigma`` is filtered without the bank
    (:func:`rangescale.scale.bank_responses`), so it does not depend on the bank either.
    A plug-in's own arguments (thresholds included) all count."""
    fn, params = method_call(_plain(m), cfg)
    if m.sigma is not None:
        params = {k: v for k, v in params.items() if k not in ("high_quantile", "low_ratio")}
    if isinstance(m.sigma, float):
        params.pop("bank", None)
    name = f"{getattr(fn, '__module__', '')}.{getattr(fn, '__qualname__', repr(fn))}"
    return json.dumps({"fn": name, "params": params, "rules": m.sigma is not None},
                      sort_keys=True, default=repr)


def tune_frame(job: TuneJob) -> dict:
    """Every method's false negatives and false positives on one frame at every grid point.

    Returns ``{"scene_hash", "counts": {method: {str(size_fraction): [[[fn, fp] per cue]
    per rule]}}, "keys": {method: {str(size_fraction): detector key}}}``; a method that
    does not depend on ``size_fraction`` has the same key (and counts) for all of them.
    """
    from scenes import frame_cache

    exp = job.experiment
    cache = frame_cache(job.cache_root)
    frame = cache.get(job.spec)
    fx = frame.rig["fx"]
    base_cfg = job.configs[0][1]
    range_m, _ = frame_range(frame, base_cfg, frame_key=cache.key(job.spec),
                             cache_root=job.cache_root)
    memo: dict[str, list] = {}
    counts: dict[str, dict[str, list]] = {}
    keys: dict[str, dict[str, str]] = {}
    for m in exp.methods:
        if m.union:
            continue
        counts[m.name], keys[m.name] = {}, {}
        for sf, cfg in job.configs:
            key = detector_key(m, cfg)
            if key not in memo:
                memo[key] = _counts(m, cfg, frame, range_m, fx, job)
            counts[m.name][repr(sf)] = memo[key]
            keys[m.name][repr(sf)] = key
    return {"scene_hash": job.spec.content_hash(), "counts": counts, "keys": keys}


def _counts(m: Method, cfg: PipelineConfig, frame, range_m, fx: float, job: TuneJob) -> list:
    """``[rule][cue] -> [fn, fp]`` of one method (one rule, its own, for a plug-in)."""
    res = run_method(_plain(m), dataclasses.replace(cfg, high_threshold=None), frame.left,
                     range_m, fx, need_gradients=True)
    suppressed = nonmax_suppression(res.gx, res.gy, res.magnitude)
    orientation = res.orientation
    rules = job.rules if m.sigma is not None else (None,)
    out = []
    for rule in rules:
        edges = res.edges if rule is None else apply_thresholds(
            res, rule, suppressed=suppressed).edges
        seg = merge_collinear(extract_segments(edges, orientation, res.magnitude))
        row = []
        for cues in job.cues:
            cand = find_ordnance(edges, orientation, range_m, fx, magnitude=res.magnitude,
                                 cues=cues, segments=seg)
            s = score_frame(cand, frame.instance, frame.records, fx)
            row.append([s.false_negatives, s.false_positives])
        out.append(row)
    return out


# --- the search ---------------------------------------------------------------------------

def _pipelines(exp: Experiment, fractions: Sequence[float]) -> tuple:
    """The pipeline of each ``size_fraction``; with ``bank = "cover"`` its bank follows K."""
    bank = exp.raw.get("pipeline", {}).get("bank")
    cover = bank == "cover" or (isinstance(bank, Mapping) and bank.get("cover") not in
                                (None, False))
    out = []
    for sf in fractions:
        cfg = dataclasses.replace(exp.pipeline, size_fraction=sf)
        if cover:
            keys = {"cover": True} if bank == "cover" else dict(bank)
            cfg = dataclasses.replace(cfg, bank=resolve_bank(
                keys, family=exp.family, size_fraction=sf, diameter=exp.pipeline.cues.diameter))
        out.append((sf, cfg))
    return tuple(out)


def _best(options: list[tuple[int, int, Any]]) -> tuple[int, int, Any]:
    """The option ``(criterion, fn, payload)`` with the least criterion, then the fewest
    false negatives, then the first."""
    return min(options, key=lambda o: (o[0], o[1]))


def tune(experiment: str | Path, grid_path: str | Path, *, seeds: str, out: str | Path,
         frames: int | None = None, workers: int | None = None,
         cache_root: str | Path | None = None, quiet: bool = False,
         write: str | Path | None = None) -> dict:
    """Run the grid search and write ``OUT/grid.csv`` and ``OUT/choice.json`` (and, with
    ``write``, the tuned experiment file); return the choice record.

    Parameters
    ----------
    experiment : str or Path
        A shipped experiment's name or a ``.toml`` path (a recognition experiment).
    grid_path : str or Path
        The grid file (:func:`load_grid`).
    seeds : str
        Development seeds, ``"1000-1003"``; any seed outside 1000-1999 is refused.
    out : str or Path
        Folder of the record.
    frames : int, optional
        Only the first ``frames`` frames of each seed (a smoke run).
    workers, cache_root, quiet
        As for ``harness run``.
    write : str or Path, optional
        Also write the experiment with the chosen values there (:func:`write_experiment`).

    Raises
    ------
    ValueError
        For seeds outside 1000-1999, a bad grid or experiment, or a non-recognition
        experiment; :class:`TuneFailed` when a frame failed (nothing is chosen from a
        partial set of frames).
    """
    from harness.executor import run_tasks
    from scenes.fingerprint import code_fingerprint
    from scenes.store import atomic_write_text, cache_dir, sealed_json

    seed_list = dev_seeds(seeds)
    grid = load_grid(grid_path)
    exp = load_experiment(experiment, seeds=seed_list)
    if exp.kind != "recognition":
        raise ValueError(f"experiment {exp.name!r} is of kind {exp.kind!r}; `harness tune` "
                         "tunes recognition experiments")
    if frames is not None and (isinstance(frames, bool) or not isinstance(frames, int)
                               or frames < 1):
        raise ValueError(f"`--frames` must be an integer >= 1, got {frames!r}")
    out = Path(out)
    if not str(out).strip():
        raise ValueError("`--out` must name a folder, got an empty string")
    if out.exists() and not out.is_dir():
        raise ValueError(f"`--out` {str(out)!r} is an existing file, not a folder")
    has_variable = any(m.sigma == "variable" for m in exp.methods)
    fractions = grid.size_fractions(exp) if has_variable else (exp.pipeline.size_fraction,)
    configs = _pipelines(exp, fractions)
    rules, cue_points = grid.rules(exp), grid.cue_points(exp)
    specs = []
    for s in seed_list:
        one = dataclasses.replace(exp, seeds=(s,)).scene_specs()
        specs += one[:frames] if frames is not None else one
    root = str(Path(cache_root) if cache_root is not None else cache_dir())
    jobs = [TuneJob(exp, spec, root, configs, tuple(rules), tuple(cue_points))
            for spec in specs]
    # Each finished frame is kept in OUT/frames/, keyed by everything its counts depend
    # on, so a killed tuning run resumes and a repeated one computes nothing again.
    code = code_fingerprint()
    frame_key = hashlib.sha256(json.dumps(
        {"schema": FRAME_SCHEMA, "config": exp.config_hash, "code": code["digest"],
         "pipelines": [repr(c) for c in configs], "rules": [repr(r) for r in rules],
         "cues": [repr(c) for c in cue_points]}, sort_keys=True).encode()).hexdigest()[:16]
    frames_dir = out / "frames"
    frames_dir.mkdir(parents=True, exist_ok=True)
    paths = [frames_dir / f"{spec.content_hash()}.json" for spec in specs]
    results: list[dict | None] = [_read_frame(p, frame_key) for p in paths]
    todo = [i for i, r in enumerate(results) if r is None]
    t0 = time.perf_counter()
    failed = []
    gen = run_tasks(tune_frame, [jobs[i] for i in todo], workers=workers,
                    desc=f"tune {exp.name}", quiet=quiet)
    try:
        for n, value, err in gen:
            i = todo[n]
            if err is not None:
                failed.append(f"{specs[i].name}: {err.line()}")
            else:
                results[i] = value
                atomic_write_text(paths[i], sealed_json({
                    "key": frame_key, "scene": specs[i].content_hash(), "result": value}))
    finally:
        gen.close()
    if failed:
        raise TuneFailed(f"{len(failed)} of {len(jobs)} frames failed (first: {failed[0]}); "
                         "nothing was chosen; finished frames are kept")
    wall = time.perf_counter() - t0

    # Sum over frames: method -> size_fraction -> [rule][cue] -> (fn, fp).
    tuned = [m for m in exp.methods if not m.union]
    totals = {m.name: {repr(sf): np.sum([r["counts"][m.name][repr(sf)] for r in results],
                                        axis=0) for sf, _ in configs} for m in tuned}
    # Whether a method's detector call changes with size_fraction: a property of the
    # config alone (the keys hold no frame data), so the first frame tells.
    depends = {m.name: len({r["keys"][m.name][repr(sf)] for r in results[:1]
                            for sf, _ in configs}) > 1 for m in tuned}
    table, choice = _choose(exp, tuned, totals, depends, configs, rules, cue_points, grid)

    atomic_write_text(out / "grid.csv", pd.DataFrame(table).to_csv(index=False))
    atomic_write_text(out / "operating_points.csv",
                      operating_points(pd.DataFrame(table), len(specs)).to_csv())
    record = {
        "experiment": exp.name, "experiment_source": str(experiment),
        "config_hash": exp.config_hash, "grid_file": str(grid_path), "grid": grid.to_dict(),
        "seeds": list(seed_list), "frames": len(specs), "frames_per_seed": frames,
        "scenes": [s.name for s in specs], "criterion": CRITERION, "choice": choice,
        "git_revision": code["git_revision"], "code_digest": code["digest"],
        "uncommitted_changes": code["uncommitted_changes"],
        "timings": {"wall_s": round(wall, 3), "frames_run": len(todo),
                    "frames_reused": len(jobs) - len(todo), "grid_rows": len(table)},
    }
    if write is not None:
        path = write_experiment(experiment, record, write, record_path=out / "choice.json")
        record["written"] = {"path": str(path),
                             "config_hash": load_experiment(path).config_hash}
    atomic_write_text(out / "choice.json", json.dumps(record, indent=1, default=str) + "\n")
    return record


#: False positives per frame at which :func:`operating_points` reads the grid.
FP_BUDGETS = (0.25, 0.5, 1.0, 2.0, 4.0)


def operating_points(grid: pd.DataFrame, frames: int, budgets=FP_BUDGETS) -> pd.DataFrame:
    """The fewest misses each method reaches on the tuning frames within each budget of
    false positives per frame, over every point of the grid (``grid.csv``).

    The criterion picks one point per method; this reads the whole trade-off, so that a
    comparison does not hang on the criterion: a method better at every budget is better
    whatever the weight of a false positive against a miss.

    Parameters
    ----------
    grid : DataFrame
        ``grid.csv``: ``method``, ``false_negatives``, ``false_positives`` per point.
    frames : int
        The tuning frames the counts are summed over.
    budgets : sequence of float
        False positives per frame.

    Returns
    -------
    DataFrame
        Rows: methods, in the grid's order; columns ``fp<=B/frame``: the misses (NaN
        where no point is within the budget).

    Examples
    --------
    >>> g = pd.DataFrame({"method": ["a", "a", "b"], "false_negatives": [9, 4, 6],
    ...                   "false_positives": [0, 10, 2]})
    >>> operating_points(g, 4, budgets=(0.5, 4.0))  # doctest: +NORMALIZE_WHITESPACE
            fp<=0.5/frame  fp<=4/frame
    method
    a                 9.0          4.0
    b                 6.0          6.0
    """
    frames = positive(frames, "frames", integer=True)
    methods = list(dict.fromkeys(grid["method"]))
    out = pd.DataFrame(index=pd.Index(methods, name="method"))
    for b in budgets:
        within = grid[grid["false_positives"] <= b * frames]
        out[f"fp<={b:g}/frame"] = within.groupby("method")["false_negatives"].min().reindex(
            methods).astype(float)
    return out


class TuneFailed(RuntimeError):
    """Some frames failed; nothing was chosen. The message is one line."""


#: Version of the per-frame files in ``OUT/frames/``; others are computed again.
FRAME_SCHEMA = 1


def _read_frame(path: Path, key: str) -> dict | None:
    """A finished frame's counts, if its file exists, matches its checksum, was made with
    ``key`` and is the frame its name says (the spec's hash)."""
    from scenes.store import unseal

    try:
        data = unseal(json.loads(path.read_bytes()))
    except (OSError, ValueError):
        return None
    ok = data.get("key") == key and data.get("scene") == path.stem and isinstance(
        data.get("result"), dict)
    return data["result"] if ok else None


def _rule_dict(rule: Thresholds | None) -> dict:
    if rule is None:
        return {}
    high = ({"high_threshold": rule.high_threshold} if rule.absolute
            else {"high_quantile": rule.high_quantile})
    return {**high, "low_ratio": rule.low_ratio}


def _choose(exp, tuned, totals, depends, configs, rules, cue_points, grid):
    """The grid table and the choice (see the module docstring for the rule)."""
    cue_keys = [k for k, _ in grid.cues]
    table = []
    for ci, cues in enumerate(cue_points):
        cue_cols = {k: json.dumps(getattr(cues, k)) if isinstance(getattr(cues, k), tuple)
                    else getattr(cues, k) for k in cue_keys}
        for m in tuned:
            sfs = configs if depends[m.name] else configs[:1]
            rs = rules if m.sigma is not None else [None]
            for sf, _ in sfs:
                for ri, rule in enumerate(rs):
                    fn, fp = (int(x) for x in totals[m.name][repr(sf)][ri][ci])
                    table.append({"cue_point": ci, **cue_cols, "method": m.name,
                                  "size_fraction": sf if depends[m.name] else None,
                                  "rule": rule.label() if rule else "own",
                                  **{k: None for k in ("high_quantile", "high_threshold",
                                                       "low_ratio")},
                                  **_rule_dict(rule), "false_negatives": fn,
                                  "false_positives": fp, "criterion": fn + fp})

    def best_rule(name: str, sf: float, ci: int, rs) -> tuple[int, int, int]:
        arr = totals[name][repr(sf)]
        return _best([(int(arr[ri][ci].sum()), int(arr[ri][ci][0]), ri)
                      for ri in range(len(rs))])

    per_cue = []
    for ci in range(len(cue_points)):
        variables = [m for m in tuned if m.sigma == "variable"]
        if variables:
            # size_fraction by the variable methods' summed criterion at their best rules.
            options = []
            for si, (sf, _) in enumerate(configs):
                picks = [best_rule(m.name, sf, ci, rules) for m in variables]
                options.append((sum(p[0] for p in picks), sum(p[1] for p in picks), si))
            sf = configs[_best(options)[2]][0]
        else:
            sf = configs[0][0]
        methods = {}
        for m in tuned:
            rs = rules if m.sigma is not None else [None]
            c, fn, ri = best_rule(m.name, sf, ci, rs)
            methods[m.name] = {"rule": _rule_dict(rs[ri]), "rule_label": (
                rs[ri].label() if rs[ri] else "own"), "false_negatives": fn,
                "false_positives": c - fn, "criterion": c}
        total = sum(v["criterion"] for v in methods.values())
        total_fn = sum(v["false_negatives"] for v in methods.values())
        per_cue.append((total, total_fn, {"cue_point": ci, "size_fraction": sf,
                                          "methods": methods}))
    total, total_fn, best = _best(per_cue)
    cues = cue_points[best["cue_point"]]
    return table, {"cues": {k: list(v) if isinstance(v := getattr(cues, k), tuple) else v
                            for k in cue_keys},
                   "size_fraction": best["size_fraction"], "cue_point": best["cue_point"],
                   "methods": best["methods"], "summed_criterion": total,
                   "summed_false_negatives": total_fn,
                   "summed_criterion_per_cue_point": [p[0] for p in per_cue]}


# --- the tuned experiment file ------------------------------------------------------------

def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"cannot write the non-finite number {v!r} to TOML")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(map(_toml_value, v)) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def dumps_toml(data: Mapping[str, Any]) -> str:
    """An experiment table as TOML: top-level scalars, then one ``[table]`` per table
    (nested tables inline) and one ``[[array]]`` entry per table of an array."""
    def is_tables(v: Any) -> bool:
        return isinstance(v, list | tuple) and bool(v) and all(isinstance(x, Mapping)
                                                                for x in v)

    lines = [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in data.items()
             if not isinstance(v, Mapping) and not is_tables(v)]
    for k, v in data.items():
        if isinstance(v, Mapping):
            lines += ["", f"[{_toml_key(k)}]"] + [f"{_toml_key(a)} = {_toml_value(b)}"
                                                  for a, b in v.items()]
        elif is_tables(v):
            for row in v:
                lines += ["", f"[[{_toml_key(k)}]]"] + [f"{_toml_key(a)} = {_toml_value(b)}"
                                                        for a, b in row.items()]
    return "\n".join(lines) + "\n"


def write_experiment(experiment: str | Path, record: Mapping[str, Any], path: str | Path, *,
                     record_path: str | Path) -> Path:
    """Write the experiment with the tuned values: ``[pipeline].size_fraction``, the
    chosen ``[cues]`` and each method's threshold rule, with a comment pointing at the
    record. The file stands alone (includes resolved); its ``name`` is the file's stem
    when that is a valid experiment name. It is loaded back before returning, so a file
    that would not load is never left behind.
    """
    from harness.config import experiment_from_dict
    from scenes.store import atomic_write_text

    path = Path(path)
    if path.suffix != ".toml":
        raise ValueError(f"`--write` must name a .toml file, got {str(path)!r}")
    data = json.loads(json.dumps(read_experiment_dict(experiment)))  # a deep, plain copy
    choice = record["choice"]
    if re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", path.stem) and ".." not in path.stem:
        data["name"] = path.stem
    data.setdefault("pipeline", {})["size_fraction"] = choice["size_fraction"]
    data["cues"].update(choice["cues"])
    for m in data["methods"]:
        for k in ("high_quantile", "high_threshold", "low_ratio"):
            m.pop(k, None)
        m.update(choice["methods"].get(m["name"], {}).get("rule", {}))
    seeds = record["seeds"]
    label = f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    head = (f"# Tuned by `harness tune` on development seeds {label} ({record['frames']} "
            f"frames; git {record['git_revision'][:12]}, code {record['code_digest']}).\n"
            f"# The record (grid, criterion, every point's counts): {record_path}\n"
            f"# Chosen: size_fraction, [cues] {sorted(choice['cues'])}, and each method's "
            "threshold rule.\n")
    text = head + dumps_toml(data)
    experiment_from_dict(tomllib.loads(text), source=str(path))  # it must load
    atomic_write_text(path, text)
    return path


__all__ = ["CRITERION", "DEV_SEEDS", "Grid", "TuneFailed", "dev_seeds", "load_grid", "tune",
           "tune_frame", "write_experiment"]
