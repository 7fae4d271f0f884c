"""The regression gate on the full Table 1 (48 frames): a degraded copy of the variable
detector is caught, an identical one passes. Slow (about a minute from a cold cache):
`make test-slow`."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from harness.compare import compare
from harness.runner import run_experiment
from tests.limits import PROCESS_S

EXAMPLES = Path(__file__).parents[2] / "examples"


@pytest.mark.slow
def test_the_gate_catches_a_degraded_detector_on_table1(tmp_path, frame_cache_root,
                                                        monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))
    shutil.copy(EXAMPLES / "regression.toml", tmp_path)
    run = run_experiment(str(tmp_path / "regression.toml"), out=tmp_path / "run",
                         workers=2, cache_root=frame_cache_root, quiet=True)
    worse = compare(f"{run}:variable", f"{run}:degraded")
    pair = worse.pairs[0]
    assert pair.frames == 48 and pair.verdict == "regressed" and worse.exit_code == 1
    assert pair.mcnemar.pvalue < 0.05
    same = compare(f"{run}:variable", f"{run}:same")
    assert same.exit_code == 0 and same.pairs[0].mcnemar.pvalue == 1.0
    # The CLI gives the same verdicts as exit codes, for a CI job to gate on.
    cli = [sys.executable, "-m", "harness", "compare"]
    assert subprocess.run([*cli, f"{run}:variable", f"{run}:degraded"],
                          capture_output=True, timeout=PROCESS_S).returncode == 1
    assert subprocess.run([*cli, f"{run}:variable", f"{run}:same"],
                          capture_output=True, timeout=PROCESS_S).returncode == 0
