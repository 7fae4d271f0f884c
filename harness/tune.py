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

**One criterion for every method, at one false-positive budget**: each method's point is
the one with the fewest false negatives, summed over all frames of the given seeds, among
those whose false positives are within ``fp_budget`` per frame (the grid file's; 0.6 by
default, the middle of the paper's 0.3-0.9); ties go to fewer false positives, then to the
earlier grid point (file order). A method with no point within the budget takes its
fewest false positives, flagged. For each cue point, each ``sigma`` method (every constant
scale, ``variable``, ``lindeberg``) gets its best threshold rule of the whole grid;
``variable`` also gets the best ``size_fraction`` (the others take the one it chose: with
``bank = "cover"`` the bank, and so ``lindeberg``, follow it). The cue point is the one
with the fewest summed misses over the methods. Pooled methods (``union``, the paper's
"all") are not tuned: they pool their members' tuned outputs. Plug-in detectors take
their own thresholds: they get the cue search only.

**No blind choices**: reporting nothing misses every object with no false positive, so it
is always within budget; a method whose chosen point misses every object is no better,
and :class:`TuneFailed` says so. **No choices on an edge**: when a chosen value is the
first or last of its list (a threshold, quantile, low ratio, ``size_fraction`` or numeric
cue), the grid is extended by one step past it (:func:`extend_grid`) and the search run
again, up to :data:`MAX_ROUNDS` times; only the new points are computed (``extend =
false`` in the grid file turns this off, for a quick look).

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
import sys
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
from rangescale.ordnance import Cues, find_ordnance, regions_of
from rangescale.segments import extract_segments, merge_collinear

#: The development seeds, the only ones tuning may see.
DEV_SEEDS = range(1000, 2000)
#: The criterion, as recorded in ``choice.json``.
CRITERION = ("the fewest false_negatives, summed over every frame of the seeds, among the "
             "points whose false_positives are within the grid's fp_budget per frame; ties: "
             "fewer false_positives, then the earlier grid point")
#: Most rounds of extending a grid whose choice lies on its edge.
MAX_ROUNDS = 8
#: Cue keys a grid may search (the tolerances of :class:`rangescale.ordnance.Cues`).
CUE_KEYS = tuple(f.name for f in dataclasses.fields(Cues)
                 if f.name not in ("length", "diameter"))


# --- the grid -----------------------------------------------------------------------------

Pos = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class _GridFile(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    fp_budget: Pos = 0.6
    extend: bool = True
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
    fp_budget: float = 0.6
    extend: bool = True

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
        out: dict[str, Any] = {"fp_budget": self.fp_budget, "extend": self.extend}
        out.update({k: list(v) for k in ("size_fraction", "high_quantile", "high_threshold",
                                          "low_ratio") if (v := getattr(self, k)) is not None})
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
                tup(model.low_ratio), tuple(cues), float(model.fp_budget), model.extend)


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
    pipeline of each ``size_fraction`` of the grid, the rules and the cue points, and the
    counts already known for this frame (:func:`point_key` -> ``[fn, fp]``)."""

    experiment: Experiment
    spec: Any
    cache_root: str
    configs: tuple[tuple[float, PipelineConfig], ...]
    rules: tuple[Thresholds, ...]
    cues: tuple[Cues, ...]
    known: Mapping[str, list[int]] = dataclasses.field(default_factory=dict)


def _short(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def point_key(detector: str, rule: Thresholds | None, cues: Cues) -> str:
    """The key of one grid point's counts on a frame: the detector call (its
    :func:`detector_key`), the threshold rule and the cues. Points keep their counts
    across grids, so that extending a grid computes only the new points."""
    return f"{_short(detector)}|{rule.label() if rule else 'own'}|{_short(repr(cues))}"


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
    """The false negatives and false positives on one frame of every grid point (method,
    ``size_fraction``, rule, cues) not in ``job.known``.

    Returns ``{"scene_hash", "points": {point_key: [fn, fp]}}`` (the new points only).
    Each distinct detector call is filtered once, each rule re-thresholds it, each edge
    map is cut into segments once; only the recognizer runs per cue point.
    """
    from scenes import frame_cache

    exp = job.experiment
    cache = frame_cache(job.cache_root)
    frame = cache.get(job.spec)
    fx = frame.rig["fx"]
    base_cfg = job.configs[0][1]
    range_m, _ = frame_range(frame, base_cfg, frame_key=cache.key(job.spec),
                             cache_root=job.cache_root)
    points: dict[str, list[int]] = {}
    done: set[str] = set()
    for m in exp.methods:
        if m.union or m.edges or m.range:
            continue
        for _sf, cfg in job.configs:
            key = detector_key(m, cfg)
            if key in done:
                continue
            done.add(key)
            rules = job.rules if m.sigma is not None else (None,)
            todo = [(rule, cues) for rule in rules for cues in job.cues
                    if point_key(key, rule, cues) not in job.known]
            if todo:
                points.update(_counts(m, cfg, frame, range_m, fx, key, todo))
    return {"scene_hash": job.spec.content_hash(), "points": points}


def _counts(m: Method, cfg: PipelineConfig, frame, range_m, fx: float, key: str,
            todo: list[tuple[Thresholds | None, Cues]]) -> dict[str, list[int]]:
    """``point_key -> [fn, fp]`` of one detector call at the (rule, cues) points ``todo``
    (rule ``None``: a plug-in's own)."""
    res = run_method(_plain(m), dataclasses.replace(cfg, high_threshold=None), frame.left,
                     range_m, fx, need_gradients=True)
    suppressed = nonmax_suppression(res.gx, res.gy, res.magnitude)
    orientation = res.orientation
    out: dict[str, list[int]] = {}
    by_rule: dict[str, list[Cues]] = {}
    rules: dict[str, Thresholds | None] = {}
    for rule, cues in todo:
        label = rule.label() if rule else "own"
        by_rule.setdefault(label, []).append(cues)
        rules[label] = rule
    for label, cue_list in by_rule.items():
        rule = rules[label]
        edges = res.edges if rule is None else apply_thresholds(
            res, rule, suppressed=suppressed).edges
        seg = merge_collinear(extract_segments(edges, orientation, res.magnitude))
        regions = regions_of(edges)
        for cues in cue_list:
            cand = find_ordnance(edges, orientation, range_m, fx, magnitude=res.magnitude,
                                 cues=cues, segments=seg, regions=regions)
            s = score_frame(cand, frame.instance, frame.records, fx)
            out[point_key(key, rule, cues)] = [s.false_negatives, s.false_positives]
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
    """The option ``(fn, fp, payload)`` with the fewest false negatives, then the fewest
    false positives, then the first."""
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
    specs = []
    for s in seed_list:
        one = dataclasses.replace(exp, seeds=(s,)).scene_specs()
        specs += one[:frames] if frames is not None else one
    root = str(Path(cache_root) if cache_root is not None else cache_dir())
    # Each frame's counts are kept in OUT/frames/, point by point and keyed by the
    # config and the code (not the grid), so that a killed run resumes, a repeated one
    # computes nothing, and an extended grid computes only its new points.
    code = code_fingerprint()
    frame_key = hashlib.sha256(json.dumps(
        {"schema": FRAME_SCHEMA, "config": exp.config_hash, "code": code["digest"]},
        sort_keys=True).encode()).hexdigest()[:16]
    frames_dir = out / "frames"
    frames_dir.mkdir(parents=True, exist_ok=True)
    paths = [frames_dir / f"{spec.content_hash()}.json" for spec in specs]
    known: list[dict] = [(_read_frame(p, frame_key) or {}).get("points", {})
                         for p in paths]
    # Oracles take their twin's rule (write_experiment), not one of their own.
    tuned = [m for m in exp.methods if not m.union and not m.edges and not m.range]
    n_objects = sum(sum(o.kind == "ordnance" for o in spec.objects) for spec in specs)
    t0 = time.perf_counter()
    ran = 0
    history = []
    for _ in range(MAX_ROUNDS + 1):
        has_variable = any(m.sigma == "variable" for m in exp.methods)
        fractions = grid.size_fractions(exp) if has_variable else (exp.pipeline.size_fraction,)
        configs = _pipelines(exp, fractions)
        rules, cue_points = grid.rules(exp), grid.cue_points(exp)
        keys = {m.name: {repr(sf): detector_key(m, cfg) for sf, cfg in configs}
                for m in tuned}
        needed = {point_key(keys[m.name][repr(sf)], rule, cues)
                  for m in tuned for sf, _ in configs
                  for rule in (rules if m.sigma is not None else [None]) for cues in cue_points}
        todo = [i for i in range(len(specs)) if not needed <= known[i].keys()]
        jobs = [TuneJob(exp, specs[i], root, configs, tuple(rules), tuple(cue_points),
                        known[i]) for i in todo]
        failed = []
        gen = run_tasks(tune_frame, jobs, workers=workers, desc=f"tune {exp.name}",
                        quiet=quiet)
        try:
            for n, value, err in gen:
                i = todo[n]
                if err is not None:
                    failed.append(f"{specs[i].name}: {err.line()}")
                    continue
                known[i] = {**known[i], **value["points"]}
                atomic_write_text(paths[i], sealed_json({
                    "key": frame_key, "scene": specs[i].content_hash(),
                    "result": {"points": known[i]}}))
        finally:
            gen.close()
        ran += len(todo)
        if failed:
            raise TuneFailed(f"{len(failed)} of {len(specs)} frames failed (first: "
                             f"{failed[0]}); nothing was chosen; finished frames are kept")
        # Sum over frames: method -> size_fraction -> [rule][cue] -> (fn, fp).
        totals = {m.name: {repr(sf): np.array([[np.sum(
            [known[f][point_key(keys[m.name][repr(sf)], rule, cues)]
             for f in range(len(specs))], axis=0) for cues in cue_points]
            for rule in (rules if m.sigma is not None else [None])])
            for sf, _ in configs} for m in tuned}
        depends = {m.name: len(set(keys[m.name].values())) > 1 for m in tuned}
        table, choice = _choose(exp, tuned, totals, depends, configs, rules, cue_points, grid,
                                budget=grid.fp_budget * len(specs))
        wider = extend_grid(grid, choice) if grid.extend else None
        history.append({"grid": grid.to_dict(), "extended": wider[1] if wider else []})
        if wider is None:
            break
        if not quiet:  # a round that widens is minutes long: say why it runs
            print(f"round {len(history)}: choice on the grid's edge ({'; '.join(wider[1])}); "
                  "widened", file=sys.stderr)
        grid = wider[0]
    else:
        raise TuneFailed(f"the choice still lies on the grid's edge after {MAX_ROUNDS} "
                         f"extensions ({history[-1]['extended']}); widen the grid by hand")
    wall = time.perf_counter() - t0

    atomic_write_text(out / "grid.csv", pd.DataFrame(table).to_csv(index=False))
    atomic_write_text(out / "operating_points.csv",
                      operating_points(pd.DataFrame(table), len(specs)).to_csv())
    # The counts are kept either way (grid.csv shows why); a blind choice is none.
    _refuse_blindness(choice, n_objects, grid.fp_budget)
    record = {
        "experiment": exp.name, "experiment_source": str(experiment),
        "config_hash": exp.config_hash, "grid_file": str(grid_path), "grid": grid.to_dict(),
        "grid_rounds": history, "seeds": list(seed_list), "frames": len(specs),
        "objects": n_objects, "frames_per_seed": frames,
        "scenes": [s.name for s in specs], "criterion": CRITERION,
        "fp_budget_per_frame": grid.fp_budget, "choice": choice,
        "git_revision": code["git_revision"], "code_digest": code["digest"],
        "uncommitted_changes": code["uncommitted_changes"],
        "timings": {"wall_s": round(wall, 3), "frames_run": ran,
                    "frames_reused": len(specs) * len(history) - ran,
                    "grid_rows": len(table)},
    }
    if write is not None:
        path = write_experiment(experiment, record, write, record_path=out / "choice.json")
        record["written"] = {"path": str(path),
                             "config_hash": load_experiment(path).config_hash}
    atomic_write_text(out / "choice.json", json.dumps(record, indent=1, default=str) + "\n")
    return record


def _refuse_blindness(choice: dict, n_objects: int, fp_budget: float) -> None:
    """A choice no better than reporting nothing (which misses every object and has no
    false positive, so it is always within budget) is no choice: refuse it by name."""
    blind = [name for name, v in choice["methods"].items()
             if v["false_negatives"] >= n_objects]
    if blind:
        raise TuneFailed(f"method(s) {blind}: no point of the grid finds a single one of the "
                         f"{n_objects} objects within {fp_budget:g} false positives per "
                         "frame, so the criterion cannot tell them from reporting nothing; "
                         "widen the grid (lower thresholds) or raise fp_budget")


def _extend(values: tuple[float, ...], chosen: float, *, geometric: bool,
            lo: float = 0.0, hi: float = math.inf, hi_open: bool = False,
            ) -> tuple[float, ...] | None:
    """``values`` with one more value past the end ``chosen`` is at (the step of the two
    end values: their ratio when ``geometric``), or ``None`` when ``chosen`` is interior,
    the list has fewer than two values, or the next value would leave ``(lo, hi)``
    (``hi`` itself allowed unless ``hi_open``)."""
    v = sorted(values)
    if len(v) < 2 or chosen not in (v[0], v[-1]):
        return None
    if chosen == v[0]:
        new = v[0] * v[0] / v[1] if geometric else v[0] - (v[1] - v[0])
    else:
        new = v[-1] * v[-1] / v[-2] if geometric else v[-1] + (v[-1] - v[-2])
    new = round(new, 6)
    if not (new > lo and (new < hi or (new == hi and not hi_open))) or new in v:
        return None
    return tuple(sorted((*values, new)))


def extend_grid(grid: Grid, choice: dict) -> tuple[Grid, list[str]] | None:
    """A wider grid when a chosen value lies on the edge of its list, and what was
    widened; ``None`` when every choice is interior (or on a bound of its parameter).

    Widened: the absolute high thresholds (geometric steps), the quantiles (into (0, 1)),
    the low ratios (into (0, 1]), ``size_fraction`` (geometric) and the numeric cue
    tolerances (arithmetic, positive); a pair such as ``width_tolerance`` is not.
    """
    changes: dict[str, Any] = {}
    said = []
    for name, v in choice["methods"].items():
        rule = v["rule"]
        for key, kw in (("high_threshold", {"geometric": True}),
                        ("high_quantile", {"geometric": False, "hi": 1.0, "hi_open": True}),
                        ("low_ratio", {"geometric": False, "hi": 1.0})):
            have = changes.get(key, getattr(grid, key))
            if key in rule and have is not None:
                wider = _extend(have, rule[key], **kw)
                if wider is not None:
                    changes[key] = wider
                    said.append(f"{key} for {name} at {rule[key]:g}")
    if grid.size_fraction is not None:
        wider = _extend(grid.size_fraction, choice["size_fraction"], geometric=True)
        if wider is not None:
            changes["size_fraction"] = wider
            said.append(f"size_fraction at {choice['size_fraction']:g}")
    cues = []
    for key, values in grid.cues:
        chosen = choice["cues"].get(key)
        wider = None
        if isinstance(chosen, int | float) and all(isinstance(x, int | float) for x in values):
            hi = 90.0 if key == "angle_tolerance_deg" else math.inf
            wider = _extend(values, chosen, geometric=False, hi=hi)
        if wider is not None:
            said.append(f"cues.{key} at {chosen:g}")
        cues.append((key, wider or values))
    if not said:
        return None
    return dataclasses.replace(grid, cues=tuple(cues), **changes), said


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
FRAME_SCHEMA = 2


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


def _choose(exp, tuned, totals, depends, configs, rules, cue_points, grid, *, budget):
    """The grid table and the choice (see the module docstring for the rule); ``budget``
    is the false positives allowed over all the frames."""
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
                                  "false_positives": fp, "within_budget": fp <= budget})

    def best_rule(name: str, sf: float, ci: int, rs) -> tuple[int, int, int, bool]:
        """The fewest misses within the budget; if no rule is within it, the fewest
        false positives (flagged)."""
        arr = totals[name][repr(sf)]
        counts = [(int(arr[ri][ci][0]), int(arr[ri][ci][1]), ri) for ri in range(len(rs))]
        within = [c for c in counts if c[1] <= budget]
        if within:
            return (*_best(within), True)
        fn, fp, ri = min(counts, key=lambda c: (c[1], c[0]))
        return fn, fp, ri, False

    per_cue = []
    for ci in range(len(cue_points)):
        variables = [m for m in tuned if m.sigma == "variable"]
        if variables:
            # size_fraction by the variable methods' summed misses at their best rules.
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
            fn, fp, ri, ok = best_rule(m.name, sf, ci, rs)
            methods[m.name] = {"rule": _rule_dict(rs[ri]), "rule_label": (
                rs[ri].label() if rs[ri] else "own"), "false_negatives": fn,
                "false_positives": fp, "within_budget": ok}
        total_fn = sum(v["false_negatives"] for v in methods.values())
        total_fp = sum(v["false_positives"] for v in methods.values())
        per_cue.append((total_fn, total_fp, {"cue_point": ci, "size_fraction": sf,
                                             "methods": methods}))
    total_fn, total_fp, best = _best(per_cue)
    cues = cue_points[best["cue_point"]]
    return table, {"cues": {k: list(v) if isinstance(v := getattr(cues, k), tuple) else v
                            for k in cue_keys},
                   "size_fraction": best["size_fraction"], "cue_point": best["cue_point"],
                   "methods": best["methods"], "summed_false_negatives": total_fn,
                   "summed_false_positives": total_fp,
                   "summed_false_negatives_per_cue_point": [p[0] for p in per_cue]}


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
        name = m["name"]
        if m.get("range") == "truth":  # an oracle: its twin's rule, on the true range
            twin = next((t["name"] for t in data["methods"] if t.get("range") is None
                         and t.get("sigma") == m.get("sigma") and "sigma" in m), None)
            name = twin or name
        m.update(choice["methods"].get(name, {}).get("rule", {}))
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
