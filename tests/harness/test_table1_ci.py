"""The CI-size Table 1 run end to end, checked against the committed baseline."""

from pathlib import Path

from harness.check import check
from harness.reporting import report_run
from harness.runner import run_experiment

BASELINE = Path(__file__).parents[2] / "harness" / "baselines" / "table1-ci.json"


def test_table1_ci_matches_baseline_and_reports(tmp_path, frame_cache_root):
    run = run_experiment("table1-ci", out=tmp_path / "run", workers=2,
                         cache_root=frame_cache_root, quiet=True)
    ok, lines = check(run, BASELINE)
    assert ok, "\n".join(lines)
    report = report_run(run)
    text = report.read_text()
    assert "| variable |" in text and "paper_fn" in text
    for name in ("table1.md", "table1.csv", "table1.tex", "fn_fp.png", "detections.png"):
        assert (run / name).stat().st_size > 0, name
