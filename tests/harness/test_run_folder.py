"""A run folder: owned by one config, locked, rebuilt from sound task files, resumable
after signals, and following the code that made it."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import psutil
import pytest
from filelock import FileLock

import harness.runner as runner
from harness.runner import RunFailed, run_experiment
from tests.limits import FIRST_TASK_S, PROCESS_S, STOP_S, WORKER_EXIT_S

ROOT = Path(__file__).parents[2]
TINY = """
include = "table1.toml"
name = "tiny"
[scenes]
count = {count}
seed = 7
[pipeline]
high_quantile = {q}
[[methods]]
name = "2.0"
sigma = 2.0
"""


def _toml(tmp_path: Path, count: int = 2, q: float = 0.7, name: str = "tiny.toml") -> Path:
    path = tmp_path / name
    path.write_text(TINY.format(count=count, q=q))
    return path


def _run(path, out, cache, **kw):
    return run_experiment(str(path), out=out, workers=1, cache_root=cache, quiet=True, **kw)


def test_another_config_on_the_same_folder_is_refused_and_force_replaces(tmp_path,
                                                                          frame_cache_root):
    out = tmp_path / "run"
    _run(_toml(tmp_path, q=0.7), out, frame_cache_root)
    rows = len(pd.read_csv(out / "results.csv"))
    with pytest.raises(ValueError, match=r"another config.*--force"):
        _run(_toml(tmp_path, q=0.75, name="other.toml"), out, frame_cache_root)
    assert len(pd.read_csv(out / "results.csv")) == rows  # nothing lost
    _run(_toml(tmp_path, q=0.75, name="other.toml"), out, frame_cache_root, force=True)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["pipeline"]["high_quantile"] == 0.75
    assert manifest["timings"]["tasks_reused"] == 0


def test_a_folder_in_use_is_refused(tmp_path, frame_cache_root):
    out = tmp_path / "busy"
    out.mkdir()
    with FileLock(str(out / ".lock")), pytest.raises(ValueError, match="another `harness run`"):
        _run(_toml(tmp_path), out, frame_cache_root)


def test_out_must_be_a_folder(tmp_path, frame_cache_root):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="existing file"):
        _run(_toml(tmp_path), tmp_path / "file", frame_cache_root)
    with pytest.raises(ValueError, match="empty string"):
        _run(_toml(tmp_path), "", frame_cache_root)


@pytest.mark.parametrize("damage", ["list", "no rows", "empty rows", "other frame", "truncated",
                                    "count edited", "spec edited"])
def test_a_task_file_failing_its_schema_is_computed_again(tmp_path, frame_cache_root, damage):
    out = tmp_path / "run"
    _run(_toml(tmp_path), out, frame_cache_root)
    before = pd.read_csv(out / "results.csv")
    task = sorted((out / "tasks").glob("*.json"))[0]
    data = json.loads(task.read_text())
    broken = {"list": "[1, 2]", "no rows": json.dumps({k: v for k, v in data.items()
                                                        if k != "rows"}),
              "empty rows": json.dumps({**data, "rows": []}),
              "other frame": json.dumps({**data, "scene_hash": "0" * 16}),
              "truncated": task.read_text()[:100],
              # a hand edit that keeps the file sound: only its checksum tells
              "count edited": json.dumps({**data, "rows": [
                  {**data["rows"][0], "false_positives": data["rows"][0]["false_positives"]
                   + 5}, *data["rows"][1:]]}),
              "spec edited": json.dumps({**data, "spec": {**data["spec"], "name": "x"}})}[damage]
    task.write_text(broken)
    _run(_toml(tmp_path), out, frame_cache_root)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["timings"]["tasks_run"] == 1 and manifest["timings"]["tasks_reused"] == 1
    after = pd.read_csv(out / "results.csv")
    stable = [c for c in before.columns if not c.startswith("time_")]
    pd.testing.assert_frame_equal(after[stable], before[stable])


def test_results_follow_the_code(tmp_path, frame_cache_root):
    """Edit a detector in a copy of the tree, rerun into the same folder: recomputed."""
    tree = tmp_path / "tree"
    for pkg in ("rangescale", "harness", "scenes", "reports"):
        shutil.copytree(ROOT / pkg, tree / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    toml = _toml(tmp_path, count=2)
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(tree), "RANGESCALE_CACHE": frame_cache_root}
    cmd = [sys.executable, "-m", "harness", "run", str(toml), "--out", str(out),
           "--workers", "1", "--quiet"]
    subprocess.run(cmd, check=True, env=env, cwd=tree, timeout=PROCESS_S, capture_output=True)
    first = json.loads((out / "manifest.json").read_text())
    a = pd.read_csv(out / "results.csv")
    detectors = tree / "rangescale" / "detectors.py"
    text = detectors.read_text()
    old = '"high_quantile": HIGH_QUANTILE if high_quantile is None else high_quantile,'
    edited = text.replace(old, '"high_quantile": 0.995,', 1)
    assert edited != text
    detectors.write_text(edited)
    subprocess.run(cmd, check=True, env=env, cwd=tree, timeout=PROCESS_S, capture_output=True)
    second = json.loads((out / "manifest.json").read_text())
    b = pd.read_csv(out / "results.csv")
    assert second["code"]["digest"] != first["code"]["digest"]
    assert second["timings"]["tasks_run"] == 2 and second["timings"]["tasks_reused"] == 0
    assert (b["candidates"].to_numpy() != a["candidates"].to_numpy()).any()


def test_the_first_tasks_failing_alike_stop_the_run_loudly(tmp_path, frame_cache_root,
                                                            monkeypatch):
    calls = []

    def broken(job):
        calls.append(job)
        raise ImportError("libfoo.so.1: cannot open shared object file")

    monkeypatch.setitem(runner.TASKS, "recognition", broken)
    out = tmp_path / "run"
    with pytest.raises(RunFailed) as info:
        _run(_toml(tmp_path, count=6), out, frame_cache_root)
    text = str(info.value)
    assert "first 3 tasks all failed alike" in text and "ImportError: libfoo" in text
    assert "Traceback" in text  # the last frames of the traceback are printed
    assert len(calls) == 3  # stopped: the other 3 frames were never tried
    assert json.loads((out / "manifest.json").read_text())["stopped_early"] is True


def _workers_of(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_a_signal_stops_every_worker_and_keeps_finished_tasks(tmp_path, frame_cache_root, sig):
    toml = _toml(tmp_path, count=6)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "harness", "run", str(toml), "--out", str(out),
           "--workers", "2", "--quiet"]
    env = {**os.environ, "RANGESCALE_CACHE": frame_cache_root}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, start_new_session=True)
    deadline = time.time() + FIRST_TASK_S
    while time.time() < deadline and not list((out / "tasks").glob("*.json")):
        time.sleep(0.1)
    workers = _workers_of(proc.pid)
    assert workers, "the run had no worker processes"
    proc.send_signal(sig)  # the parent only, not its process group
    _, err = proc.communicate(timeout=STOP_S)
    if sig != signal.SIGKILL:
        assert proc.returncode == 128 + sig, err
        assert "run the same command again to resume" in err and err.count("\n") == 1
    _gone, alive = psutil.wait_procs(workers, timeout=WORKER_EXIT_S)
    assert not alive, f"workers outlived the run: {alive}"
    kept = len(list((out / "tasks").glob("*.json")))
    assert kept >= 1
    subprocess.run(cmd, check=True, env=env, timeout=PROCESS_S, capture_output=True)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["timings"]["tasks_reused"] >= kept - 1  # at most one was mid-write
    assert len(manifest["tasks"]["finished"]) == 6


def test_a_report_reads_only_the_run_folder(tmp_path, frame_cache_root, monkeypatch):
    """No frame cache, no experiment file, no detector: the run folder is enough."""
    import scenes.cache
    from harness import pipeline
    from harness.reporting import report_run

    toml = _toml(tmp_path, count=2)
    out = tmp_path / "run"
    _run(toml, out, frame_cache_root)
    toml.unlink()
    monkeypatch.setenv("RANGESCALE_CACHE", str(tmp_path / "empty"))

    def forbidden(*args, **kwargs):
        raise AssertionError("the report computed something")

    monkeypatch.setattr(scenes.cache.FrameCache, "load", forbidden)
    monkeypatch.setattr(scenes.cache.FrameCache, "get", forbidden)
    monkeypatch.setattr(pipeline, "run_method", forbidden)
    monkeypatch.setattr(pipeline, "frame_range", forbidden)
    text = report_run(out).read_text()
    assert "| 2.0 |" in text
    assert (out / "detections.png").stat().st_size > 0  # figure data saved with the run
    assert (out / "report.html").stat().st_size > 0


def test_cache_verify_proves_a_runs_task_files(tmp_path, frame_cache_root, capsys):
    from harness.cli import main

    out = tmp_path / "run"
    _run(_toml(tmp_path), out, frame_cache_root)
    assert main(["cache", "verify", "--cache", str(tmp_path / "c"), "--run", str(out)]) == 0
    task = sorted((out / "tasks").glob("*.json"))[0]
    data = json.loads(task.read_text())
    data["rows"][0]["candidates"] += 3  # edited by hand, still sound JSON
    task.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(["cache", "verify", "--cache", str(tmp_path / "c"), "--run", str(out)]) == 1
    text = capsys.readouterr().out
    assert f"tasks/{task.stem}  bad" in text and "checksum" in text and "1 unsound" in text
