"""``harness check`` on small synthetic run folders: both directions, the run's identity,
failed tasks, and invalid baselines (no rendering)."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import pandas as pd
import pytest

from harness.check import (
    EXIT_CHANGED,
    EXIT_INVALID,
    EXIT_PASSED,
    check,
    check_exit_code,
    check_run,
    load_baseline,
    make_baseline,
    validate_baseline,
)

TOL = {"false_negatives": 1, "false_positives": 2}
COMMITTED = Path(__file__).parents[2] / "harness" / "baselines" / "table1-ci.json"


def _results(n_frames: int = 4, methods=("2.0", "variable")) -> pd.DataFrame:
    rows = []
    for i in range(n_frames):
        for m in methods:
            rows.append({"experiment": "toy", "scene": f"toy/{i:02d}",
                         "scene_hash": f"{i:016x}", "frame_seed": 100 + i, "method": m,
                         "objects": 1, "range_m": 5.0 + i, "false_negatives": 0,
                         "false_positives": 1, "candidates": 2, "true_positives": 1})
    return pd.DataFrame(rows)


def _write_run(path: Path, results: pd.DataFrame, *, experiment="toy", seed=0,
               frame_seeds=(100, 101, 102, 103), failures=(), metrics=None) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    metrics = metrics or {"false_negatives": "lower", "false_positives": "lower"}
    manifest = {"experiment": experiment, "kind": "recognition", "seed": seed,
                "frame_seeds": list(frame_seeds),
                "scenes": [f"toy/{i:02d}" for i in range(len(frame_seeds))],
                "config": {"name": experiment, "metrics": metrics},
                "failures": [{"scene": s, "scene_hash": "f" * 16, "error": "ValueError: x"}
                             for s in failures]}
    (path / "manifest.json").write_text(json.dumps(manifest))
    if results.empty:  # every task failed: the header a run writes, no rows
        results = pd.DataFrame(columns=["seed", "scene_hash", "method", "objects",
                                        "false_negatives", "false_positives"])
    results = results.assign(seed=seed) if "seed" not in results else results
    results.to_csv(path / "results.csv", index=False)
    # the per-item tables that agree with it (a run is read and checked as a whole)
    outcomes, fps = [], []
    for r in results.to_dict("records"):
        base = {"experiment": experiment, "seed": r["seed"], "scene": r["scene"],
                "scene_hash": r["scene_hash"], "frame_seed": r["frame_seed"],
                "method": r["method"]}
        for j in range(int(r["objects"])):
            outcomes.append({**base, "object_id": j + 2, "range_m": r["range_m"],
                             "yaw_deg": 0.0, "los_angle_deg": 90.0,
                             "hit": j >= int(r["false_negatives"]), "candidate": 0})
        fps += [{**base, "candidate": c, "x": 1.0, "y": 1.0, "range_m": 9.0}
                for c in range(int(r["false_positives"]))]
    pd.DataFrame(outcomes, columns=["experiment", "seed", "scene", "scene_hash", "frame_seed",
                                    "method", "object_id", "range_m", "yaw_deg",
                                    "los_angle_deg", "hit", "candidate"]).to_csv(
        path / "outcomes.csv", index=False)
    pd.DataFrame(fps, columns=["experiment", "seed", "scene", "scene_hash", "frame_seed",
                               "method", "candidate", "x", "y", "range_m"]).to_csv(
        path / "false_positives.csv", index=False)
    return path


@pytest.fixture
def base(tmp_path) -> tuple[Path, Path]:
    run = _write_run(tmp_path / "base", _results())
    path = tmp_path / "baseline.json"
    path.write_text(json.dumps(make_baseline(run, TOL)))
    return run, path


def test_make_baseline_records_identity_counts_and_metrics(base):
    _, path = base
    b = json.loads(path.read_text())
    assert b["experiment"] == "toy" and b["seed"] == 0
    assert b["frame_seeds"] == [100, 101, 102, 103]
    assert b["frames"] == 4 and b["objects"] == 4 and b["failures"] == []
    # four frames, one FP each
    assert b["metrics"] == {"2.0": {"false_negatives": 0, "false_positives": 4},
                            "variable": {"false_negatives": 0, "false_positives": 4}}


def test_a_run_passes_its_own_baseline(base):
    run, path = base
    result = check_run(run, path)
    assert result.ok and result.exit_code == EXIT_PASSED
    ok, lines = check(run, path)
    assert ok and lines[0].startswith("check passed")


@pytest.mark.parametrize("delta", [-2, -1, 1, 2])
def test_changes_within_tolerance_pass_in_both_directions(base, tmp_path, delta):
    _, path = base
    r = _results()
    # 4 FPs in the baseline (one per frame; a count stays >= 0); the tolerance is 2
    for scene in ("toy/00", "toy/01")[:abs(delta)]:
        r.loc[(r.method == "variable") & (r.scene == scene), "false_positives"] += (
            1 if delta > 0 else -1)
    assert check_run(_write_run(tmp_path / "run", r), path).ok


def test_worse_beyond_tolerance_regresses(base, tmp_path):
    _, path = base
    r = _results()
    r.loc[r.method == "variable", "false_negatives"] = [1, 1, 0, 0]  # 0 -> 2 > tolerance 1
    result = check_run(_write_run(tmp_path / "run", r), path)
    assert result.exit_code == EXIT_CHANGED
    bad = [f for f in result.findings if f.status != "ok"]
    assert [(f.item, f.baseline, f.run, f.status) for f in bad] == [
        ("variable false_negatives", 0, 2, "regressed")]
    text = "\n".join(result.lines())
    assert "REGRESSED" in text and "check FAILED (1 regressed)" in text


def test_better_beyond_tolerance_fails_and_asks_for_write(base, tmp_path):
    _, path = base
    r = _results()
    r.loc[r.method == "2.0", "false_positives"] = 0  # 4 -> 0, better by more than 2
    result = check_run(_write_run(tmp_path / "run", r), path)
    assert not result.ok and result.exit_code == EXIT_CHANGED
    assert result.count("improved") == 1 and result.count("regressed") == 0
    text = "\n".join(result.lines())
    assert "IMPROVED" in text and "update the baseline with --write" in text.splitlines()[0]


def test_higher_is_better_metrics_turn_the_sign(tmp_path):
    higher = {"true_positives": "higher"}
    run = _write_run(tmp_path / "a", _results(), metrics=higher)
    path = tmp_path / "b.json"
    path.write_text(json.dumps(make_baseline(run, {"true_positives": 0})))
    fewer = _results()
    fewer.loc[0, "true_positives"] = 0
    got = check_run(_write_run(tmp_path / "fewer", fewer, metrics=higher), path)
    more = _results()
    more.loc[0, "true_positives"] = 2
    better = check_run(_write_run(tmp_path / "more", more, metrics=higher), path)
    assert got.count("regressed") == 1 and better.count("improved") == 1


def test_changed_seed_and_frame_seeds_are_changes(base, tmp_path):
    _, path = base
    run = _write_run(tmp_path / "run", _results(), seed=1, frame_seeds=(100, 101, 102, 999))
    result = check_run(run, path)
    changed = {f.item for f in result.findings if f.status == "changed"}
    assert changed == {"seed", "frame_seeds"} and result.exit_code == EXIT_CHANGED


def test_a_failed_task_is_a_regression_and_a_fixed_one_an_improvement(base, tmp_path):
    _, path = base
    r = _results()
    r = r[r.scene != "toy/03"]  # its task failed: no rows
    run = _write_run(tmp_path / "run", r, failures=["toy/03"])
    result = check_run(run, path)
    status = {f.item: f.status for f in result.findings}
    assert status["task toy/03"] == "regressed"
    assert status["frames"] == status["objects"] == "changed"
    # the failing baseline, then a run where the task succeeds again
    failing = tmp_path / "failing.json"
    failing.write_text(json.dumps(make_baseline(run, TOL)))
    fixed = check_run(_write_run(tmp_path / "fixed", _results()), failing)
    assert {f.item: f.status for f in fixed.findings}["task toy/03"] == "improved"


def test_methods_missing_or_added_are_changes(base, tmp_path):
    _, path = base
    r = _results(methods=("2.0", "lindeberg"))
    result = check_run(_write_run(tmp_path / "run", r), path)
    bad = {f.item: f.note for f in result.findings if f.status == "changed"}
    assert set(bad) == {"variable", "lindeberg"}
    assert "--write" in bad["lindeberg"]


def test_a_metric_the_baseline_lacks_is_a_change(base, tmp_path):
    _, path = base
    metrics = {"false_negatives": "lower", "false_positives": "lower",
               "true_positives": "higher"}
    result = check_run(_write_run(tmp_path / "run", _results(), metrics=metrics), path)
    bad = [f for f in result.findings if f.status != "ok"]
    assert [f.item for f in bad] == ["metric true_positives"] and "--write" in bad[0].note


def test_a_run_whose_every_task_failed_reports_every_method_missing(base, tmp_path):
    _, path = base
    run = _write_run(tmp_path / "run", pd.DataFrame(),
                     failures=[f"toy/{i:02d}" for i in range(4)])
    result = check_run(run, path)
    status = {f.item: f.status for f in result.findings}
    assert status["frames"] == "changed" and status["variable"] == "changed"
    assert result.count("regressed") == 4  # the four failed tasks


def test_another_experiments_baseline_is_invalid_input(base, tmp_path):
    _, path = base
    run = _write_run(tmp_path / "run", _results(), experiment="other")
    with pytest.raises(ValueError, match=r"for experiment 'toy', run .* is 'other'"):
        check_run(run, path)


@pytest.mark.parametrize(("baseline", "match"), [
    ({"metrics": {}}, "lacks keys"),
    ([], "must be a JSON object"),
    ("table1", "must be a JSON object"),
])
def test_malformed_baselines_are_refused(baseline, match):
    with pytest.raises(ValueError, match=match):
        validate_baseline(baseline)


def _valid() -> dict:
    return {"experiment": "toy", "seed": 0, "frame_seeds": [1], "frames": 1, "objects": 1,
            "failures": [], "tolerance": dict(TOL),
            "metrics": {"2.0": {"false_negatives": 0, "false_positives": 1}}}


@pytest.mark.parametrize(("change", "match"), [
    ({"metrics": {}}, "no methods"),
    ({"metrics": {"2.0": {}}}, "has no metrics"),
    ({"metrics": {"2.0": {"false_negatives": -1, "false_positives": 0}}}, "non-negative"),
    ({"tolerance": {"false_negatives": float("nan"), "false_positives": 1}}, "finite"),
    ({"tolerance": {"false_negatives": math.inf, "false_positives": 1}}, "finite"),
    ({"tolerance": {"false_negatives": -1, "false_positives": 1}}, "non-negative"),
    ({"tolerance": {"false_negatives": 1}}, "no tolerance for metrics"),
    ({"tolerance": {**TOL, "recall": 0.1}}, "does not record"),
    ({"tolerance": {}}, "non-empty"),
    ({"frame_seeds": 3}, "must be a list"),
])
def test_invalid_baseline_contents_are_refused(change, match):
    with pytest.raises(ValueError, match=match):
        validate_baseline({**_valid(), **change})


def test_each_missing_key_is_named():
    for key in _valid():
        b = _valid()
        del b[key]
        with pytest.raises(ValueError, match=f"lacks keys \\['{key}'\\]"):
            validate_baseline(b)


def test_a_non_numeric_tolerance_is_a_type_error():
    with pytest.raises(TypeError, match="tolerance"):
        validate_baseline({**_valid(), "tolerance": {"false_negatives": "1",
                                                     "false_positives": 1}})


def test_make_baseline_refuses_bad_tolerances(base):
    run, _ = base
    with pytest.raises(ValueError, match="non-negative"):
        make_baseline(run, {"false_negatives": -1, "false_positives": 2})
    with pytest.raises(ValueError, match="no tolerance"):
        make_baseline(run, {"false_negatives": 1})


def test_exit_codes(base, tmp_path):
    run, path = base
    out, err = io.StringIO(), io.StringIO()
    assert check_exit_code(run, path, out=out, err=err) == EXIT_PASSED
    assert out.getvalue().startswith("check passed") and not err.getvalue()
    r = _results()
    r["false_negatives"] = 1
    worse = _write_run(tmp_path / "worse", r)
    assert check_exit_code(worse, path, out=io.StringIO(), err=io.StringIO()) == EXIT_CHANGED
    empty = tmp_path / "empty.json"
    empty.write_text('{"metrics": {}}')
    err = io.StringIO()
    assert check_exit_code(run, empty, out=io.StringIO(), err=err) == EXIT_INVALID
    assert err.getvalue().count("\n") == 1 and "lacks keys" in err.getvalue()
    not_json = tmp_path / "bad.json"
    not_json.write_text("{")
    assert check_exit_code(run, not_json, out=io.StringIO(), err=io.StringIO()) == 2
    assert check_exit_code(tmp_path / "nowhere", path, out=io.StringIO(),
                           err=io.StringIO()) == EXIT_INVALID
    assert check_exit_code(run, tmp_path / "none.json", out=io.StringIO(),
                           err=io.StringIO()) == EXIT_INVALID


def test_the_committed_table1_ci_baseline_is_valid():
    b = load_baseline(COMMITTED)
    assert b["experiment"] == "table1-ci" and b["frames"] == len(b["frame_seeds"]) == 6
    assert set(b["metrics"]) >= {"1.0", "2.0", "4.0", "all", "variable", "lindeberg"}
