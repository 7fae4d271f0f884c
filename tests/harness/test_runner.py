"""The runner end to end on a tiny experiment: local vs Dask, resume, failures, check."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

import harness.runner as runner
from harness.check import check, make_baseline
from harness.runner import run_experiment
from tests.limits import PROCESS_S, SHORT_S

TINY = """
include = "table1.toml"
name = "tiny"
[scenes]
count = 3
seed = 7
[[methods]]
name = "2.0"
sigma = 2.0
[[methods]]
name = "variable"
sigma = "variable"
"""
# Arrays replace: the methods above are the only ones.

STABLE = ["scene", "method", "candidates", "true_positives", "false_negatives",
          "false_positives", "range_m"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("runner")
    path = root / "tiny.toml"
    path.write_text(TINY)
    cache = root / "cache"
    out = run_experiment(str(path), out=root / "local", workers=1, cache_root=cache, quiet=True)
    return path, cache, out


def test_local_run_writes_results_and_manifest(tiny):
    _, _, out = tiny
    results = pd.read_csv(out / "results.csv", dtype={"method": str})
    assert len(results) == 3 * 2
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["experiment"] == "tiny" and manifest["seed"] == 7
    assert len(manifest["frame_seeds"]) == 3 and manifest["failures"] == []
    assert manifest["packages"]["numpy"]


def test_rerun_reuses_every_task(tiny):
    path, cache, out = tiny
    run_experiment(str(path), out=out, workers=1, cache_root=cache, quiet=True)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["timings"]["tasks_reused"] == 3 and manifest["timings"]["tasks_run"] == 0


def test_dask_cluster_gives_the_local_results(tiny, tmp_path):
    distributed = pytest.importorskip("distributed")
    path, cache, out = tiny
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask_out = run_experiment(str(path), out=tmp_path / "dask", dask=cluster.scheduler_address,
                                  cache_root=cache, quiet=True)
    a = pd.read_csv(out / "results.csv", dtype={"method": str})[STABLE]
    b = pd.read_csv(dask_out / "results.csv", dtype={"method": str})[STABLE]
    pd.testing.assert_frame_equal(a, b)


def test_a_failing_task_is_recorded_and_the_others_kept(tiny, tmp_path, monkeypatch):
    path, cache, _ = tiny
    real = runner.TASKS["recognition"]

    def flaky(job):
        if job.spec.name.endswith("/01"):
            raise ValueError("boom on purpose")
        return real(job)

    monkeypatch.setitem(runner.TASKS, "recognition", flaky)
    with pytest.raises(RuntimeError, match="1 of 3 tasks failed"):
        run_experiment(str(path), out=tmp_path / "flaky", workers=1, cache_root=cache,
                       quiet=True)
    manifest = json.loads((tmp_path / "flaky" / "manifest.json").read_text())
    f = manifest["failures"][0]
    assert (f["type"], f["message"], f["scene"]) == ("ValueError", "boom on purpose", "table1/01")
    assert "boom on purpose" in f["traceback"]  # the last frames of the traceback are kept
    assert manifest["tasks"]["failed"] == [f["scene_hash"]]
    results = pd.read_csv(tmp_path / "flaky" / "results.csv")
    assert results["scene"].nunique() == 2


def test_killed_run_resumes_without_recomputing(tiny, tmp_path):
    path, cache, out = tiny
    run_dir = tmp_path / "killed"
    cmd = [sys.executable, "-m", "harness", "run", str(path), "--out", str(run_dir),
           "--cache", str(cache), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and not list((run_dir / "tasks").glob("*.json")):
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = len(list((run_dir / "tasks").glob("*.json")))
    assert 1 <= finished
    subprocess.run(cmd, check=True, timeout=PROCESS_S)
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["timings"]["tasks_reused"] == finished
    assert manifest["timings"]["tasks_run"] == 3 - finished
    a = pd.read_csv(out / "results.csv", dtype={"method": str})[STABLE]
    b = pd.read_csv(run_dir / "results.csv", dtype={"method": str})[STABLE]
    pd.testing.assert_frame_equal(a, b)


def test_check_passes_on_its_baseline_and_fails_when_degraded(tiny, tmp_path):
    _, _, out = tiny
    base = tmp_path / "baseline.json"
    base.write_text(json.dumps(make_baseline(out, {"false_negatives": 0,
                                                   "false_positives": 1})))
    ok, lines = check(out, base)
    assert ok, lines
    # Degrade the run consistently: its tables are read and checked against each other.
    degraded = tmp_path / "degraded"
    shutil.copytree(out, degraded)
    results = pd.read_csv(out / "results.csv", dtype={"method": str})
    fps = pd.read_csv(out / "false_positives.csv", dtype={"method": str})
    outcomes = pd.read_csv(out / "outcomes.csv", dtype={"method": str})
    var = results["method"] == "variable"
    results.loc[var, "false_positives"] += 1
    extra = results.loc[var, [c for c in fps.columns if c in results.columns
                              and c != "range_m"]].assign(candidate=999, x=0.0, y=0.0,
                                                          range_m=10.0)
    i = results.index[results["false_negatives"] < results["objects"]][0]
    results.loc[i, "false_negatives"] += 1
    key = ["seed", "scene_hash", "method"]
    hit = outcomes.index[(outcomes[key] == results.loc[i, key]).all(axis=1) & outcomes["hit"]]
    outcomes.loc[hit[0], "hit"] = False
    results.to_csv(degraded / "results.csv", index=False)
    pd.concat([fps, extra]).to_csv(degraded / "false_positives.csv", index=False)
    outcomes.to_csv(degraded / "outcomes.csv", index=False)
    ok, lines = check(degraded, base)
    assert not ok
    text = "\n".join(lines)
    assert any("variable" in line and "REGRESSED" in line for line in lines), text


def test_unknown_experiment_lists_shipped(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "harness", "run", "tabel1", "--out",
                           str(tmp_path)], capture_output=True, text=True, timeout=SHORT_S)
    assert proc.returncode == 2
    assert "did you mean 'table1'" in proc.stderr and proc.stderr.count("\n") == 1


@pytest.mark.parametrize("workers", [2, 3])
def test_a_task_that_kills_its_worker_costs_only_itself(workers):
    """A segfault or the OOM killer breaks the whole process pool: the tasks in flight are
    run again one by one, so the one that kills its worker is the only one lost."""
    from harness.executor import run_tasks

    # eval is a builtin, so the spawned workers can unpickle it; one task exits hard.
    jobs = ["2 + 2", "3 * 3", "__import__('os')._exit(7)", "10 - 1", "sum(range(5))",
            "__import__('time').sleep(0.2) or 6"]
    got = {i: (value, err) for i, value, err in run_tasks(eval, jobs, workers=workers,
                                                          quiet=True)}
    assert sorted(got) == list(range(len(jobs)))
    assert {i: v for i, (v, e) in got.items() if e is None} == {0: 4, 1: 9, 3: 9, 4: 10, 5: 6}
    err = got[2][1]
    assert err.type == "WorkerDied" and "exit code 7" in err.message
