"""Experiments declared in TOML files (read with ``tomllib``), not in code.

A file may ``include`` another (a path relative to itself, or a shipped experiment's name)
and override some of its keys: tables merge key by key, everything else replaces. Shipped
experiments live in ``harness/experiments/``.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path

from harness.pipeline import Method, PipelineConfig
from rangescale import ScaleBank
from rangescale.ordnance import Cues

EXPERIMENTS_DIR = Path(__file__).parent / "experiments"
KINDS = ("recognition", "edges", "corners", "salience", "holes")


def shipped_experiments() -> list[str]:
    return sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.toml"))


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _resolve(name_or_path: str | Path, relative_to: Path | None = None) -> Path:
    p = Path(name_or_path)
    candidates = [p] if p.suffix == ".toml" else []
    if relative_to is not None and p.suffix == ".toml":
        candidates.insert(0, relative_to / p)
    candidates.append(EXPERIMENTS_DIR / f"{p.stem if p.suffix == '.toml' else p}.toml")
    for c in candidates:
        if c.exists():
            return c
    known = shipped_experiments()
    close = difflib.get_close_matches(str(name_or_path), known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise ValueError(f"Unknown experiment {str(name_or_path)!r}{hint}; shipped: {known}")


def read_experiment_dict(name_or_path: str | Path, _seen: tuple = ()) -> dict:
    """The experiment's table after resolving ``include`` chains."""
    path = _resolve(name_or_path).resolve()
    if path in _seen:
        raise ValueError(f"experiment include cycle: {' -> '.join(map(str, (*_seen, path)))}")
    with open(path, "rb") as fh:
        try:
            data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: invalid TOML: {exc}") from None
    inc = data.pop("include", None)
    if inc is None:
        return data
    base_path = _resolve(inc, path.parent)
    return _merge(read_experiment_dict(base_path, (*_seen, path)), data)


@dataclass(frozen=True)
class Experiment:
    name: str
    version: int
    kind: str
    family: str | tuple[str, ...]
    count: int | tuple[int, ...]
    seed: int
    pipeline: PipelineConfig
    methods: tuple[Method, ...]
    metrics: dict
    raw: dict

    @property
    def evaluation(self):  # interim: until [evaluation] is its own table
        from types import SimpleNamespace

        m = self.metrics
        bands = {"edges": [2, 5, 10, 20, 40], "corners": [3, 6, 10, 15, 22, 32]}
        return SimpleNamespace(
            range_bands=list(m.get("range_bands", bands.get(self.kind, [2, 5, 10, 20, 40]))),
            tolerance_px=float(m.get("tolerance_px", 2.0)), thresholds=int(m.get("thresholds", 9)),
            q_min=float(m.get("q_min", 0.5)), min_chain=int(m.get("min_chain", 8)),
            hole_models=list(m.get("hole_models", ["dropout"])),
            fractions=list(m.get("fractions", [0.0, 0.2])),
            fills=list(m.get("fills", ["nearest"])), matcher_holes=bool(m.get("matcher", True)))

    def scene_specs(self) -> list:
        """The experiment's scene specs, family after family."""
        from scenes.families import family_specs

        if isinstance(self.family, tuple):
            return [s for f, c in zip(self.family, self.count, strict=True)
                    for s in family_specs(f, c, self.seed)]
        return family_specs(self.family, self.count, self.seed)

    @property
    def config_hash(self) -> str:
        """Hash of everything that decides the results except the scene seed."""
        raw = dict(self.raw)
        raw["scenes"] = {k: v for k, v in raw.get("scenes", {}).items() if k != "seed"}
        text = json.dumps(raw, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _table(data: dict, key: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ValueError(f"[{key}] must be a table, got {value!r}")
    return value


def _build(cls, table: dict, where: str):
    try:
        return cls(**table)
    except TypeError as exc:
        raise ValueError(f"[{where}]: {exc}") from None


def load_experiment(name_or_path: str | Path, *, seed: int | None = None) -> Experiment:
    """Read, merge and validate an experiment; ``seed`` overrides ``[scenes].seed``."""
    data = read_experiment_dict(name_or_path)
    for key in ("name", "kind"):
        if key not in data:
            raise ValueError(f"experiment {name_or_path!r} lacks the key `{key}`")
    if data["kind"] not in KINDS:
        raise ValueError(f"Unknown experiment kind {data['kind']!r}; known: {list(KINDS)}")
    scenes = _table(data, "scenes")
    if seed is not None:
        scenes = {**scenes, "seed": int(seed)}
        data = {**data, "scenes": scenes}
    pipe = dict(_table(data, "pipeline"))
    bank = _build(ScaleBank, pipe.pop("bank", {}), "pipeline.bank")
    cues_table = dict(_table(data, "cues"))
    if "width_tolerance" in cues_table:
        cues_table["width_tolerance"] = tuple(cues_table["width_tolerance"])
    cues = _build(Cues, cues_table, "cues")
    pipeline = _build(PipelineConfig, {**pipe, "bank": bank, "cues": cues}, "pipeline")
    methods = []
    for m in data.get("methods", []):
        m = dict(m)
        if "union" in m:
            m["union"] = tuple(m["union"])
        methods.append(_build(Method, m, "methods"))
    if not methods:
        raise ValueError(f"experiment {data['name']!r} declares no [[methods]]")
    names = [m.name for m in methods]
    if len(set(names)) != len(names):
        raise ValueError(f"experiment {data['name']!r} has duplicate method names: {names}")
    family, count = scenes.get("family", "table1"), scenes.get("count", 48)
    if isinstance(family, list):
        count = count if isinstance(count, list) else [count] * len(family)
        if len(count) != len(family):
            raise ValueError(f"[scenes] has {len(family)} families but {len(count)} counts")
        family, count = tuple(map(str, family)), tuple(map(int, count))
    else:
        family, count = str(family), int(count)
    return Experiment(
        name=str(data["name"]), version=int(data.get("version", 1)), kind=data["kind"],
        family=family, count=count,
        seed=int(scenes.get("seed", 0)), pipeline=pipeline, methods=tuple(methods),
        metrics=dict(_table(data, "metrics")), raw=data)


def parse_seeds(text: str) -> tuple[int, ...]:  # interim, until the validated config lands
    out: set[int] = set()
    for part in str(text).split(","):
        lo, sep, hi = part.strip().partition("-")
        if not lo.isdigit() or (sep and not hi.isdigit()):
            raise ValueError(f"`--seeds` must be like 0-9, 0,3,5 or 0-4,10, got {text!r}")
        a, b = int(lo), int(hi) if sep else int(lo)
        if b < a:
            raise ValueError(f"`--seeds` range {part!r} runs backwards")
        out.update(range(a, b + 1))
    return tuple(sorted(out))
