"""Experiments declared in TOML files (read with ``tomllib``), validated completely at load.

A file may ``include`` another and override some of its keys: tables merge key by key,
everything else (arrays such as ``[[methods]]`` too) replaces. Shipped experiments live in
``harness/experiments/``. The tables of an experiment:

``[scenes]``      family (or families), count (or counts), seed (or seeds), and the
                  clutter level (or levels) passed to the family as ``clutter=``; or
                  ``source = "files"`` and ``dir``, a folder of real rectified pairs
                  (Middlebury 2014 or KITTI 2015 layout; edge and corner kinds only,
                  without ground truth: family, count and clutter are then unused)
``[pipeline]``    range source (``"stereo"``, ``"truth"``, or ``"disparity-files"``:
                  an outside matcher's files in ``disparity_dir``, computed on the set
                  ``harness export`` wrote to ``export_dir``), hole filling, stereo
                  matcher, the default threshold rule
                  (``high_quantile`` or the absolute ``high_threshold``, ``low_ratio``),
                  scale bank (explicit, or ``"cover"``: see :func:`resolve_bank`)
``[cues]``        the sought body (length and diameter, always given) and the recognizer's
                  tolerances
``[[methods]]``   one row of the results each: ``sigma``, ``union``, ``baseline`` or a
                  plug-in ``detector``; a ``sigma`` method may override the threshold
                  rule (``high_quantile`` or ``high_threshold``, ``low_ratio``)
``[metrics]``     only metric directions, ``name = "lower"`` or ``"higher"``
``[evaluation]``  the evaluation's parameters (:class:`Evaluation`)

Why pydantic rather than hand-written checks: an experiment is a nested document (tables,
inline tables, arrays of tables) of some fifty keys, and hand-written checks grow one
``if`` per key, stop at the first error, and ignore misspelt keys unless every table lists
its keys a second time. The pydantic models below state the schema once, as types with
bounds; one pass reports *every* error with its location; strict mode refuses the silent
coercions (``"128"`` or ``2.7`` for an integer, ``1`` for a boolean) that ``int(x)`` lets
through; ``extra="forbid"`` catches unknown keys, and the model's own field list gives the
"did you mean". The models are only the schema and hold no defaults of their own: what the
pipeline receives are the plain frozen dataclasses (:class:`~harness.pipeline.PipelineConfig`,
:class:`~harness.pipeline.Method`, :class:`~rangescale.ScaleBank`,
:class:`~rangescale.ordnance.Cues`, :class:`Evaluation`), built from the keys the file gives,
so each default is defined once, in its dataclass.

Paths are confined (issue 13): an experiment's ``name`` is a plain identifier, so that its
run folder ``runs/NAME-sSEED`` stays inside ``runs/``; an ``include`` resolves inside the
including file's folder or to a shipped experiment by name, never to an absolute path or
through ``..``. Only the experiment given on the command line may be any path. The
folders of ``[scenes] dir``, ``[pipeline] disparity_dir`` and ``export_dir`` are data,
not experiments: any path, relative to the working folder, resolved when loaded.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import inspect
import itertools
import json
import re
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from harness.pipeline import Method, PipelineConfig, cover_bank
from rangescale import FILL_METHODS, ScaleBank
from rangescale._validate import positive
from rangescale.baselines import BASELINES
from rangescale.holes import HOLE_MODELS
from rangescale.ordnance import Cues
from scenes.families import FAMILIES, MAX_COUNT, MAX_SEED, TABLE1_RANGES
from scenes.spec import RenderSpec

EXPERIMENTS_DIR = Path(__file__).parent / "experiments"
Kind = Literal["recognition", "edges", "corners", "salience", "holes"]
KINDS: tuple[str, ...] = get_args(Kind)
#: The kinds that run on real pairs (``[scenes] source = "files"``): no ground truth.
FILE_KINDS = ("edges", "corners")
#: The ``family`` of an experiment whose pairs are files.
FILES_FAMILY = "files"

#: Range bands (metres, band edges) of each experiment kind when ``[evaluation]`` gives
#: none: the frames' span of ranges cut where the paper's figures cut it.
RANGE_BANDS: dict[str, tuple[float, ...]] = {
    "recognition": (4.0, 10.0, 15.0, 20.0, 25.0, 30.0),
    "edges": (2.0, 4.0, 6.0, 10.0, 16.0, 40.0),
    "corners": (3.0, 5.0, 8.0, 12.0, 18.0, 27.0, 40.0),
    "salience": (4.0, 8.0, 15.0, 30.0),
    "holes": (4.0, 10.0, 15.0, 20.0, 25.0, 30.0),
}

#: Range interval (metres) of the sought objects of each scene family that declares one:
#: what ``bank = "cover"`` covers (:func:`resolve_bank`).
OBJECT_RANGES: dict[str, tuple[float, float]] = {"table1": TABLE1_RANGES}
#: The suffix of grid files (``harness tune``), which share the experiments' folder but
#: are not experiments.
GRID_SUFFIX = ".grid.toml"

#: The stereo matcher of ``[pipeline].matcher`` when none is named.
DEFAULT_MATCHER = "rangescale"
#: Keys renamed in ``[evaluation]`` (formerly in ``[metrics]``): old -> new.
RENAMED_EVALUATION_KEYS = {"matcher": "matcher_holes"}

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*", re.ASCII)
#: A method's name: it heads table rows (Markdown, LaTeX, CSV, HTML) and names figure
#: files, so it is a plain label: up to 64 letters, digits, '_', '.', '+' and '-',
#: starting with a letter or digit (no '|', newline, markup, path or formula).
METHOD_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}", re.ASCII)
_IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
_PLUGIN = re.compile(rf"{_IDENT}(\.{_IDENT})*:{_IDENT}(\.{_IDENT})*", re.ASCII)
_SEED_ITEM = re.compile(r"([0-9]+)(?:\s*-\s*([0-9]+))?", re.ASCII)

#: Documented bounds, refused at load before anything is rendered or written: seeds per
#: run, frames per run (seeds x counts x clutter levels), the stereo search (a disparity
#: range must also be narrower than the frames) and its window.
MAX_SEEDS = 10_000
MAX_FRAMES = 50_000
MAX_DISPARITY = 1024
MAX_STEREO_WINDOW = 63
#: The metrics ``[metrics]`` may give a direction for, per experiment kind: the columns
#: (or summary figures) that kind's run has.
METRICS: dict[str, tuple[str, ...]] = {
    "recognition": ("false_negatives", "false_positives", "true_positives", "candidates"),
    "edges": ("precision", "recall", "f", "pratt", "ods", "ois", "ap"),
    "corners": ("corners", "flatness_sd_log"),
    "salience": ("average_precision",),
    "holes": ("edge_f", "false_negatives", "false_positives", "range_rel_error",
              "scale_log2_error"),
}


# --- immutable containers -----------------------------------------------------------------

class FrozenDict(dict):
    """A read-only ``dict`` that pickles and serialises to JSON like a dict.

    (``types.MappingProxyType`` is read-only too but cannot be pickled, and an Experiment
    travels to worker processes.)
    """

    def _readonly(self, *args: Any, **kwargs: Any):
        raise TypeError("an experiment's tables are read-only; build a new experiment")

    __setitem__ = __delitem__ = __ior__ = _readonly
    clear = pop = popitem = setdefault = update = _readonly

    def __reduce__(self):
        return (FrozenDict, (dict(self),))

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(frozenset(self.items()))


def _freeze(value: Any) -> Any:
    """``value`` with every dict made a :class:`FrozenDict` and every list a tuple."""
    if isinstance(value, Mapping):
        return FrozenDict({k: _freeze(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    """The inverse of :func:`_freeze` (dicts and lists), for validation in strict mode."""
    if isinstance(value, Mapping):
        return {k: _thaw(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_thaw(v) for v in value]
    return value


# --- value checks shared by the schema ----------------------------------------------------

def _choice(value: str, choices: Iterable[str], what: str, *, plugin: bool = False) -> str:
    """``value`` if it is one of ``choices`` (or, with ``plugin``, a ``module:callable``
    string), else a ValueError with a "did you mean"."""
    choices = sorted(choices)
    if value in choices:
        return value
    if plugin and ":" in value:
        return _plugin(value, what)
    close = difflib.get_close_matches(value, choices, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    extra = " or a 'module:callable' plug-in" if plugin else ""
    raise ValueError(f"unknown {what} {value!r}{hint}; choose one of {choices}{extra}")


def _plugin(value: str, what: str) -> str:
    """``value`` if it has the ``"module:callable"`` syntax (importing it is the
    pipeline's job, in the process that runs it)."""
    if not _PLUGIN.fullmatch(value):
        raise ValueError(f"{what} {value!r} is not a 'module:callable' plug-in such as "
                         "'mypackage.module:function'")
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _unique(values: list, what: str) -> list:
    seen = [v for i, v in enumerate(values) if v in values[:i]]
    if seen:
        raise ValueError(f"{what} lists {seen[0]!r} twice, got {values!r}")
    return values


def _seeds_from(value: Any) -> tuple[int, ...]:
    """Seeds from a ``"0-9,12"`` string or an array of non-negative integers."""
    if isinstance(value, str):
        return parse_seeds(value)
    if not isinstance(value, list) or not value:
        raise ValueError(f"must be a non-empty array of seeds or a string such as '0-9', "
                         f"got {value!r}")
    bad = [v for v in value if not isinstance(v, int) or isinstance(v, bool)
           or not 0 <= v <= MAX_SEED]
    if bad:
        raise ValueError(f"seeds must be integers from 0 to {MAX_SEED}, got {bad[0]!r} in "
                         f"{_short(value)}")
    if len(set(value)) > MAX_SEEDS:
        raise ValueError(f"names {len(set(value))} seeds; at most {MAX_SEEDS} per run")
    return tuple(sorted(set(value)))


def parse_seeds(text: str) -> tuple[int, ...]:
    """Seeds from a command-line list: ``"0-9"``, ``"0,3,5"``, ``"0-4,10"``.

    Parameters
    ----------
    text : str
        Comma-separated seeds (non-negative integers) and inclusive ranges ``a-b`` with
        ``a <= b``; spaces around items are ignored.

    Returns
    -------
    seeds : tuple of int
        Sorted, each once.

    Raises
    ------
    TypeError
        If ``text`` is not a string.
    ValueError
        If it is empty, has an empty item, a negative seed or one above ``MAX_SEED``
        (2**32 - 1), a range that runs backwards, or more than ``MAX_SEEDS`` (10,000)
        seeds; the message quotes the item.

    Examples
    --------
    >>> parse_seeds("0-4,10")
    (0, 1, 2, 3, 4, 10)
    >>> parse_seeds("5, 3,3")
    (3, 5)
    """
    if not isinstance(text, str):
        raise TypeError(f"`seeds` must be a string such as '0-9' or '0,3,5', got {text!r}")
    if not text.strip():
        raise ValueError(f"`seeds` is empty, got {text!r}; give seeds such as '0-9' or '0,3,5'")
    out: set[int] = set()
    for item in (t.strip() for t in text.split(",")):
        m = _SEED_ITEM.fullmatch(item)
        if m is None:
            if re.fullmatch(r"-\s*[0-9]+.*", item):
                raise ValueError(f"`seeds` must be non-negative, got {item!r} in {text!r}")
            raise ValueError(f"`seeds` item {item!r} in {text!r} is neither a seed (0, 1, "
                             "...) nor a range (0-9)")
        lo = int(m[1])
        hi = int(m[2]) if m[2] is not None else lo
        if hi < lo:
            raise ValueError(f"`seeds` range {item!r} in {text!r} runs backwards; write "
                             f"{hi}-{lo}")
        if hi > MAX_SEED:
            raise ValueError(f"`seeds` must be at most {MAX_SEED}, got {item!r} in {text!r}")
        if hi - lo + 1 + len(out) > MAX_SEEDS:
            raise ValueError(f"`seeds` {text!r} names more than {MAX_SEEDS} seeds (at most "
                             f"{MAX_SEEDS} per run)")
        out.update(range(lo, hi + 1))
    return tuple(sorted(out))


# --- the schema ---------------------------------------------------------------------------

PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
PosInt = Annotated[int, Field(ge=1)]
UnitFloat = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]


class _Table(BaseModel):
    """A TOML table: unknown keys refused, no coercion between types. Fields default to
    None, meaning "not given": the dataclass the table becomes supplies the default."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    def given(self) -> dict[str, Any]:
        """The keys the file set, as plain values."""
        return {k: getattr(self, k) for k in self.model_fields_set}


class _Scenes(_Table):
    family: Any = None
    count: Any = None
    seed: Annotated[int, Field(ge=0, le=MAX_SEED)] | None = None
    seeds: Any = None
    clutter: Any = None
    source: Literal["render", "files"] | None = None
    dir: Annotated[str, Field(min_length=1)] | None = None

    @field_validator("clutter")
    @classmethod
    def _clutter(cls, v: Any) -> Any:
        levels = v if isinstance(v, list) else [v]
        if not levels or not all(_is_number(c) and 0 <= c < float("inf") for c in levels):
            raise ValueError("must be a clutter level >= 0 or a non-empty array of them, "
                             f"got {v!r}")
        _unique(levels, "clutter")
        return v

    @field_validator("family")
    @classmethod
    def _family(cls, v: Any) -> Any:
        names = v if isinstance(v, list) else [v]
        if not names or not all(isinstance(n, str) for n in names):
            raise ValueError(f"must be a scene family or a non-empty array of them, got {v!r}")
        for n in names:
            _choice(n, FAMILIES, "scene family")
        return v

    @field_validator("count")
    @classmethod
    def _count(cls, v: Any) -> Any:
        counts = v if isinstance(v, list) else [v]
        if not counts or not all(isinstance(c, int) and not isinstance(c, bool)
                                 and 1 <= c <= MAX_COUNT for c in counts):
            raise ValueError(f"must be an integer from 1 to {MAX_COUNT} or an array of "
                             f"them, got {_short(v)}")
        return v

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: Any) -> Any:
        _seeds_from(v)
        return v

    @model_validator(mode="after")
    def _agree(self) -> _Scenes:
        if self.seed is not None and self.seeds is not None:
            raise ValueError("give `seed` or `seeds`, not both")
        if self.source == "files":
            if self.dir is None:
                raise ValueError("`source` = 'files' needs `dir`, the folder of rectified "
                                 "pairs")
            if self.seeds is not None and len(_seeds_from(self.seeds)) > 1:
                raise ValueError(f"a folder of pairs has no seeds to vary; give one "
                                 f"`seed` at most, got seeds = {self.seeds!r}")
            return self  # family, count and clutter (an included file's) are unused
        if self.dir is not None:
            raise ValueError(f"`dir` = {self.dir!r} is read only with `source` = 'files'")
        for key in ("family", "count"):
            if getattr(self, key) is None:
                raise ValueError(f"`{key}`: missing (required unless `source` = 'files')")
        if self.clutter is not None:
            names = self.family if isinstance(self.family, list) else [self.family]
            for n in names:
                if not _takes(FAMILIES[n], "clutter"):
                    raise ValueError(f"`clutter` = {self.clutter!r}: scene family {n!r} "
                                     "takes no `clutter=` keyword")
        if isinstance(self.count, list):
            n = len(self.family) if isinstance(self.family, list) else 1
            if len(self.count) != n:
                raise ValueError(f"{n} famil{'ies' if n > 1 else 'y'} but {len(self.count)} "
                                 f"counts, got family = {self.family!r}, count = {self.count!r}")
        return self


class _Render(_Table):
    anisotropy: Literal[1, 2, 4, 8, 16] | None = None
    multisample: bool | None = None


class _Bank(_Table):
    sigma0: PosFloat | None = None
    levels: Annotated[int, Field(ge=3)] | None = None  # the parabola needs three scales
    ratio: Annotated[float, Field(gt=1, allow_inf_nan=False)] | None = None
    cover: bool | list[PosFloat] | None = None

    @field_validator("cover")
    @classmethod
    def _interval(cls, v: bool | list[float]) -> bool | list[float]:
        if isinstance(v, list) and (len(v) != 2 or not v[0] < v[1]):
            raise ValueError(f"must be true or a range interval [near, far] in metres with "
                             f"0 < near < far, got {v!r}")
        return v

    @model_validator(mode="after")
    def _cover_alone(self) -> _Bank:
        if self.cover not in (None, False) and (self.sigma0 is not None
                                                or self.levels is not None):
            raise ValueError("`cover` derives `sigma0` and `levels`; give `ratio` only "
                             f"with it, got sigma0 = {self.sigma0!r}, levels = "
                             f"{self.levels!r}")
        return self


def _takes(fn: Any, keyword: str) -> bool:
    """Whether ``fn`` accepts the keyword argument ``keyword``."""
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    return any((p.name == keyword and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))
               or p.kind == p.VAR_KEYWORD for p in params)


#: A threshold rule's keys, as in ``[pipeline]`` and ``[[methods]]``.
Quantile = Annotated[float, Field(gt=0, lt=1, allow_inf_nan=False)]
Ratio = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]


def _one_high(table: Any, where: str) -> None:
    if table.high_quantile is not None and table.high_threshold is not None:
        raise ValueError(f"{where}: give `high_quantile` (the adaptive rule) or "
                         "`high_threshold` (the absolute rule), not both; got "
                         f"high_quantile = {table.high_quantile!r}, high_threshold = "
                         f"{table.high_threshold!r}")


class _Pipeline(_Table):
    range_source: Literal["stereo", "truth", "disparity-files"] | None = None
    disparity_dir: Annotated[str, Field(min_length=1)] | None = None
    export_dir: Annotated[str, Field(min_length=1)] | None = None
    fill: str | None = None
    matcher: str | None = None
    max_disparity: Annotated[int, Field(ge=1, le=MAX_DISPARITY)] | None = None
    stereo_window: Annotated[int, Field(ge=3, le=MAX_STEREO_WINDOW)] | None = None
    size_fraction: PosFloat | None = None
    high_quantile: Quantile | None = None
    high_threshold: PosFloat | None = None
    low_ratio: Ratio | None = None
    bank: _Bank | None = None

    @field_validator("bank", mode="before")
    @classmethod
    def _cover(cls, v: Any) -> Any:
        if isinstance(v, str):
            if v != "cover":
                raise ValueError(f"must be a table such as {{ sigma0 = 1.0, levels = 3 }} or "
                                 f"\"cover\", got {v!r}")
            return {"cover": True}
        return v

    @model_validator(mode="after")
    def _rule(self) -> _Pipeline:
        _one_high(self, "[pipeline]")
        files = self.range_source == "disparity-files"
        if files and self.disparity_dir is None:
            raise ValueError("`range_source` = 'disparity-files' needs `disparity_dir`, the "
                             "folder of the matcher's disparity files")
        if not files:
            given = [k for k in ("disparity_dir", "export_dir") if getattr(self, k) is not None]
            if given:
                raise ValueError(f"`{given[0]}` is read only with `range_source` = "
                                 f"'disparity-files', got range_source = "
                                 f"{self.range_source or 'stereo'!r}")
        return self

    @field_validator("fill")
    @classmethod
    def _fill(cls, v: str) -> str:
        return _choice(v, FILL_METHODS, "fill", plugin=True)

    @field_validator("matcher")
    @classmethod
    def _matcher(cls, v: str) -> str:
        return _choice(v, [DEFAULT_MATCHER], "matcher", plugin=True)

    @field_validator("stereo_window")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError(f"must be odd (the window has a centre pixel), got {v!r}")
        return v


class _Cues(_Table):
    length: PosFloat
    diameter: PosFloat
    width_tolerance: list[PosFloat] | None = None
    angle_tolerance_deg: Annotated[float, Field(gt=0, le=90)] | None = None
    min_aspect: PosFloat | None = None
    length_tolerance: NonNegFloat | None = None
    min_side: NonNegFloat | None = None
    max_interior_edges: UnitFloat | None = None
    max_range: PosFloat | None = None
    merge_distance: PosFloat | None = None
    regions: bool | None = None
    region_max_range: PosFloat | None = None

    @field_validator("width_tolerance")
    @classmethod
    def _low_high(cls, v: list[float]) -> list[float]:
        if len(v) != 2 or not v[0] < v[1]:
            raise ValueError(f"must be [low, high] with 0 < low < high, got {v!r}")
        return v

    @model_validator(mode="after")
    def _length_diameter(self) -> _Cues:
        if self.length < self.diameter:
            raise ValueError(f"`length` must be at least `diameter`, got length = "
                             f"{self.length!r} < diameter = {self.diameter!r}")
        return self


class _Method(_Table):
    name: str
    sigma: Any = None
    union: list[Annotated[str, Field(min_length=1)]] | None = None
    baseline: str | None = None
    detector: str | None = None
    params: dict[str, Any] | None = None
    high_quantile: Quantile | None = None
    high_threshold: PosFloat | None = None
    low_ratio: Ratio | None = None
    edges: Literal["truth"] | None = None
    range: Literal["truth"] | None = None

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        if not METHOD_NAME.fullmatch(v):
            raise ValueError("must be a plain label of up to 64 letters, digits, '_', '.', "
                             "'+' and '-', starting with a letter or digit (it heads table "
                             f"rows and names files), got {_short(v)}")
        return v

    @field_validator("union")
    @classmethod
    def _members(cls, v: list[str]) -> list[str]:
        for n in v:
            if not METHOD_NAME.fullmatch(n):
                raise ValueError(f"names methods, plain labels, got {_short(n)}")
        return v

    @field_validator("sigma")
    @classmethod
    def _sigma(cls, v: Any) -> Any:
        if _is_number(v) and v > 0 and v != float("inf"):
            return v
        if v in ("variable", "lindeberg"):
            return v
        if isinstance(v, str):
            _choice(v, ["variable", "lindeberg"], "sigma")
        raise ValueError(f"must be a positive number, 'variable' or 'lindeberg', got {v!r}")

    @field_validator("union")
    @classmethod
    def _union(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("must name at least one method, got []")
        return _unique(v, "union")

    @field_validator("baseline")
    @classmethod
    def _baseline(cls, v: str) -> str:
        return _choice(v, BASELINES, "baseline")

    @field_validator("detector")
    @classmethod
    def _detector(cls, v: str) -> str:
        return _plugin(v, "detector")

    @field_validator("params")
    @classmethod
    def _params(cls, v: dict[str, Any]) -> dict[str, Any]:
        def scalar(x: Any) -> bool:
            return isinstance(x, bool | int | float | str)

        for k, x in v.items():
            if not (scalar(x) or (isinstance(x, list) and all(map(scalar, x)))):
                raise ValueError(f"`{k}` must be a number, string, boolean or an array of "
                                 f"them (a plug-in's keyword argument), got {x!r}")
        return v

    @model_validator(mode="after")
    def _one_kind(self) -> _Method:
        given = [k for k in ("sigma", "union", "baseline", "detector", "edges")
                 if getattr(self, k) is not None]
        if len(given) != 1:
            got = " and ".join(given) if given else "none"
            raise ValueError(f"method {self.name!r}: give exactly one of `sigma`, `union`, "
                             f"`baseline`, `detector` or `edges`, got {got}")
        if self.range is not None and (self.union is not None or self.baseline is not None):
            raise ValueError(f"method {self.name!r}: `range` = {self.range!r} is for methods "
                             "that use range (sigma, detector, edges); a union pools its "
                             "members' and a baseline uses none")
        if self.params is not None and self.detector is None:
            raise ValueError(f"method {self.name!r}: `params` belong to a plug-in "
                             "`detector` only")
        rule = [k for k in ("high_quantile", "high_threshold", "low_ratio")
                if getattr(self, k) is not None]
        if rule and self.sigma is None:
            raise ValueError(f"method {self.name!r}: {', '.join(f'`{k}`' for k in rule)}: "
                             "threshold rules are for `sigma` methods only (a plug-in "
                             "takes its own in `params`)")
        _one_high(self, f"method {self.name!r}")
        return self


class _Evaluation(_Table):
    tolerance_px: PosFloat | None = None
    range_bands: list[PosFloat] | None = None
    thresholds: PosInt | None = None
    q_min: UnitFloat | None = None
    min_chain: PosInt | None = None
    hole_models: list[str] | None = None
    fractions: list[UnitFloat] | None = None
    fills: list[str] | None = None
    matcher_holes: bool | None = None

    @field_validator("range_bands")
    @classmethod
    def _bands(cls, v: list[float]) -> list[float]:
        if len(v) < 2:
            raise ValueError(f"must give at least 2 band edges, got {v!r}")
        if any(b <= a for a, b in itertools.pairwise(v)):
            raise ValueError(f"must be strictly increasing, got {v!r}")
        return v

    @field_validator("hole_models")
    @classmethod
    def _models(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("must name at least one hole model, got []")
        for m in v:
            _choice(m, HOLE_MODELS, "hole model")
        return _unique(v, "hole_models")

    @field_validator("fractions")
    @classmethod
    def _fractions(cls, v: list[float]) -> list[float]:
        if not v:
            raise ValueError("must give at least one hole fraction, got []")
        return _unique(v, "fractions")

    @field_validator("fills")
    @classmethod
    def _fills(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("must name at least one fill, got []")
        for f in v:
            _choice(f, [*FILL_METHODS, "none"], "fill", plugin=True)
        return _unique(v, "fills")


class _Experiment(_Table):
    name: str
    version: PosInt = 1
    kind: Kind
    description: str = ""
    scenes: _Scenes
    render: _Render = _Render()
    pipeline: _Pipeline = _Pipeline()
    cues: _Cues
    methods: list[_Method]
    metrics: dict[str, Literal["lower", "higher"]] = {}
    evaluation: _Evaluation = _Evaluation()

    @field_validator("methods")
    @classmethod
    def _some(cls, v: list[_Method]) -> list[_Method]:
        if not v:
            raise ValueError("the experiment declares no [[methods]], got []")
        return v

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        if not _NAME.fullmatch(v) or ".." in v or len(v) > 100:
            raise ValueError("must be a plain name of up to 100 letters, digits, '_', '.' "
                             f"and '-' (no '/', no '..'), starting with a letter or digit, "
                             f"got {v!r}")
        return v


# --- errors: one line each, with the key's path -------------------------------------------

def _where(loc: tuple, data: Any) -> str:
    """``[scenes].count``, ``[pipeline.bank].levels``, ``[[methods]][2].sigma``, ``name``."""
    head, node, i = [], data, 0
    while (i < len(loc) - 1 and isinstance(loc[i], str) and isinstance(node, Mapping)
           and isinstance(node.get(loc[i]), Mapping)):
        node = node[loc[i]]
        head.append(loc[i])
        i += 1
    if not head and len(loc) >= 2 and loc[0] == "methods" and isinstance(loc[1], int):
        text, i = f"[[methods]][{loc[1]}]", 2
    else:
        text = f"[{'.'.join(head)}]" if head else ""
    rest = loc[i:]
    if len(rest) == 1 and isinstance(rest[0], str) and isinstance(node, Mapping) and (
            isinstance(node.get(rest[0]), Mapping)):
        return f"[{'.'.join((*head, rest[0]))}]"  # the table itself (a check across keys)
    for part in rest:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "experiment"


def _fields_at(loc: tuple) -> list[str]:
    """The keys the schema allows in the table at ``loc``."""
    def submodel(tp: Any) -> type[BaseModel] | None:
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            return tp
        return next((s for s in map(submodel, get_args(tp)) if s is not None), None)

    model: type[BaseModel] | None = _Experiment
    for part in loc:
        if isinstance(part, int):
            continue
        f = model.model_fields.get(part) if model else None
        model = submodel(f.annotation) if f else None
    return list(model.model_fields) if model else []


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


_PHRASES = (("Input should be", "must be"), ("a valid dictionary", "a table"),
            ("a valid list", "an array"), ("Value error, ", ""), ("Field required", ""))


def _message(err: dict, data: Any) -> str:
    """One line for one pydantic error."""
    loc, kind = tuple(err["loc"]), err["type"]
    where = _where(loc, data)
    key = loc[-1] if loc else None
    if loc[:1] == ("metrics",) and len(loc) == 2 and (
            key in _EVALUATION_FIELDS or key in RENAMED_EVALUATION_KEYS):
        new = RENAMED_EVALUATION_KEYS.get(key, key)
        return (f"{where}: an evaluation parameter, not a metric direction: move it to "
                f"[evaluation] as `{new}`")
    if kind == "extra_forbidden":
        if loc[:1] == ("evaluation",) and key in RENAMED_EVALUATION_KEYS:
            return f"{where}: renamed to `{RENAMED_EVALUATION_KEYS[key]}`"
        known = _fields_at(loc[:-1])
        close = difflib.get_close_matches(str(key), known, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else f"; known keys: {known}"
        return f"{where}: unknown key{hint}"
    if kind == "missing":
        return f"{where}: missing (required)"
    msg = re.sub(r" or instance of \w+", "", err["msg"])
    for old, new in _PHRASES:
        msg = msg.replace(old, new)
    if kind != "value_error":
        msg += f", got {_short(err['input'])}"
    return f"{where}: {msg}"


def _fail(source: str, lines: list[str]) -> None:
    if lines:
        raise ValueError("\n".join(f"{source}: {line}" for line in lines))


def _validate(data: dict, source: str) -> _Experiment:
    try:
        return _Experiment.model_validate(data)
    except ValidationError as exc:
        lines = [_message(e, data) for e in exc.errors()]
    _fail(source, lines)  # outside the handler: no pydantic traceback chained to ours
    raise AssertionError("unreachable")


def _cross_checks(model: _Experiment) -> list[tuple[tuple, str]]:
    """What one key cannot say alone: unique names, unions, which kind allows what, the
    metrics of the kind, a stereo search that fits the frames."""
    issues = []
    known = METRICS[model.kind]
    for metric in model.metrics:
        if metric not in known:
            issues.append((("metrics", metric), f"unknown metric of a {model.kind} "
                           f"experiment{_hint(metric, list(known))}"))
    families = model.scenes.family if isinstance(model.scenes.family, list) else [
        model.scenes.family]
    from scenes.families import family_specs

    for f in families:
        rig = family_specs(f, 1, 0)[0].rig
        d = model.pipeline.max_disparity
        if d is not None and d >= rig.width:
            issues.append((("pipeline", "max_disparity"), f"must be less than the width of "
                           f"scene family {f!r}'s frames ({rig.width} px), got {d}"))
        w = model.pipeline.stereo_window
        if w is not None and w > min(rig.width, rig.height_px):
            issues.append((("pipeline", "stereo_window"), f"must fit scene family {f!r}'s "
                           f"frames ({rig.width} x {rig.height_px} px), got {w}"))
    methods = model.methods
    names = [m.name for m in methods]
    plain = {m.name for m in methods if m.union is None}
    for j, m in enumerate(methods):
        if m.name in names[:j]:
            issues.append((("methods", j, "name"), f"duplicate method name {m.name!r} "
                           f"(also [[methods]][{names.index(m.name)}])"))
        if m.union is not None:
            if model.kind != "recognition":
                issues.append((("methods", j, "union"), "pooled candidates ('union') exist "
                               f"in recognition experiments only, not in kind {model.kind!r}"))
            for n in m.union:
                if n not in plain:
                    why = ("is itself a union" if n in names else
                           "is not declared" + _hint(n, sorted(plain)))
                    issues.append((("methods", j, "union"),
                                   f"method {m.name!r} pools {n!r}, which {why}"))
        if m.edges is not None and model.kind != "recognition":
            issues.append((("methods", j, "edges"), "the true-edges oracle feeds the "
                           "recognizer; it exists in recognition experiments only, not in "
                           f"kind {model.kind!r}"))
        if m.baseline is not None and model.kind != "edges":
            issues.append((("methods", j, "baseline"), "classical baselines give edge maps "
                           f"only, for edge experiments; not for kind {model.kind!r}"))
    files = model.scenes.source == "files"
    if files and model.kind not in FILE_KINDS:
        issues.append((("scenes", "source"), f"real pairs have no ground truth to score kind "
                       f"{model.kind!r} with; `source` = 'files' runs the kinds "
                       f"{list(FILE_KINDS)}"))
    pipe = model.pipeline
    if pipe.range_source == "disparity-files":
        if files and pipe.export_dir is not None:
            issues.append((("pipeline", "export_dir"), "real pairs are named by their own "
                           "folder; `export_dir` is for rendered scenes"))
        if not files and pipe.export_dir is None:
            issues.append((("pipeline", "export_dir"), "missing: rendered scenes need the "
                           "set `harness export` wrote, on which the disparities were "
                           "computed (it names the files of each frame)"))
    return issues


def _hint(name: str, known: list[str]) -> str:
    close = difflib.get_close_matches(name, known, n=1)
    return f" (did you mean {close[0]!r}?)" if close else f"; declared: {known}"


# --- the objects the pipeline receives ----------------------------------------------------

@dataclass(frozen=True)
class Evaluation:
    """The parameters of an experiment's evaluation (its ``[evaluation]`` table).

    Defined here once; each task reads the fields it needs.

    Attributes
    ----------
    range_bands : tuple of float
        Band edges in metres, strictly increasing, at least two; default per experiment
        kind (:data:`RANGE_BANDS`, see :meth:`for_kind`).
    tolerance_px : float
        Matching distance of edge pixels (edges, holes), in pixels.
    thresholds : int
        Thresholds of the precision-recall sweep (ODS / OIS / AP).
    q_min : float
        Smallest Foerstner roundness of a corner, in [0, 1].
    min_chain : int
        Shortest edge chain ranked by the salience experiment, in pixels.
    hole_models : tuple of str
        Hole models of the stress test (:data:`rangescale.holes.HOLE_MODELS`).
    fractions : tuple of float
        Hole fractions of the stress test, each in [0, 1].
    fills : tuple of str
        Fill methods of the stress test: :data:`rangescale.FILL_METHODS`, ``"none"``, or
        ``"module:callable"`` plug-ins.
    matcher_holes : bool
        Whether the stress test adds the stereo matcher's own holes as a model.
    """

    range_bands: tuple[float, ...]
    tolerance_px: float = 2.0
    thresholds: int = 9
    q_min: float = 0.5
    min_chain: int = 8
    hole_models: tuple[str, ...] = ("dropout",)
    fractions: tuple[float, ...] = (0.0, 0.2)
    fills: tuple[str, ...] = ("nearest",)
    matcher_holes: bool = True

    def __post_init__(self) -> None:
        # The same schema as the file's table, so an Evaluation built in code is checked
        # exactly as one read from a file.
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        try:
            checked = _Evaluation.model_validate(_thaw(values))
        except ValidationError as exc:
            data = {"evaluation": values}
            raise ValueError("\n".join(_message({**e, "loc": ("evaluation", *e["loc"])}, data)
                                       for e in exc.errors())) from None
        for k in ("range_bands", "fractions"):
            object.__setattr__(self, k, tuple(float(v) for v in getattr(checked, k)))
        for k in ("hole_models", "fills"):
            object.__setattr__(self, k, tuple(getattr(checked, k)))
        object.__setattr__(self, "tolerance_px", float(self.tolerance_px))
        object.__setattr__(self, "q_min", float(self.q_min))

    @classmethod
    def for_kind(cls, kind: str, **given: Any) -> Evaluation:
        """The evaluation of an experiment of ``kind``: ``given`` keys over the defaults."""
        _choice(kind, KINDS, "experiment kind")
        return cls(**{"range_bands": RANGE_BANDS[kind], **given})


_EVALUATION_FIELDS = frozenset(f.name for f in dataclasses.fields(Evaluation))

#: Fields added after experiments had run, whose ``None`` (not set) is left out of
#: :attr:`Experiment.config_hash`: a method's own threshold rule, the pipeline's absolute
#: rule, the clutter levels, the folders of outside pairs and disparities, the [render]
#: table.
UNHASHED_WHEN_UNSET = frozenset({"high_quantile", "high_threshold", "low_ratio", "clutter",
                                 "pairs_dir", "disparity_dir", "export_dir", "render",
                                 "edges", "range"})


@dataclass(frozen=True)
class Experiment:
    """A validated experiment: everything a task needs, frozen and picklable.

    ``seeds`` are the master seeds of the scenes (sorted, each once); ``seed`` is the
    first. ``metrics`` maps metric names to ``"lower"`` or ``"higher"`` (which way is
    better); ``raw`` is the merged file (includes resolved, seed overrides applied), read
    only, for the manifest. ``pairs_dir`` (absolute) is set when the pairs are files
    (``[scenes] source = "files"``); ``family`` is then :data:`FILES_FAMILY` and
    ``count`` 0.
    """

    name: str
    version: int
    kind: str
    family: str | tuple[str, ...]
    count: int | tuple[int, ...]
    seeds: tuple[int, ...]
    pipeline: PipelineConfig
    methods: tuple[Method, ...]
    metrics: Mapping[str, str]
    evaluation: Evaluation
    raw: Mapping[str, Any]
    description: str = ""
    clutter: tuple[float, ...] | None = None
    pairs_dir: str | None = None
    render: RenderSpec | None = None

    @property
    def seed(self) -> int:
        """The first seed (the only one, in a single-seed run)."""
        return self.seeds[0]

    def scene_specs(self) -> list:
        """The experiment's scene specs: seed after seed, per seed clutter level after
        level (each passed to the family as ``clutter=``; none when ``clutter`` is not
        given), and per level family after family; or the pairs of ``pairs_dir``
        (:func:`scenes.pairs.pair_specs`)."""
        if self.pairs_dir is not None:
            from scenes.pairs import pair_specs

            return pair_specs(self.pairs_dir)
        from scenes.families import family_specs

        families = self.family if isinstance(self.family, tuple) else (self.family,)
        counts = self.count if isinstance(self.count, tuple) else (self.count,)
        levels = [{}] if self.clutter is None else [{"clutter": c} for c in self.clutter]
        specs = [s for seed in self.seeds for kw in levels
                 for f, c in zip(families, counts, strict=True)
                 for s in family_specs(f, c, seed, **kw)]
        if self.render is not None:  # the [render] table: an ablation of the sampling
            specs = [dataclasses.replace(s, render=self.render) for s in specs]
        return specs

    @property
    def config_hash(self) -> str:
        """Hash of the configuration: every field but the seeds (so that a multi-seed run
        resumes frame by frame: a frame's spec carries its own seed) and the description.

        It hashes the resolved values (defaults filled in), not the file's text: a key
        set to its default hashes as if left out, and a changed default changes the hash.
        The optional features of :data:`UNHASHED_WHEN_UNSET` enter it only when set, so
        that adding them kept the hashes (and the run folders) of the experiments that do
        not use them.
        """
        def plain(v: Any) -> Any:
            if dataclasses.is_dataclass(v):
                return {k: x for k, x in dataclasses.asdict(v).items()
                        if not (x is None and k in UNHASHED_WHEN_UNSET)}
            return [plain(x) for x in v] if isinstance(v, tuple) else v

        payload = {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)
                   if f.name not in ("seeds", "raw", "description")
                   and not (f.name in UNHASHED_WHEN_UNSET and getattr(self, f.name) is None)}
        text = json.dumps(payload, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# --- files --------------------------------------------------------------------------------

def shipped_experiments() -> list[str]:
    """Names of the experiments in ``harness/experiments/`` (grid files excluded)."""
    return sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.toml")
                  if not p.name.endswith(GRID_SUFFIX))


def _shipped(name: str) -> Path | None:
    path = EXPERIMENTS_DIR / f"{name}.toml"
    return path if name in shipped_experiments() else None


def _unknown(ref: str, why: str = "") -> ValueError:
    known = shipped_experiments()
    close = difflib.get_close_matches(Path(ref).stem, known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ValueError(f"Unknown experiment {ref!r}{why}{hint}; shipped: {known}")


def _resolve_top(name_or_path: str | Path) -> Path:
    """The file of the experiment given on the command line: a shipped name (``table1``)
    or any path to a ``.toml`` file (absolute, or relative to the working folder); a bare
    ``table1.toml`` that is no file here means the shipped one."""
    p = Path(name_or_path)
    if p.suffix != ".toml":
        if len(p.parts) == 1 and (path := _shipped(p.name)):
            return path
        raise _unknown(str(name_or_path))
    if p.is_file():
        return p
    if len(p.parts) == 1 and (path := _shipped(p.stem)):
        return path
    raise _unknown(str(name_or_path), " (no such file)")


def _resolve_include(ref: Any, including: Path) -> Path:
    """The file an ``include`` names: a ``.toml`` path inside the including file's folder
    (``..`` and absolute paths refused, symbolic links out of it too), or a shipped
    experiment by name."""
    where = f"{including}: include = {ref!r}"
    if not isinstance(ref, str) or not ref:
        raise ValueError(f"{where}: must be the name of a shipped experiment or a "
                         "relative .toml path")
    p = Path(ref)
    if p.is_absolute() or ref.startswith(("/", "\\", "~")):
        raise ValueError(f"{where}: absolute paths are refused in an include; give a path "
                         "relative to this file's folder or a shipped experiment's name")
    if ".." in p.parts or "\\" in ref:
        raise ValueError(f"{where}: may not leave this file's folder ('..' refused)")
    folder = including.parent.resolve()
    if p.suffix == ".toml":
        local = folder / p
        if local.is_file():
            target = local.resolve()
            if not target.is_relative_to(folder):
                raise ValueError(f"{where}: resolves to {target}, outside {folder}")
            return target
    if len(p.parts) == 1:
        path = _shipped(p.stem if p.suffix == ".toml" else p.name)
        if path is not None:
            return path
    raise _unknown(ref, f" (included by {including})")


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def read_toml(path: str | Path, *, name: str | None = None) -> dict:
    """A TOML file's table, or ``ValueError`` in one line naming the file (``name``, when
    given, instead of its path for an unreadable one): unreadable, not UTF-8 (with the
    offset of the first bad byte), or invalid TOML. A leading UTF-8 byte-order mark is
    accepted (Windows editors write one; it is not part of the text)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"{name or path}: cannot read: {exc.strerror}") from None
    # A UTF-8 byte-order mark (Windows editors write one) is not part of the TOML.
    raw = raw.removeprefix(b"\xef\xbb\xbf")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                         f"{exc.start}); save it as UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from None


def _read(path: Path, seen: tuple[Path, ...]) -> dict:
    path = path.resolve()
    if path in seen:
        raise ValueError(f"experiment include cycle: {' -> '.join(map(str, (*seen, path)))}")
    data = read_toml(path)
    if "include" not in data:
        return data
    base = _resolve_include(data.pop("include"), path)
    return _merge(_read(base, (*seen, path)), data)


def read_experiment_dict(name_or_path: str | Path) -> dict:
    """The experiment's table after resolving ``include`` chains (not yet validated).

    Raises ``ValueError`` for an unknown experiment, invalid TOML, an include cycle, or an
    include that leaves its file's folder.
    """
    return _read(_resolve_top(name_or_path), ())


# --- loading ------------------------------------------------------------------------------

def _override_seeds(seed: int | None, seeds: str | Iterable[int] | None) -> tuple[int, ...] | None:
    if seed is not None and seeds is not None:
        raise ValueError(f"give `seed` or `seeds`, not both; got seed={seed!r}, "
                         f"seeds={seeds!r}")
    if seed is not None:
        return (positive(seed, "seed", integer=True, allow_zero=True),)
    if seeds is None:
        return None
    if isinstance(seeds, str):
        return parse_seeds(seeds)
    values = list(seeds)
    if not values:
        raise ValueError(f"`seeds` must name at least one seed, got {seeds!r}")
    return tuple(sorted({positive(s, "seeds", integer=True, allow_zero=True) for s in values}))


def load_experiment(name_or_path: str | Path, *, seed: int | None = None,
                    seeds: str | Iterable[int] | None = None) -> Experiment:
    """Read, merge and validate an experiment completely, before anything is rendered.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped experiment's name (``"table1"``) or a path to a ``.toml`` file.
    seed : int, optional
        Replaces ``[scenes].seed`` / ``seeds`` with this one seed.
    seeds : str or iterable of int, optional
        Replaces them with several: ``"0-9"``, ``"0,3,5"`` (see :func:`parse_seeds`) or
        integers. Not together with ``seed``.

    Returns
    -------
    Experiment

    Raises
    ------
    ValueError
        Every problem of the file at once, one line each, naming the key's path and the
        bad value, e.g. ``table1: [scenes].cout: unknown key (did you mean 'count'?)``.
    """
    override = _override_seeds(seed, seeds)
    return experiment_from_dict(read_experiment_dict(name_or_path), source=str(name_or_path),
                                seeds=override)


def experiment_from_dict(data: Mapping[str, Any], *, source: str = "experiment",
                         seeds: Iterable[int] | None = None) -> Experiment:
    """Validate an experiment's merged table (as :func:`read_experiment_dict` returns it)
    and build the :class:`Experiment`; ``seeds`` replace the table's seed(s).

    ``source`` starts every line of the error message. Raises ``ValueError`` as
    :func:`load_experiment` does.
    """
    data = _thaw(data)
    override = None if seeds is None else _override_seeds(None, seeds)
    if override is not None and isinstance(data.get("scenes"), dict):
        scenes = {k: v for k, v in data["scenes"].items() if k not in ("seed", "seeds")}
        scenes.update({"seed": override[0]} if len(override) == 1 else
                      {"seeds": list(override)})
        data = {**data, "scenes": scenes}
    model = _validate(data, source)
    _fail(source, [f"{_where(loc, data)}: {msg}" for loc, msg in _cross_checks(model)])

    sc = model.scenes
    if sc.seeds is not None:
        all_seeds = _seeds_from(sc.seeds)
    else:
        all_seeds = (sc.seed if sc.seed is not None else 0,)
    pairs_dir = None
    if sc.source == "files":
        pairs_dir = _data_folder(sc.dir, "[scenes].dir", source, pairs=True)
        family: str | tuple[str, ...] = FILES_FAMILY
        count: int | tuple[int, ...] = 0
    elif isinstance(sc.family, list):
        family = tuple(sc.family)
        count = (tuple(sc.count) if isinstance(sc.count, list)
                 else (sc.count,) * len(family))
    else:
        family = sc.family
        count = sc.count[0] if isinstance(sc.count, list) else sc.count

    pipe = model.pipeline.given()
    for key in ("disparity_dir", "export_dir"):
        if key in pipe:
            pipe[key] = _data_folder(pipe[key], f"[pipeline].{key}", source,
                                     export=key == "export_dir")
    cues = model.cues.given()
    if "width_tolerance" in cues:
        cues["width_tolerance"] = tuple(cues["width_tolerance"])
    cues = Cues(**cues)
    bank_table = pipe.pop("bank", None)
    bank_keys = bank_table.given() if bank_table is not None else {}
    if pairs_dir is not None and bank_keys.get("cover") not in (None, False):
        _fail(source, ["[pipeline].bank: `cover` spans a rendered family's object ranges "
                       "with its rig; real pairs need an explicit bank (sigma0, levels)"])
    try:
        bank = resolve_bank(bank_keys, family=family,
                            size_fraction=pipe.get("size_fraction",
                                                   PipelineConfig.size_fraction),
                            diameter=cues.diameter)
    except ValueError as exc:
        _fail(source, [f"[pipeline].bank: {exc}"])
    pipeline = PipelineConfig(**pipe, bank=bank, cues=cues)

    methods = []
    for m in model.methods:
        sigma = float(m.sigma) if _is_number(m.sigma) else m.sigma
        params = tuple(sorted((k, tuple(v) if isinstance(v, list) else v)
                              for k, v in (m.params or {}).items()))
        methods.append(Method(name=m.name, sigma=sigma, union=tuple(m.union or ()),
                              baseline=m.baseline or "", detector=m.detector or "",
                              params=params, high_quantile=m.high_quantile,
                              high_threshold=m.high_threshold, low_ratio=m.low_ratio,
                              edges=m.edges, range=m.range))
    clutter = None
    if sc.clutter is not None and pairs_dir is None:
        levels = sc.clutter if isinstance(sc.clutter, list) else [sc.clutter]
        clutter = tuple(float(c) for c in levels)
    evaluation = Evaluation.for_kind(model.kind, **model.evaluation.given())
    render = RenderSpec(**model.render.given()) if model.render.given() else None
    return Experiment(
        name=model.name, version=model.version, kind=model.kind, family=family,
        count=count, seeds=all_seeds, pipeline=pipeline, methods=tuple(methods),
        metrics=FrozenDict(model.metrics), evaluation=evaluation, raw=_freeze(data),
        description=model.description, clutter=clutter, pairs_dir=pairs_dir, render=render)


def _data_folder(value: str, where: str, source: str, *, pairs: bool = False,
                 export: bool = False) -> str:
    """A data folder of the experiment, resolved to an absolute path and checked now, so
    that a typo fails before anything is rendered: it exists; ``pairs``: it holds pairs
    in a known layout; ``export``: it holds the ``manifest.json`` of ``harness export``."""
    path = Path(value).expanduser().resolve()
    problem = None
    if not path.is_dir():
        problem = f"no folder {value!r} (resolved to {str(path)!r})"
    elif pairs:
        from scenes.pairs import pair_specs

        try:
            pair_specs(path)
        except (OSError, ValueError) as exc:
            problem = str(exc)
    elif export:
        try:
            manifest = json.loads((path / "manifest.json").read_text())
        except (OSError, ValueError):
            manifest = None
        if not (isinstance(manifest, dict) and "export_schema" in manifest):
            problem = (f"{value!r} holds no export manifest (manifest.json written by "
                       "`harness export`)")
    if problem:
        _fail(source, [f"{where}: {problem}"])
    return str(path)


def resolve_bank(keys: Mapping[str, Any], *, family: str | tuple[str, ...],
                 size_fraction: float, diameter: float) -> ScaleBank:
    """The scale bank of a ``[pipeline].bank`` table.

    Without ``cover`` the table's ``sigma0``, ``levels`` and ``ratio`` (defaults of
    :class:`~rangescale.ScaleBank`). With ``cover`` (``bank = "cover"`` is
    ``{ cover = true }``): :func:`harness.pipeline.cover_bank` of
    ``K = fx * size_fraction * diameter`` over the objects' range interval, ``ratio`` 2
    unless given. On Table 1 (K = 40.25, 4-30 m) that is 1.34, 2.68, 5.37, 10.73 px.
    The interval is ``cover = [near, far]`` (metres) if given, else the family's
    (:data:`OBJECT_RANGES`; their union for several families); ``fx`` is that of the
    family's rig (one spec of it is built to read it).

    Raises
    ------
    ValueError
        For a family with no declared range interval (give ``cover = [near, far]``),
        families with different focal lengths, or a bank out of bounds.
    """
    keys = dict(keys)
    cover = keys.pop("cover", None)
    if cover in (None, False):
        return ScaleBank(**keys)
    from scenes.families import family_specs

    families = family if isinstance(family, tuple) else (family,)
    if cover is True:
        missing = [f for f in families if f not in OBJECT_RANGES]
        if missing:
            raise ValueError(f"`cover`: scene family {missing[0]!r} declares no object range "
                             f"interval (known: {sorted(OBJECT_RANGES)}); give "
                             "cover = [near, far] in metres")
        near = min(OBJECT_RANGES[f][0] for f in families)
        far = max(OBJECT_RANGES[f][1] for f in families)
    else:
        near, far = (float(v) for v in cover)
    fxs = {float(family_specs(f, 1, 0)[0].rig.fx) for f in families}
    if len(fxs) != 1:
        raise ValueError(f"`cover`: the families' rigs differ in fx ({sorted(fxs)}); one "
                         "K cannot cover them")
    K = fxs.pop() * size_fraction * diameter
    return cover_bank(K, near, far, **({"ratio": keys["ratio"]} if "ratio" in keys else {}))
