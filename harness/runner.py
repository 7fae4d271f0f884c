"""``harness run``: an experiment's tasks, cached per task, resumable, with a manifest.

Layout of a run directory::

    RUN/manifest.json         config, seeds, git revision, versions, timings, failures
    RUN/results.csv           the tidy table: one row per (scene, method)
    RUN/tasks/<hash>.json     one finished task (its rows and candidates)

A task's file is written atomically when it finishes, so a killed run loses only the
tasks in flight and the next run with the same experiment skips what is done. Tasks whose
file was made by a different configuration are recomputed.
"""

from __future__ import annotations

import json
import platform
import subprocess
import time
from importlib import metadata
from pathlib import Path

import pandas as pd

from harness.config import load_experiment
from harness.executor import run_tasks
from harness.tasks import (
    corners_task,
    edges_task,
    holes_task,
    recognition_task,
    salience_task,
)
from scenes.cache import FrameCache
from scenes.frame import atomic_write_text

_PACKAGES = ("numpy", "scipy", "opencv-python-headless", "scikit-image", "pandas", "trimesh",
             "pyrender", "PyOpenGL")


#: The task function of each experiment kind.
TASKS = {"recognition": recognition_task, "edges": edges_task, "corners": corners_task,
         "salience": salience_task, "holes": holes_task}


def _git_revision() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, timeout=10)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _versions() -> dict:
    out = {"python": platform.python_version()}
    for p in _PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    return out


def default_run_dir(name: str, seed: int) -> Path:
    return Path("runs") / f"{name}-s{seed}"


def run_experiment(experiment: str, *, seed: int | None = None, out: str | Path | None = None,
                   workers: int | None = None, dask: str | None = None,
                   cache_root: str | Path | None = None, quiet: bool = False) -> Path:
    """Run (or resume) an experiment; return the run directory.

    Raises ``RuntimeError`` naming the failed tasks after writing everything else, when
    any task failed.
    """
    exp = load_experiment(experiment, seed=seed)
    run_dir = Path(out) if out is not None else default_run_dir(exp.name, exp.seed)
    tasks_dir = run_dir / "tasks"
    tasks_dir.mkdir(parents=True, exist_ok=True)
    cache = FrameCache(cache_root) if cache_root is not None else FrameCache()
    specs = exp.scene_specs()
    overrides = {"seed": exp.seed}
    config_hash = exp.config_hash

    def task_path(spec) -> Path:
        return tasks_dir / f"{spec.content_hash()}.json"

    todo, done = [], 0
    for spec in specs:
        p = task_path(spec)
        if p.exists():
            try:
                if json.loads(p.read_text()).get("config_hash") == config_hash:
                    done += 1
                    continue
            except (OSError, ValueError):
                pass
        todo.append(spec)
    t0 = time.perf_counter()
    failures = []
    jobs = [(experiment, overrides, s.to_dict(), str(cache.root)) for s in todo]
    task = TASKS[exp.kind]
    for i, result, err in run_tasks(task, jobs, workers=workers, dask=dask,
                                    desc=exp.name, quiet=quiet):
        spec = todo[i]
        if err:
            failures.append({"scene": spec.name, "scene_hash": spec.content_hash(),
                             "error": err})
            continue
        atomic_write_text(task_path(spec), json.dumps(
            {"config_hash": config_hash, "scene": spec.name, **result}))
    elapsed = time.perf_counter() - t0

    rows, task_times = [], []
    for spec in specs:
        p = task_path(spec)
        if p.exists():
            data = json.loads(p.read_text())
            if data.get("config_hash") == config_hash:
                rows.extend(data["rows"])
    table = pd.DataFrame(rows)
    atomic_write_text(run_dir / "results.csv", table.to_csv(index=False))
    if not table.empty and "time_method_s" in table:
        task_times = table.groupby("scene")["time_method_s"].sum().tolist()
    manifest = {
        "experiment": exp.name, "kind": exp.kind, "experiment_source": str(experiment),
        "version": exp.version,
        "config": exp.raw, "config_hash": config_hash, "seed": exp.seed,
        "frame_seeds": [s.seed for s in specs], "scenes": [s.name for s in specs],
        "git_revision": _git_revision(), "packages": _versions(),
        "executor": {"dask": dask} if dask else {"workers": workers},
        "timings": {"wall_s": round(elapsed, 3), "tasks_run": len(todo) - len(failures),
                    "tasks_reused": done, "method_s_total": round(sum(task_times), 3)},
        "failures": failures, "frame_cache": str(cache.root),
    }
    atomic_write_text(run_dir / "manifest.json", json.dumps(manifest, indent=1, default=str))
    if failures:
        names = ", ".join(f["scene"] for f in failures[:5])
        raise RuntimeError(f"{len(failures)} of {len(specs)} tasks failed ({names}); the "
                           f"others are in {run_dir}; see manifest.json")
    return run_dir
