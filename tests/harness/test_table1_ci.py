"""The CI-size Table 1 run end to end, checked against the committed baseline."""

import json
from pathlib import Path

from harness.check import check, outcomes_digest
from harness.reporting import report_run
from harness.runner import run_experiment

BASELINE = Path(__file__).parents[2] / "harness" / "baselines" / "table1-ci.json"


def test_table1_ci_matches_baseline_and_reports(tmp_path, frame_cache_root):
    run = run_experiment("table1-ci", out=tmp_path / "run", workers=2,
                         cache_root=frame_cache_root, quiet=True)
    ok, lines = check(run, BASELINE)
    assert ok, "\n".join(lines)
    # Within tolerance is the users' contract; the suite holds the exact outcomes, on any
    # machine, with the libraries the baseline was made with.
    made = json.loads(BASELINE.read_text())["made_with"]
    manifest = json.loads((run / "manifest.json").read_text())
    if made["libraries"] == manifest["code"]["libraries"]:
        assert outcomes_digest(run) == made["outcomes"], (
            "table1-ci outcomes differ from the baseline's; if intended, rewrite it with "
            f"harness check RUN --baseline {BASELINE} --write")
    report = report_run(run)
    text = report.read_text()
    assert "| variable |" in text and "paper_fn" in text
    for name in ("table1.md", "table1.csv", "table1.tex", "fn_fp.png", "detections.png"):
        assert (run / name).stat().st_size > 0, name
