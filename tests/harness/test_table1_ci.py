"""The CI-size Table 1 run end to end, checked against the committed baseline."""

import json
import math
from pathlib import Path

import pandas as pd
import pytest

from harness.check import check, outcomes_digest
from harness.misses import CAUSES
from harness.reporting import report_run
from harness.runner import run_experiment

BASELINE = Path(__file__).parents[2] / "harness" / "baselines" / "table1-ci.json"


@pytest.fixture(scope="module")
def ci_run(tmp_path_factory, frame_cache_root):
    return run_experiment("table1-ci", out=tmp_path_factory.mktemp("ci") / "run", workers=2,
                          cache_root=frame_cache_root, quiet=True)


def test_table1_ci_matches_baseline_and_reports(ci_run):
    run = ci_run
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
    for name in ("table1.md", "table1.csv", "table1.tex", "fn_fp.png", "detections.png",
                 "misses.md", "matched.md", "froc.png", "froc.csv"):
        assert (run / name).stat().st_size > 0, name
    assert "## Why items were missed" in text and "## Misses at matched false positives" in text


def test_every_miss_has_a_cause_and_the_oracles_their_rows(ci_run):
    run = ci_run
    o = pd.read_csv(run / "outcomes.csv", dtype={"method": str}, keep_default_na=False)
    hit = o["hit"].astype(str) == "True"
    assert (o.loc[hit, "miss_cause"] == "").all()
    assert o.loc[~hit, "miss_cause"].isin(CAUSES).all() and (~hit).any()
    cov = pd.to_numeric(o["outline_coverage"])
    assert ((cov >= 0) & (cov <= 1)).all()
    # A miss put down to the edges has less than half its outline covered; the others more.
    edges = o["miss_cause"] == "edges"
    assert (cov[edges] < 0.5).all() and (cov[~hit & ~edges] >= 0.5).all()
    # The oracles are rows of their own, with the true range.
    r = pd.read_csv(run / "results.csv", dtype={"method": str})
    used = r.drop_duplicates("method").set_index("method")["range_used"]
    assert used["true-edges"] == used["variable-truerange"] == "truth"
    assert used["variable"] == "stereo"
    # A hit's best candidate score is a number; a miss has none.
    scores = pd.to_numeric(o["hit_score"], errors="coerce")
    assert scores[hit].notna().all() and scores[~hit].isna().all()
    assert not math.isnan(float(scores[hit].max()))
