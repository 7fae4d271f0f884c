"""A recognition run folder read back and validated once, for everything that reads one.

``harness check``, ``harness compare`` and ``harness report`` read the same files through
:func:`load_recognition_run`: the manifest, whether the run is complete
(:func:`reports._io.run_status`), and the three tables, each checked on its own (columns,
types, no row twice) and against each other: every frame and method of
``results.csv`` has as many rows in ``outcomes.csv`` as it has objects, as many misses as
its ``false_negatives`` and as many rows in ``false_positives.csv`` as its
``false_positives``, and the frames are those the manifest lists as finished. So a table
that was deleted, truncated, emptied, duplicated or garbled is one error naming the file
and what is wrong, whichever command reads it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from reports._io import partial_note, read_manifest, run_status
from scenes.store import unseal

OUTCOME_COLUMNS = ("experiment", "seed", "scene", "scene_hash", "frame_seed", "method",
                   "object_id", "range_m", "yaw_deg", "los_angle_deg", "hit", "candidate")
FALSE_POSITIVE_COLUMNS = ("experiment", "seed", "scene", "scene_hash", "frame_seed", "method",
                          "candidate", "x", "y", "range_m")
RESULT_COLUMNS = ("seed", "scene_hash", "method", "objects", "false_negatives",
                  "false_positives")
#: Count columns of ``results.csv``: whole numbers >= 0 where present.
COUNT_COLUMNS = ("objects", "false_negatives", "false_positives", "true_positives",
                 "candidates")
FRAME = ["seed", "scene_hash"]
OBJECT = ["seed", "scene_hash", "object_id"]
_DTYPES = {"method": str, "scene": str, "scene_hash": str, "object_id": str,
           "experiment": str}


class PartialRun(ValueError):
    """A run that did not finish was given where a complete one is needed."""


@dataclass(frozen=True)
class RunStatus:
    """Whether a run is complete and, if not, why (``reasons``, one phrase each)."""

    reasons: tuple[str, ...]
    note: str

    @property
    def complete(self) -> bool:
        return not self.reasons


@dataclass(frozen=True)
class RunFiles:
    """A recognition run's manifest, status and validated tables."""

    path: Path
    manifest: dict
    status: RunStatus
    results: pd.DataFrame
    outcomes: pd.DataFrame
    false_positives: pd.DataFrame

    @property
    def methods(self) -> list[str]:
        return list(dict.fromkeys(self.outcomes["method"]))


def read_task_file(path: str | Path) -> dict:
    """A task file's content after its checksum (``ValueError`` in one line when it is
    unreadable, unsealed, or edited or damaged since it was written)."""
    path = Path(path)
    try:
        data = json.loads(path.read_bytes())
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc.strerror})") from None
    except ValueError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})".splitlines()[0]) from None
    return unseal(data, source=str(path))


def status_of(run_dir: str | Path, manifest: Mapping) -> RunStatus:
    """The :class:`RunStatus` of a run folder whose manifest is ``manifest``."""
    return RunStatus(tuple(run_status(run_dir, dict(manifest))),
                     partial_note(run_dir, dict(manifest)))


def read_table(path: Path, columns: Sequence[str]) -> pd.DataFrame:
    """A CSV table of a run, or one line naming the file and what is wrong with it:
    missing, empty, not UTF-8, not CSV, or lacking ``columns``."""
    if not path.is_file():
        raise FileNotFoundError(f"no {path.name} in run folder {str(path.parent)!r} (a "
                                "recognition run writes it)")
    try:
        table = pd.read_csv(path, dtype=_DTYPES, keep_default_na=False, na_values=[""],
                            encoding="utf-8")
    except pd.errors.EmptyDataError:
        raise ValueError(f"{path} is damaged: empty, not even a header (run the "
                         "experiment again to rebuild it)") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is damaged: not UTF-8 text (offset {exc.start})") from None
    except (pd.errors.ParserError, ValueError) as exc:
        raise ValueError(f"{path} is damaged: not a readable table "
                         f"({exc})".splitlines()[0]) from None
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise ValueError(f"{path} is damaged or not this table: it lacks columns {missing}")
    return table


def as_hits(table: pd.DataFrame, name: str) -> pd.DataFrame:
    """``table`` with ``method``, ``scene_hash``, ``object_id`` and ``scene`` as strings
    and ``hit`` as bool (when present), or ``ValueError`` for a ``hit`` that is not."""
    table = table.copy()
    for c in ("method", "scene_hash", "object_id", "scene"):
        if c in table:
            table[c] = table[c].astype(str)
    if "hit" in table:
        hit = table["hit"]
        if hit.dtype != bool:
            text = hit.astype(str).str.lower()
            ok = {"true", "false", "1", "0"}
            if not text.isin(list(ok)).all():
                raise ValueError(f"{name}: column 'hit' must be boolean, got values "
                                 f"{sorted(set(text) - ok)[:3]}")
            table["hit"] = text.isin(["true", "1"])
    return table


def _counts(results: pd.DataFrame, name: str) -> pd.DataFrame:
    for c in COUNT_COLUMNS:
        if c not in results:
            continue
        values = pd.to_numeric(results[c], errors="coerce")
        bad = values.isna() | (values < 0) | (values % 1 != 0)
        if bad.any():
            i = int(bad.to_numpy().nonzero()[0][0])
            raise ValueError(f"{name} is damaged: column {c!r} must hold whole numbers >= 0, "
                             f"got {results[c].iloc[i]!r} (row {i + 2})")
        results[c] = values.astype(int)
    return results


def _no_twice(table: pd.DataFrame, key: list[str], name: str, what: str) -> None:
    twice = table.duplicated(key)
    if twice.any():
        row = table[twice].iloc[0]
        raise ValueError(f"{name} is damaged: {what} " + ", ".join(
            f"{k} {row[k]}" for k in key) + f" appears twice ({int(twice.sum())} rows "
            "repeated)")


def _agree(results: pd.DataFrame, outcomes: pd.DataFrame, fps: pd.DataFrame,
           run: Path) -> None:
    """The per-item tables against ``results.csv``, frame by frame and method by method."""
    key = [*FRAME, "method"]
    expect = results.set_index(key)[["objects", "false_negatives", "false_positives"]]
    got = pd.DataFrame({
        "objects": outcomes.groupby(key).size(),
        "false_negatives": (~outcomes["hit"]).groupby([outcomes[k] for k in key]).sum(),
    }).reindex(expect.index.union(outcomes.set_index(key).index), fill_value=0)
    got["false_positives"] = fps.groupby(key).size().reindex(got.index, fill_value=0)
    stray = fps.set_index(key).index.difference(expect.index)
    if len(stray):
        seed, scene, method = stray[0]
        raise ValueError(f"{run / 'false_positives.csv'} does not agree with results.csv: "
                         f"it has false positives of method {method!r} on frame {scene} "
                         f"(seed {seed}), which results.csv does not hold")
    expect = expect.reindex(got.index)
    for col, table in (("objects", "outcomes.csv"), ("false_negatives", "outcomes.csv"),
                       ("false_positives", "false_positives.csv")):
        off = expect[col].isna() | (expect[col] != got[col])
        if off.any():
            seed, scene, method = off[off].index[0]
            want = expect.loc[(seed, scene, method), col]
            raise ValueError(
                f"{run / table} does not agree with results.csv ({int(off.sum())} frame "
                f"and method pairs differ): on frame {scene} (seed {seed}) method "
                f"{method!r} has {col} {'none' if pd.isna(want) else int(want)} in "
                f"results.csv and {int(got.loc[(seed, scene, method), col])} in {table}")


def load_recognition_run(run_dir: str | Path) -> RunFiles:
    """Read and validate a recognition run folder (see the module docstring).

    Raises
    ------
    FileNotFoundError
        For a missing folder or file, naming it.
    ValueError
        In one line naming the file and what is wrong: damaged JSON or CSV, a run of
        another kind, missing columns, a row twice, counts that are not whole numbers, or
        tables that disagree with each other or with the manifest.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise FileNotFoundError(f"no run folder {str(run)!r}")
    manifest = read_manifest(run)
    kind = manifest.get("kind", "recognition")
    if kind != "recognition":
        raise ValueError(f"{str(run)!r} is a {kind!r} run; this reads recognition runs")
    results = as_hits(read_table(run / "results.csv", RESULT_COLUMNS),
                      str(run / "results.csv"))
    results = _counts(results, str(run / "results.csv"))
    outcomes = as_hits(read_table(run / "outcomes.csv", OUTCOME_COLUMNS),
                       str(run / "outcomes.csv"))
    fps = as_hits(read_table(run / "false_positives.csv", FALSE_POSITIVE_COLUMNS),
                  str(run / "false_positives.csv"))
    _no_twice(results, [*FRAME, "method"], str(run / "results.csv"), "the row of")
    _no_twice(outcomes, [*OBJECT, "method"], str(run / "outcomes.csv"), "the outcome of")
    _no_twice(fps, [*FRAME, "method", "candidate"], str(run / "false_positives.csv"),
              "the false positive of")
    _agree(results, outcomes, fps, run)
    tasks = manifest.get("tasks")
    if isinstance(tasks, dict) and isinstance(tasks.get("finished"), list):
        finished, held = set(map(str, tasks["finished"])), set(results["scene_hash"])
        if held != finished:
            extra = sorted(held - finished) or sorted(finished - held)
            raise ValueError(f"{run / 'results.csv'} does not agree with manifest.json: it "
                             f"holds {len(held)} frames, the manifest lists {len(finished)} "
                             f"as finished (first differing: {extra[0]})")
    return RunFiles(run, manifest, status_of(run, manifest), results, outcomes, fps)


def require_complete(files: RunFiles, *, allow_partial: bool, what: str) -> None:
    """:class:`PartialRun` (one line) when the run is partial and ``allow_partial`` is
    false; ``what`` names the command that refuses it."""
    if not files.status.complete and not allow_partial:
        raise PartialRun(f"{files.path} is a partial run ({'; '.join(files.status.reasons)});"
                         f" {what} refuses partial runs: finish it (run the same command "
                         "again) or pass --allow-partial")
