"""``harness run``: an experiment's tasks, cached per task, resumable, with a manifest.

Layout of a run folder::

    RUN/run.json              which experiment config owns the folder (written first)
    RUN/manifest.json         config, seeds, code fingerprint, versions, timings, tasks
    RUN/results.csv           the tidy table: one row per (frame, method)
    RUN/outcomes.csv          recognition: one row per (frame, object, method)
    RUN/false_positives.csv   recognition: one row per false positive
    RUN/tasks/<hash>.json     one finished frame (its rows, outcomes, candidates, figures)

A run folder belongs to one experiment config: a run with another config refuses it
(``force=True`` replaces it). A lock keeps two runs out of one folder at once. A task's
file is written atomically when it finishes, so a killed run loses only the tasks in
flight; the next run reuses a task file only when its checksum, schema, frame (its spec)
config hash and code fingerprint (:func:`scenes.fingerprint.code_fingerprint`) all
match, so results always come from today's code and a file edited by hand is computed
again. The tables are rebuilt from the task files every time.
"""

from __future__ import annotations

import json
import platform
import shutil
import signal
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from filelock import FileLock, Timeout

from harness.config import Experiment, load_experiment
from harness.executor import run_tasks
from harness.pipeline import check_methods, plugin_sources
from harness.real_pairs import PAIR_TASKS
from harness.runfolder import read_task_file
from harness.sandbox import DEFAULT_TIME_LIMIT, check_time_limit
from harness.tasks import TASKS, TaskJob, panel_frames
from scenes.fingerprint import code_fingerprint
from scenes.spec import SceneSpec
from scenes.store import atomic_write_bytes, atomic_write_text, check_root, sealed_json

#: Version of the task-file layout; files of another version are computed again.
TASK_SCHEMA = 3
#: Tables rebuilt from the task files: file name -> key in a task file.
TABLES = {"results.csv": "rows", "outcomes.csv": "outcomes",
          "false_positives.csv": "false_positives"}
#: Columns of the per-item tables, for the header of an empty one.
COLUMNS = {"outcomes.csv": ["seed", "experiment", "scene", "scene_hash", "frame_seed",
                            "clutter", "method", "object_id", "range_m", "yaw_deg", "los_angle_deg",
                            "object_pixels", "hit", "candidate", "hit_score",
                            "outline_coverage", "miss_cause", "truth_range_hit", "end_on",
                            "crop_box"],
           "false_positives.csv": ["seed", "experiment", "scene", "scene_hash", "frame_seed",
                                   "clutter", "method", "candidate", "x", "y", "range_m",
                                   "score"]}
#: The header of a recognition run's ``results.csv`` when no frame finished.
RESULT_HEADER = ["seed", "experiment", "scene", "scene_hash", "frame_seed", "clutter",
                 "method", "sigma", "objects", "candidates", "true_positives",
                 "false_negatives", "false_positives"]
#: A run stops early when its first tasks all fail with one error (a broken install,
#: not a bad frame): this many of them.
FAIL_FAST = 3


class RunFailed(RuntimeError):
    """Some tasks failed; everything else was written. The message says where and why."""


class RunInterrupted(KeyboardInterrupt):
    """A signal stopped the run; finished tasks are kept. ``signum`` is the signal."""

    def __init__(self, signum: int, message: str = ""):
        super().__init__(message)
        self.signum = signum


@dataclass(frozen=True)
class _Frame:
    seed: int
    spec: SceneSpec

    @property
    def key(self) -> str:
        return self.spec.content_hash()


def default_run_dir(name: str, seeds: Sequence[int]) -> Path:
    """``runs/NAME-sSEED``, or ``runs/NAME-sFIRST-LAST`` for several seeds."""
    label = str(seeds[0]) if len(seeds) == 1 else f"{seeds[0]}-{seeds[-1]}"
    return Path("runs") / f"{name}-s{label}"


def _versions() -> dict:
    from rangescale._dispatch import numpy_dispatch

    return {"python": platform.python_version(), **code_fingerprint()["libraries"],
            "numpy_avx512": numpy_dispatch()["avx512"]}


def _check_out(out: str | Path) -> Path:
    if str(out).strip() == "":
        raise ValueError("`--out` must name a folder, got an empty string")
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ValueError(f"`--out` {str(out)!r} is an existing file, not a folder")
    return path


def task_problem(data: object, frame: _Frame, config_hash: str, digest: str, *,
                 reuse: bool = True) -> str | None:
    """Why a task file cannot be used (``None`` when it can). For ``reuse`` (skipping the
    task), a file whose methods partly failed is not enough: they are tried again; for the
    tables, its other methods' results count."""
    if not isinstance(data, dict):
        return "not a JSON object"
    if data.get("schema") != TASK_SCHEMA:
        return f"schema {data.get('schema')!r}, expected {TASK_SCHEMA}"
    if data.get("config_hash") != config_hash:
        return "made by another config"
    if data.get("code") != digest:
        return "made by other code or library versions"
    if data.get("scene_hash") != frame.key or data.get("seed") != frame.seed:
        return "made for another frame"
    if data.get("spec") != json.loads(json.dumps(frame.spec.to_dict())):
        return "its spec is another frame's"
    for key in TABLES.values():
        rows = data.get(key)
        if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
            return f"`{key}` is not a list of records"
    if not data["rows"]:
        return "`rows` is empty"
    if reuse and data.get("method_errors"):
        return "some methods failed"
    if any(r.get("scene_hash") != frame.key for r in data["rows"]):
        return "rows of another frame"
    return None


def task_file_problem(path: str | Path) -> str | None:
    """Why a task file does not prove it is the task its name says (``None`` when it
    does): unreadable, checksum, schema, or a spec whose hash is not the file's name.
    What :func:`run_experiment` also checks on reuse, without the experiment."""
    path = Path(path)
    try:
        data = read_task_file(path)
        key = SceneSpec.from_dict(data.get("spec")).content_hash()
    except (TypeError, ValueError) as exc:
        return str(exc).splitlines()[0]
    if data.get("schema") != TASK_SCHEMA:
        return f"schema {data.get('schema')!r}, expected {TASK_SCHEMA}"
    if path.stem != key or data.get("scene_hash") != key:
        return "holds the task of another frame (its spec's hash is not its name)"
    return None


def _read_task(path: Path, frame: _Frame, config_hash: str, digest: str, *,
               reuse: bool = True) -> dict | None:
    try:
        data = read_task_file(path)
    except ValueError:
        return None
    problem = task_problem(data, frame, config_hash, digest, reuse=reuse)
    return data if problem is None else None


class _DamagedOwner(ValueError):
    """``run.json`` exists but does not say which config owns the folder."""


def _owner(run_dir: Path) -> dict | None:
    """The folder's ``run.json`` record (``None`` when there is none), or
    :class:`_DamagedOwner` naming the file and what is wrong with it."""
    owner = run_dir / "run.json"
    if not owner.exists() and not owner.is_symlink():
        return None
    why = None
    try:
        held = json.loads(owner.read_bytes())
    except OSError as exc:
        why = f"cannot be read ({exc.strerror})"
    except UnicodeDecodeError:
        why = "is not UTF-8 text"
    except ValueError as exc:
        why = f"is not valid JSON ({exc})"
    else:
        if not (isinstance(held, dict) and isinstance(held.get("experiment"), str)
                and isinstance(held.get("config_hash"), str)):
            why = "is not a run record (it lacks `experiment` or `config_hash`)"
    if why is not None:
        raise _DamagedOwner(f"{owner} {why}, so it does not say which config owns "
                            f"{run_dir}; remove it or choose another --out")
    return held


def _harness_run(run_dir: Path) -> str | None:
    """The experiment of a run of this harness found in ``run_dir`` by its manifest (a
    folder from before run folders were owned, or whose run.json was lost), else None."""
    try:
        manifest = json.loads((run_dir / "manifest.json").read_bytes())
    except (OSError, ValueError):
        return None
    ok = isinstance(manifest, dict) and isinstance(manifest.get("experiment"), str) and (
        "kind" in manifest and "config_hash" in manifest)
    return manifest["experiment"] if ok else None


#: What a run writes into its folder as folders, and the lock file.
_SUBFOLDERS = ("tasks", "figures")


def _claim_plan(run_dir: Path, exp: Experiment, force: bool) -> bool:
    """Whether ``run_dir`` can be this config's and must be emptied first; a
    ``ValueError`` (before anything is written) when it is refused.

    Refused: a folder of another config's run (unless ``force``), a damaged ``run.json``
    (unless ``force`` and the manifest shows a run of this harness), a lock or subfolder
    that is a symbolic link or not what it should be (unless ``force``, which removes the
    link, never what it points to), and, whatever ``force`` says, a non-empty folder that
    holds no run of this harness: ``force`` replaces runs, not other people's files.
    """
    if not run_dir.exists():
        return False
    odd = [p for p in (run_dir / n for n in _SUBFOLDERS)
           if p.is_symlink() or (p.exists() and not p.is_dir())]
    lock = run_dir / ".lock"
    if lock.is_symlink() or (lock.exists() and not lock.is_file()):
        odd.append(lock)
    try:
        held = _owner(run_dir)
    except _DamagedOwner:
        if not (force and _harness_run(run_dir)):
            raise
        return True
    if held is not None:
        if held["config_hash"] != exp.config_hash:
            if not force:
                raise ValueError(f"{run_dir} holds a run of another config "
                                 f"({held['experiment']}, config hash {held['config_hash']}, "
                                 f"this one is {exp.config_hash}); choose another --out or "
                                 "pass --force to replace it")
            return True
    elif any(p.name != ".lock" for p in run_dir.iterdir()):
        found = _harness_run(run_dir)
        if found is None:
            raise ValueError(f"{run_dir} is not empty and holds no run of this harness (no "
                             "run.json, no run manifest); refusing to use or empty it, even "
                             "with --force: choose another --out")
        if found != exp.name and not force:
            raise ValueError(f"{run_dir} holds a run of another experiment ({found}); "
                             "choose another --out or pass --force to replace it")
        return True  # a run from before run folders were owned
    if odd:
        if not force:
            raise ValueError(f"{odd[0]} is a symbolic link or not a folder of the run; "
                             "nothing is written outside the run folder: remove it or pass "
                             "--force to replace the run")
        return True
    return False


def _write_owner(run_dir: Path, exp: Experiment, state: str) -> None:
    """``run.json``: which config owns the folder, and whether a run is writing it
    (``"running"``: a run that stopped without a word, killed, left its folder so)."""
    atomic_write_text(run_dir / "run.json", json.dumps(
        {"experiment": exp.name, "config_hash": exp.config_hash, "state": state}, indent=1),
        inside=run_dir)


def _remove(p: Path) -> None:
    """Delete ``p``; a symbolic link is removed itself, never followed."""
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    else:
        p.unlink()


def _clear(run_dir: Path) -> None:
    """Empty a run folder (but its lock)."""
    for p in run_dir.iterdir():
        if p.name != ".lock" or p.is_symlink():
            _remove(p)


class _Signals:
    """SIGTERM (and SIGINT) raise :class:`RunInterrupted` in the main thread while active."""

    def __enter__(self):
        self.old = {}
        try:
            for s in (signal.SIGTERM, signal.SIGINT):
                self.old[s] = signal.signal(s, self._raise)
        except ValueError:  # not the main thread: leave signals alone
            pass
        return self

    @staticmethod
    def _raise(signum, _frame):
        raise RunInterrupted(signum)

    def __exit__(self, *exc):
        for s, h in self.old.items():
            signal.signal(s, h)
        return False


def run_experiment(experiment: str | Path, *, seed: int | None = None,
                   seeds: Sequence[int] | None = None, out: str | Path | None = None,
                   workers: int | None = None, dask: str | None = None,
                   cache_root: str | Path | None = None, quiet: bool = False,
                   force: bool = False, time_limit: float = DEFAULT_TIME_LIMIT) -> Path:
    """Run (or resume) an experiment on one seed or several; return the run folder.

    ``time_limit`` is the seconds each plug-in call may take (:mod:`harness.sandbox`);
    a call past it is that method's failure on that frame.

    Raises
    ------
    RunFailed
        After writing everything else, when tasks failed (or the run stopped early
        because its first tasks all failed alike).
    RunInterrupted
        On SIGINT or SIGTERM, after stopping the workers and writing what finished.
    ValueError
        For a bad experiment, a folder owned by another config, or a folder in use.
    """
    if seed is not None and seeds is not None:
        raise ValueError("give `seed` or `seeds`, not both")
    first = load_experiment(experiment, seed=seed)
    # The seeds of the command line, else the file's (`[scenes].seed` or `.seeds`).
    seed_list = tuple(seeds) if seeds is not None else tuple(first.seeds)
    if not seed_list:
        raise ValueError("`seeds` is empty")
    if first.pairs_dir is not None and len(seed_list) > 1:
        raise ValueError(f"experiment {first.name!r} reads pairs from {first.pairs_dir}, "
                         f"which have no seeds to vary; got seeds {list(seed_list)}")
    time_limit = check_time_limit(time_limit, "--time-limit")
    check_run_size(first, seed_list)
    exps = {s: load_experiment(experiment, seed=s) for s in seed_list}
    exp = exps[seed_list[0]]
    # Everything that can be refused is refused before anything is written: a plug-in
    # that cannot be imported, a cache that cannot serve, a folder that is not ours.
    check_methods(exp.methods, exp.pipeline)
    root = str(check_root(cache_root))
    run_dir = _check_out(out) if out is not None else default_run_dir(exp.name, seed_list)
    _claim_plan(run_dir, exp, force)
    run_dir.mkdir(parents=True, exist_ok=True)
    lock_path = run_dir / ".lock"
    if lock_path.is_symlink() or (lock_path.exists() and not lock_path.is_file()):
        _remove(lock_path)  # only with force (else refused above): the link, not its target
    had_lock = lock_path.exists()
    lock = FileLock(str(lock_path))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise ValueError(f"another `harness run` is using {run_dir}; wait for it or choose "
                         "another --out") from None
    try:
        try:
            clear = _claim_plan(run_dir, exp, force)  # again, now that no one else can
        except ValueError:
            lock.release()
            if not had_lock:
                lock_path.unlink(missing_ok=True)
            raise
        if clear:
            _clear(run_dir)
        _write_owner(run_dir, exp, "running")
        out_dir = _run(exps, seed_list, run_dir, experiment, workers, dask, root, quiet,
                       time_limit)
        _write_owner(run_dir, exp, "finished")
        return out_dir
    except (RunFailed, RunInterrupted):
        _write_owner(run_dir, exp, "finished")  # the manifest says what is missing
        raise
    finally:
        if lock.is_locked:
            lock.release()


def check_run_size(exp: Experiment, seeds: Sequence[int]) -> int:
    """The number of frames a run of ``exp`` over ``seeds`` makes, or ``ValueError``
    when it exceeds :data:`harness.config.MAX_FRAMES` (counted before any spec is built
    or anything written)."""
    from harness.config import MAX_FRAMES

    counts = exp.count if isinstance(exp.count, tuple) else (exp.count,)
    per_seed = sum(counts) * (len(exp.clutter) if exp.clutter else 1)
    total = per_seed * len(seeds)
    if total > MAX_FRAMES:
        raise ValueError(f"a run of {exp.name} over {len(seeds)} seed(s) makes {total} "
                         f"frames ({per_seed} per seed); at most {MAX_FRAMES} per run: give "
                         "fewer seeds or a smaller count")
    return total


def _run(exps: dict[int, Experiment], seed_list, run_dir: Path, source, workers, dask,
         root: str, quiet, time_limit: float) -> Path:
    exp = exps[seed_list[0]]
    code = {**code_fingerprint(), "plugins": plugin_sources(exp.methods, exp.pipeline)}
    # Plug-ins live outside the fingerprinted packages: their source counts too.
    digest = code["digest"] + (f"+{code['plugins']}" if code["plugins"] else "")
    frames = [_Frame(s, spec) for s in seed_list for spec in exps[s].scene_specs()]
    tasks_dir = run_dir / "tasks"
    tasks_dir.mkdir(exist_ok=True)

    def task_path(f: _Frame) -> Path:
        return tasks_dir / f"{f.key}.json"

    todo = [f for f in frames
            if _read_task(task_path(f), f, exp.config_hash, digest) is None]
    reused = len(frames) - len(todo)
    panels = {frames[i] for i in panel_frames(exp.kind, [f.spec for f in frames])}
    jobs = [TaskJob(exps[f.seed], f.spec, f.seed, root, artefacts=f in panels,
                    time_limit=time_limit) for f in todo]
    failures: list[dict] = []
    interrupted: RunInterrupted | None = None
    stopped_early = False
    peak_mb = 0.0
    t0 = time.perf_counter()
    with _Signals():
        try:
            task = PAIR_TASKS[exp.kind] if exp.pairs_dir is not None else TASKS[exp.kind]
            results = run_tasks(task, jobs, workers=workers, dask=dask, desc=exp.name,
                                quiet=quiet)
            try:
                for n, (i, result, err) in enumerate(results, start=1):
                    f = todo[i]
                    if err is not None:
                        failures.append({"scene": f.spec.name, "scene_hash": f.key,
                                         "seed": f.seed, **err.as_dict()})
                        if _all_alike(failures, n, len(todo)):
                            stopped_early = True
                            break
                        continue
                    for m, text in result.get("method_errors", {}).items():
                        failures.append({"scene": f.spec.name, "scene_hash": f.key,
                                         "seed": f.seed, "method": m, "type": "MethodError",
                                         "message": text, "traceback": ""})
                    names = _write_figures(run_dir, result.pop("figures", {}))
                    peak_mb = max(peak_mb, float(result.get("peak_rss_mb", 0.0)))
                    atomic_write_text(task_path(f), sealed_json(
                        {"schema": TASK_SCHEMA, "config_hash": exp.config_hash,
                         "code": digest, "scene": f.spec.name, "scene_hash": f.key,
                         "seed": f.seed, "spec": f.spec.to_dict(), "figures": names,
                         "outcomes": [], "false_positives": [], **result}), inside=run_dir)
            finally:
                results.close()  # stops the workers when the loop ended early
        except RunInterrupted as exc:
            interrupted = exc
        except KeyboardInterrupt:
            interrupted = RunInterrupted(signal.SIGINT)
    elapsed = time.perf_counter() - t0

    finished = _write_tables(run_dir, frames, task_path, exp.config_hash, digest,
                             recognition=exp.kind == "recognition")
    if exp.kind == "edges" and finished:
        _edge_summary(run_dir, exp)
    if exp.kind == "recognition" and finished:
        _recognition_summary(run_dir)
    failed_keys = {f["scene_hash"] for f in failures}
    manifest = {
        "experiment": exp.name, "kind": exp.kind, "experiment_source": str(source),
        "version": exp.version, "config": exp.raw, "config_hash": exp.config_hash,
        "methods": [m.name for m in exp.methods], "metrics": dict(exp.metrics),
        "bank_sigmas": list(exp.pipeline.bank.sigmas),
        "evaluation": asdict(exp.evaluation),
        "seed": seed_list[0], "seeds": list(seed_list),
        "frame_seeds": [f.spec.seed for f in frames], "scenes": [f.spec.name for f in frames],
        "tasks": {"expected": [f.key for f in frames], "finished": finished,
                  "failed": sorted(failed_keys),
                  "missing": [f.key for f in frames
                              if f.key not in finished and f.key not in failed_keys]},
        "code": code, "git_revision": code["git_revision"], "packages": _versions(),
        "executor": {**({"dask": dask} if dask else {"workers": workers}),
                     "time_limit_s": time_limit},
        "timings": {"wall_s": round(elapsed, 3), "tasks_run": len(todo) - len(failures),
                    "tasks_reused": reused,
                    "peak_worker_memory_mb": round(peak_mb, 1) if peak_mb else None},
        "failures": failures, "stopped_early": stopped_early,
        "interrupted": interrupted is not None, "frame_cache": root,
    }
    if finished:
        from harness.reporting import write_summaries

        manifest["summaries"] = write_summaries(run_dir, manifest)
    atomic_write_text(run_dir / "manifest.json", json.dumps(manifest, indent=1, default=str),
                      inside=run_dir)
    if interrupted is not None:
        raise RunInterrupted(interrupted.signum,
                             f"interrupted; {len(finished)} of {len(frames)} tasks are kept "
                             f"in {run_dir}; run the same command again to resume")
    if failures:
        raise RunFailed(_failure_text(failures, len(frames), run_dir, stopped_early))
    return run_dir


def _all_alike(failures: list[dict], completed: int, total: int) -> bool:
    """True when the first FAIL_FAST completed tasks all failed with one error."""
    k = min(FAIL_FAST, total)
    if completed != k or len(failures) != k or k < 2:
        return False
    return len({(f["type"], f["message"]) for f in failures}) == 1 and k < total


def _failure_text(failures: list[dict], total: int, run_dir: Path, stopped: bool) -> str:
    """The run's failures: tasks that failed whole, then each method that failed, in one
    line naming it (its first error, and on how many frames)."""
    tasks = [f for f in failures if not f.get("method")]
    methods: dict[str, list[dict]] = {}
    for f in failures:
        if f.get("method"):
            methods.setdefault(f["method"], []).append(f)
    parts = []
    if tasks:
        names = ", ".join(x["scene"] or x["scene_hash"] for x in tasks[:5])
        parts.append(f"the first {len(tasks)} tasks all failed alike; stopped the run "
                     f"({names})" if stopped else f"{len(tasks)} of {total} tasks failed "
                     f"({names})")
    if methods:
        parts.append(f"{len(methods)} method(s) failed: " + ", ".join(
            f"{m} on {len(fs)} of {total} frames" for m, fs in methods.items()))
    lines = [f"{'; '.join(parts)}; the others are kept in {run_dir}"]
    if tasks:
        f = tasks[0]
        lines.append(f"  first failure, {f['scene'] or f['scene_hash']}: {f['type']}: "
                     f"{f['message']}")
        lines += ["    " + line for line in f.get("traceback", "").splitlines()]
    for fs in methods.values():
        lines.append(f"  {fs[0]['message']}")
    return "\n".join(lines)


def _edge_summary(run_dir: Path, exp: Experiment) -> None:
    """ODS / OIS / AP per method over the run's frames (``edge_summary.json``), computed
    once when the run is made so that a report only reads it."""
    from harness.edge_eval import benchmark

    results = pd.read_csv(run_dir / "results.csv", dtype={"method": str})
    if "sweep" not in results:  # real pairs: no ground truth, no sweep
        return
    out = {}
    for m, sub in results.groupby("method", sort=False):
        counts = [json.loads(x) for x in sub["sweep"]]
        out[m] = benchmark([np.asarray(c) for c in counts], exp.evaluation.thresholds)
    atomic_write_text(run_dir / "edge_summary.json", json.dumps(out, indent=1), inside=run_dir)


def _recognition_summary(run_dir: Path) -> None:
    """Intervals and paired tests per method (``table1_stats.csv``), from the per-object
    tables, computed once when the run is made."""
    from harness.summary import recognition_stats

    outcomes = pd.read_csv(run_dir / "outcomes.csv", dtype={"method": str})
    fps = pd.read_csv(run_dir / "false_positives.csv", dtype={"method": str})
    if outcomes.empty:
        return
    atomic_write_text(run_dir / "table1_stats.csv",
                      recognition_stats(outcomes, fps).to_csv(index=False), inside=run_dir)


def _write_figures(run_dir: Path, figures: dict[str, bytes]) -> list[str]:
    for name, data in figures.items():
        atomic_write_bytes(run_dir / "figures" / name, data, inside=run_dir)
    return sorted(figures)


def _write_tables(run_dir: Path, frames, task_path, config_hash: str, digest: str, *,
                  recognition: bool) -> list[str]:
    """Rebuild every table from the sound task files of ``frames``; return their keys.

    Recognition runs always get ``outcomes.csv`` and ``false_positives.csv`` (a run with
    no false positive has a header-only file); other kinds only ``results.csv``, and the
    per-item tables when their tasks give outcomes (the holes experiment's matchers)."""
    parts: dict[str, list[dict]] = {name: [] for name in TABLES}
    finished = []
    for f in frames:
        data = _read_task(task_path(f), f, config_hash, digest, reuse=False)
        if data is None:
            continue
        finished.append(f.key)
        for name, key in TABLES.items():
            parts[name].extend({"seed": f.seed, **r} for r in data[key])
    items = recognition or bool(parts["outcomes.csv"])
    for name, rows in parts.items():
        if name == "results.csv" or items:
            table = pd.DataFrame(rows)
            if table.empty and recognition:  # a header, so that readers see the table
                table = pd.DataFrame(columns=COLUMNS.get(name, RESULT_HEADER))
            atomic_write_text(run_dir / name, table.to_csv(index=False), inside=run_dir)
        else:
            (run_dir / name).unlink(missing_ok=True)
    return finished


def exit_code(exc: BaseException) -> int:
    """The process exit code for an exception from :func:`run_experiment`."""
    if isinstance(exc, RunInterrupted):
        return 128 + int(exc.signum)
    return 1 if isinstance(exc, RunFailed) else 2


