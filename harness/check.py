"""``harness check``: compare a recognition run with a committed baseline, both ways.

A baseline is JSON::

    {"experiment": "table1-ci", "seed": 0, "frame_seeds": [2968811710, ...],
     "frames": 6, "objects": 6, "failures": [],
     "tolerance": {"false_negatives": 1, "false_positives": 2},
     "metrics": {"variable": {"false_negatives": 1, "false_positives": 0}, ...}}

What is compared, and how:

- The run folder is read and validated as ``harness compare`` reads it
  (:func:`harness.runfolder.load_recognition_run`): a damaged, truncated or inconsistent
  table is invalid input (exit 2). A partial run (interrupted, tasks or methods failed)
  is a change: it never passes.
- ``experiment`` must match: a run of another experiment is the wrong argument, not a
  changed result (``ValueError``, exit 2).
- ``seed``, ``frame_seeds``, ``frames`` (frames with results), ``objects`` (their objects)
  and ``failures`` (the scene names of the tasks that failed) must be equal; any
  difference is a change.
- Every metric of every method: a change by more than the metric's tolerance, in either
  direction, is a change. Worse than the baseline is a regression; better is an
  improvement, which also fails, so that the baseline is updated (``--write``) and the next
  regression is measured from the better value. Within the tolerance passes.
- A method in the baseline but not the run, or in the run but not the baseline, is a change;
  so is a metric the experiment declares that the baseline does not record.
- Provenance: a baseline records what made it (``made_with``: the code digest, the library
  versions, and the stage fingerprints of :mod:`harness.stages` on the machine that wrote
  it). When the run's code or libraries differ from the baseline's, the report says so
  first: a change may then be that code's, not the detector's. When code and libraries are
  the same but the numbers differ, the stage fingerprints of this machine are computed and
  the first stage that computes other numbers than the baseline's machine is named.

Exit codes (:func:`check_exit_code`): 0 passed, 1 changed, 2 invalid input (a malformed or
empty baseline, missing keys, a non-finite or negative tolerance, a missing run file).
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Literal

from rangescale._validate import positive

#: Keys every baseline must have.
BASELINE_KEYS = ("experiment", "seed", "frame_seeds", "frames", "objects", "failures",
                 "tolerance", "metrics")
#: Exit codes of :func:`check_exit_code`.
EXIT_PASSED, EXIT_CHANGED, EXIT_INVALID = 0, 1, 2

Status = Literal["ok", "regressed", "improved", "changed"]
_MARK = {"ok": "ok", "regressed": "REGRESSED", "improved": "IMPROVED", "changed": "CHANGED"}
_UPDATE = "update the baseline with --write"


@dataclass(frozen=True)
class Finding:
    """One compared item.

    ``item`` names it (``"seed"``, ``"variable false_negatives"``); ``baseline`` and ``run``
    are the two values (``None`` when absent); ``status`` is ``"ok"``, ``"regressed"``,
    ``"improved"`` or ``"changed"``; ``note`` says why, in words.
    """

    item: str
    baseline: object
    run: object
    status: Status
    note: str = ""

    def line(self) -> str:
        return (f"  {self.item:<28} baseline {_short(self.baseline):>10}  "
                f"run {_short(self.run):>10}  {_MARK[self.status]}"
                + (f"  ({self.note})" if self.note else ""))


@dataclass(frozen=True)
class CheckResult:
    """The outcome of :func:`check_run`: every finding, in report order, and what is known
    of where a difference comes from (``provenance``: lines, empty when the baseline was
    made by this code and these libraries)."""

    experiment: str
    baseline_path: str
    findings: tuple[Finding, ...]
    provenance: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return all(f.status == "ok" for f in self.findings)

    @property
    def exit_code(self) -> int:
        return EXIT_PASSED if self.ok else EXIT_CHANGED

    def count(self, status: Status) -> int:
        return sum(f.status == status for f in self.findings)

    def lines(self) -> list[str]:
        if self.ok:
            head = "check passed"
        else:
            parts = [f"{self.count(s)} {s}" for s in ("regressed", "improved", "changed")
                     if self.count(s)]
            head = "check FAILED (" + ", ".join(parts) + ")"
            if self.provenance:
                head += (": the baseline was not made by this code and these libraries, so "
                         "the differences may be theirs, not the detector's; review them and "
                         f"{_UPDATE}")
            elif not self.count("regressed") and not self.count("changed"):
                head += f": quality improved beyond tolerance; {_UPDATE}"
        return [f"{head}: {self.experiment} against {self.baseline_path}",
                *(f"  note: {p}" for p in self.provenance),
                *(f.line() for f in self.findings)]


def _short(value: object) -> str:
    if isinstance(value, list):
        return f"[{len(value)} items]" if len(value) > 3 else json.dumps(value)
    return "-" if value is None else str(value)


# --- reading and validating --------------------------------------------------------------

@dataclass(frozen=True)
class RunSummary:
    """What a check compares, read from a run folder; ``partial`` says why the run is
    partial ("" when it is complete)."""

    experiment: str
    seed: int
    frame_seeds: list[int]
    frames: int
    objects: int
    failures: list[str]
    metrics: dict[str, dict[str, int]]
    directions: dict[str, str]
    code: dict | None = None
    path: Path | None = None
    partial: str = ""


def read_run(run_dir: str | Path) -> RunSummary:
    """Read a recognition run through :func:`harness.runfolder.load_recognition_run`
    (the tables ``harness compare`` reads, validated the same way).

    Raises ``FileNotFoundError`` when a file is missing and ``ValueError`` when the run is
    not a recognition run, a file is damaged or the tables disagree, a metric column is
    missing, or a direction is other than ``"lower"`` / ``"higher"``. A run whose every
    task failed (an empty ``results.csv``) has no methods, zero frames and zero objects.
    """
    from harness.runfolder import load_recognition_run

    run = Path(run_dir)
    files = load_recognition_run(run)
    manifest = files.manifest
    missing = [k for k in ("experiment", "seed", "frame_seeds", "config") if k not in manifest]
    if missing:
        raise ValueError(f"{run / 'manifest.json'} lacks keys {missing}")
    config = manifest["config"]
    if not isinstance(config, dict) or not isinstance(config.get("metrics", {}), dict):
        raise ValueError(f"{run / 'manifest.json'}: 'config' must hold the experiment's "
                         "[metrics] table")
    directions = dict(config.get("metrics", {}))
    for metric, sense in directions.items():
        if sense not in ("lower", "higher"):
            raise ValueError(f"metric {metric!r} of the run must be 'lower' or 'higher' "
                             f"(is better), got {sense!r}")
    results = files.results
    metrics: dict[str, dict[str, int]] = {}
    frames = objects = 0
    if not results.empty:
        absent = sorted(set(directions) - set(results.columns))
        if absent:
            raise ValueError(f"results.csv of {str(run)!r} lacks the metric columns {absent}")
        # a metric of the run is the per-frame column summed over frames, per method
        table = results.groupby("method", sort=False)[list(directions)].sum()
        metrics = {str(m): {k: int(table.loc[m, k]) for k in directions} for m in table.index}
        per_frame = results.drop_duplicates(["seed", "scene_hash"])
        frames, objects = len(per_frame), int(per_frame["objects"].sum())
    failures = sorted(str(f.get("scene", f.get("scene_hash"))) for f in manifest.get(
        "failures", []) if not f.get("method"))
    code = manifest.get("code") if isinstance(manifest.get("code"), dict) else None
    return RunSummary(str(manifest["experiment"]), int(manifest["seed"]),
                      [int(s) for s in manifest["frame_seeds"]], frames, objects, failures,
                      metrics, directions, code, run, files.status.note)


def _count(value, name: str) -> int:
    return positive(value, name, integer=True, allow_zero=True)


def validate_tolerance(tolerance: object, *, name: str = "tolerance") -> dict[str, float]:
    """Return ``tolerance`` as ``{metric: finite non-negative number}``, or raise.

    ``ValueError`` when it is not a non-empty mapping or a value is NaN, infinite or
    negative; ``TypeError`` when a value is not a number.
    """
    if not isinstance(tolerance, Mapping) or not tolerance:
        raise ValueError(f"`{name}` must be a non-empty JSON object of per-metric "
                         f"tolerances, got {tolerance!r}")
    return {str(k): positive(v, f"{name}[{k!r}]", allow_zero=True)
            for k, v in tolerance.items()}


def validate_baseline(baseline: object, *, source: str = "baseline") -> dict:
    """Check a baseline's shape; return it with its tolerances as numbers.

    Raises ``ValueError`` naming the problem: not a JSON object (``[]``), a missing key, no
    methods in ``metrics`` (``{"metrics": {}}``), a method with no metrics, a metric value
    that is not a finite non-negative number, a metric without a tolerance (or a tolerance
    for no metric), a non-finite or negative tolerance.
    """
    if not isinstance(baseline, dict):
        raise ValueError(f"{source} must be a JSON object with keys {list(BASELINE_KEYS)}, "
                         f"got {type(baseline).__name__} {_short(baseline)}")
    missing = [k for k in BASELINE_KEYS if k not in baseline]
    if missing:
        raise ValueError(f"{source} lacks keys {missing}; write it again from a run with "
                         "`harness check RUN --baseline FILE --write`")
    metrics = baseline["metrics"]
    if not isinstance(metrics, dict) or not metrics:
        raise ValueError(f"{source} has no methods in 'metrics' ({metrics!r}); a baseline "
                         "must record at least one method")
    names: set[str] = set()
    for method, values in metrics.items():
        if not isinstance(values, dict) or not values:
            raise ValueError(f"{source}: method {method!r} has no metrics ({values!r})")
        for metric, v in values.items():
            # bool is an int to Python, never a count here
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                    or v < 0:
                raise ValueError(f"{source}: metric {method!r} {metric!r} must be a finite "
                                 f"non-negative number, got {v!r}")
            names.add(metric)
    tol = validate_tolerance(baseline["tolerance"], name=f"{source} tolerance")
    if names - set(tol):
        raise ValueError(f"{source} has no tolerance for metrics {sorted(names - set(tol))}")
    if set(tol) - names:
        raise ValueError(f"{source} has tolerances for metrics it does not record: "
                         f"{sorted(set(tol) - names)}")
    if not isinstance(baseline["experiment"], str) or not baseline["experiment"]:
        raise ValueError(f"{source}: 'experiment' must be a name, got "
                         f"{baseline['experiment']!r}")
    _count(baseline["seed"], f"{source} seed")
    for key in ("frames", "objects"):
        _count(baseline[key], f"{source} {key}")
    for key in ("frame_seeds", "failures"):
        if not isinstance(baseline[key], list):
            raise ValueError(f"{source}: {key!r} must be a list, got {baseline[key]!r}")
    return {**baseline, "tolerance": tol}


def load_baseline(path: str | Path) -> dict:
    """Read and validate a baseline file (see :func:`validate_baseline`)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no baseline file {str(p)!r}")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"baseline {str(p)!r} is not valid JSON: {exc}") from None
    return validate_baseline(data, source=f"baseline {str(p)!r}")


# --- writing and comparing ---------------------------------------------------------------

def make_baseline(run_dir: str | Path, tolerance: Mapping[str, float]) -> dict:
    """A baseline recording a run: experiment, seeds, frames, objects, failed tasks and
    every method's metrics, with ``tolerance`` (one finite non-negative number per metric
    of the experiment)."""
    run = read_run(run_dir)
    baseline = {"experiment": run.experiment, "seed": run.seed,
                "frame_seeds": run.frame_seeds, "frames": run.frames, "objects": run.objects,
                "failures": run.failures, "tolerance": dict(tolerance),
                "metrics": run.metrics, "made_with": _made_with(run)}
    validate_baseline(baseline, source=f"baseline from run {str(run_dir)!r}")
    return baseline


def _made_with(run: RunSummary) -> dict:
    """The run's code digest and libraries, and this machine's stage fingerprints when
    this machine's code is the run's (otherwise they would describe other code)."""
    from harness import stages
    from scenes.fingerprint import code_fingerprint

    code = run.code or {}
    out = {"code": code.get("digest"), "sources": code.get("sources"),
           "libraries": code.get("libraries"), "outcomes": outcomes_digest(run.path)}
    if code.get("digest") == code_fingerprint()["digest"]:
        out["stages"] = stages.stage_fingerprints()
    return out


def outcomes_digest(run_dir: str | Path) -> str | None:
    """SHA-256 (16 hex digits) of a run's ``outcomes.csv`` rows in a fixed order (by
    scene, object and method), so that two runs of one code on any machine compare
    exactly; ``None`` when the run has no such file."""
    import pandas as pd

    path = Path(run_dir) / "outcomes.csv"
    if not path.is_file():
        return None
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False)
    except pd.errors.EmptyDataError:
        table = pd.DataFrame()
    keys = [k for k in ("scene_hash", "object_id", "method") if k in table]
    text = table.sort_values(keys, kind="stable").to_csv(index=False) if keys else ""
    return hashlib.sha256(text.encode()).hexdigest()[:16]

def provenance(baseline: dict, run: RunSummary, *, numbers_differ: bool) -> list[str]:
    """Lines on where a difference between ``baseline`` and ``run`` may come from: other
    code, other libraries, or (with the same code and libraries, when ``numbers_differ``)
    the first stage whose numbers this machine computes differently."""
    made = baseline.get("made_with")
    if not isinstance(made, dict):
        return ["the baseline records nothing of the code and libraries that made it "
                "(written by an older harness)"]
    code = run.code or {}
    if not made.get("sources") or not code.get("sources"):
        return []  # a run or baseline written by hand: nothing is known either way
    lines = []
    if made.get("sources") != code.get("sources"):
        lines.append(f"the baseline was made by other code (sources {made.get('sources')}, "
                     f"this run's {code.get('sources')})")
    theirs, mine = made.get("libraries") or {}, code.get("libraries") or {}
    libs = [f"{k} {theirs.get(k)} -> {mine.get(k)}" for k in sorted(set(theirs) | set(mine))
            if theirs.get(k) != mine.get(k)]
    if libs:
        lines.append("the baseline was made with other libraries: " + ", ".join(libs))
    if lines or not numbers_differ:
        return lines
    if not isinstance(made.get("stages"), dict):
        return ["same code and libraries, but the baseline records no stage fingerprints "
                "to tell whether this machine computes other numbers"]
    from harness import stages

    first = stages.first_difference(stages.stage_fingerprints(), made["stages"])
    if first is None:
        return ["same code and libraries, and this machine computes every stage's numbers "
                "as the baseline's did: the difference is not explained by the machine"]
    return ["same code and libraries, but this machine computes other numbers than the "
            f"one that made the baseline: {first}"]


def _exact(item: str, base, got, note: str = "") -> Finding:
    if base == got:
        return Finding(item, base, got, "ok")
    return Finding(item, base, got, "changed", note or _UPDATE + " if this is intended")


def check_run(run_dir: str | Path, baseline_path: str | Path) -> CheckResult:
    """Compare a run with a baseline file; see the module docstring for the rules.

    Raises ``ValueError`` / ``TypeError`` / ``FileNotFoundError`` for invalid input (exit
    code 2); a returned result's :attr:`CheckResult.exit_code` is 0 or 1.
    """
    baseline = load_baseline(baseline_path)
    run = read_run(run_dir)
    if baseline["experiment"] != run.experiment:
        raise ValueError(f"baseline {str(baseline_path)!r} is for experiment "
                         f"{baseline['experiment']!r}, run {str(run_dir)!r} is "
                         f"{run.experiment!r}")
    unknown = sorted({m for v in baseline["metrics"].values() for m in v} - set(run.directions))
    if unknown:
        raise ValueError(f"baseline metrics {unknown} are not declared in the run's "
                         f"[metrics] ({sorted(run.directions)})")
    out = [Finding("run", "complete", "partial", "changed", run.partial)] if run.partial else []
    out += [_exact("seed", baseline["seed"], run.seed),
           _exact("frame_seeds", baseline["frame_seeds"], run.frame_seeds),
           _exact("frames", baseline["frames"], run.frames),
           _exact("objects", baseline["objects"], run.objects)]
    base_fail, run_fail = set(map(str, baseline["failures"])), set(run.failures)
    for scene in sorted(run_fail - base_fail):
        out.append(Finding(f"task {scene}", "done", "failed", "regressed",
                           "see failures in manifest.json"))
    for scene in sorted(base_fail - run_fail):
        out.append(Finding(f"task {scene}", "failed", "done", "improved", _UPDATE))
    if base_fail == run_fail:
        out.append(Finding("failed tasks", len(base_fail), len(run_fail), "ok"))
    tol = baseline["tolerance"]
    for method, expected in baseline["metrics"].items():
        if method not in run.metrics:
            out.append(Finding(f"{method}", "present", None, "changed",
                               "method missing from the run"))
            continue
        for metric, base in expected.items():
            got = run.metrics[method][metric]
            sense = run.directions[metric]
            worse = got - base if sense == "lower" else base - got
            t = tol[metric]
            note = f"tolerance {t:g}, {sense} is better"
            if abs(worse) <= t:
                status: Status = "ok"
            elif worse > 0:
                status = "regressed"
            else:
                status, note = "improved", f"{note}; {_UPDATE}"
            out.append(Finding(f"{method} {metric}", base, got, status, note))
    recorded = {m for v in baseline["metrics"].values() for m in v}
    for metric in sorted(set(run.directions) - recorded):
        out.append(Finding(f"metric {metric}", None, "declared", "changed",
                           f"the experiment declares a metric the baseline lacks; {_UPDATE}"))
    for method in sorted(set(run.metrics) - set(baseline["metrics"])):
        out.append(Finding(f"{method}", None, "present", "changed",
                           f"method not in the baseline; {_UPDATE}"))
    differ = any(f.status != "ok" for f in out)
    notes = provenance(baseline, run, numbers_differ=differ) if differ else []
    return CheckResult(run.experiment, str(baseline_path), tuple(out), tuple(notes))


def check(run_dir: str | Path, baseline_path: str | Path) -> tuple[bool, list[str]]:
    """``(passed, report lines)`` of :func:`check_run`."""
    result = check_run(run_dir, baseline_path)
    return result.ok, result.lines()


def check_exit_code(run_dir: str | Path, baseline_path: str | Path, *,
                    out: IO[str] | None = None, err: IO[str] | None = None) -> int:
    """Run a check, print its report to ``out`` (or the one-line error to ``err``) and
    return the exit code: 0 passed, 1 changed (regressed or improved beyond tolerance), 2
    invalid input."""
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    try:
        result = check_run(run_dir, baseline_path)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"harness check: error: {exc}", file=err)
        return EXIT_INVALID
    print("\n".join(result.lines()), file=out)
    return result.exit_code
