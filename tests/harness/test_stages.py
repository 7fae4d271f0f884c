"""The golden stage fingerprints: this machine computes every stage's numbers as the
committed file says; a difference names the first stage that differs; ``harness check``
says where a difference comes from."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from harness import stages
from harness.check import check_run
from scenes.fingerprint import code_fingerprint
from tests.harness.test_check import _results, _write_run
from tests.limits import SHORT_S


@pytest.fixture(scope="module")
def mine() -> dict:
    return stages.stage_fingerprints()


def test_every_stage_computes_the_committed_numbers(mine):
    golden = json.loads(stages.GOLDEN.read_text())
    libraries = code_fingerprint()["libraries"]
    if golden["libraries"] != libraries:  # `make test-latest`: other versions, other bits
        diff = {k: (golden["libraries"].get(k), v) for k, v in libraries.items()
                if golden["libraries"].get(k) != v}
        pytest.skip(f"the golden fingerprints were made with other libraries: {diff}")
    line = stages.first_difference(mine, golden["stages"])
    assert line is None, (f"{line}. If the change is intended, write the file again: "
                          f"harness fingerprint --write {stages.GOLDEN}")
    assert golden["digest"] == stages.digest(golden["stages"])


def test_stages_run_in_pipeline_order_and_cover_every_method(mine):
    names = list(mine)
    assert names[:6] == ["filters", "textures", "render_dotplane", "render_table1", "stereo",
                         "scale_map"]
    methods = [n for n in names if n.startswith("method ")]
    assert {"method variable", "method lindeberg", "method 2.0"} <= set(methods)
    assert names[-2:] == ["corners", "synthetic_bar"]


def test_first_difference_names_the_earliest_stage():
    a = {"filters": {"hash": "1"}, "stereo": {"values": "2", "valid": 5}, "edges": {"e": "3"}}
    b = {"filters": {"hash": "1"}, "stereo": {"values": "9", "valid": 5}, "edges": {"e": "8"}}
    line = stages.first_difference(a, b)
    assert line.startswith("stage 'stereo' differs first") and "'2' here, '9' there" in line
    assert "valid" not in line  # only the fields that differ
    assert stages.first_difference(a, dict(a)) is None
    assert "only" not in (stages.first_difference(a, {**a, "new": {}}) or "")
    assert stages.first_difference(a, {**a, "new": {"x": 1}}).startswith("stage 'new'")


def test_the_cli_diffs_against_a_file(tmp_path, mine):
    theirs = {name: dict(rec) for name, rec in mine.items()}
    theirs["stereo"]["valid"] = -1
    path = tmp_path / "theirs.json"
    path.write_text(json.dumps({"stages": theirs}))
    out = subprocess.run([sys.executable, "-m", "harness", "fingerprint", "--diff", str(path)],
                         capture_output=True, text=True, timeout=SHORT_S)
    assert out.returncode == 1, out.stderr
    assert out.stdout.startswith("stage 'stereo' differs first") and "-1 there" in out.stdout
    bad = tmp_path / "bad.json"
    bad.write_text("[]")
    out = subprocess.run([sys.executable, "-m", "harness", "fingerprint", "--diff", str(bad)],
                         capture_output=True, text=True, timeout=SHORT_S)
    assert out.returncode == 2 and "not a stage fingerprint file" in out.stderr


def _run(path, code, fn):
    # A one-frame run (its tables as a run writes them), with the code that made it.
    results = _results(1, methods=("variable",)).assign(false_negatives=fn,
                                                        false_positives=0)
    run = _write_run(path, results, frame_seeds=(100,),
                     metrics={"false_negatives": "lower"})
    manifest = json.loads((run / "manifest.json").read_text())
    (run / "manifest.json").write_text(json.dumps({**manifest, "code": code}))
    return run


def _baseline(path, made_with, fn=0):
    path.write_text(json.dumps({
        "experiment": "toy", "seed": 0, "frame_seeds": [100], "frames": 1, "objects": 1,
        "failures": [], "tolerance": {"false_negatives": 0},
        "metrics": {"variable": {"false_negatives": fn}}, "made_with": made_with}))
    return path


def test_check_says_when_the_baseline_was_made_by_other_code(tmp_path):
    code = {"digest": "a", "sources": "s1", "libraries": {"numpy": "2.4.6"}}
    run = _run(tmp_path / "run", code, fn=1)
    other = _baseline(tmp_path / "b.json", {"code": "b", "sources": "s0",
                                            "libraries": {"numpy": "2.3.0"}})
    result = check_run(run, other)
    text = "\n".join(result.lines())
    assert not result.ok and "not made by this code and these libraries" in text
    assert "made by other code (sources s0, this run's s1)" in text
    assert "numpy 2.3.0 -> 2.4.6" in text
    # The same numbers pass without a word on provenance.
    assert check_run(_run(tmp_path / "same", code, fn=0), other).lines()[0].startswith(
        "check passed")


def test_check_names_the_stage_this_machine_computes_otherwise(tmp_path, mine, monkeypatch):
    code = {"digest": "a", "sources": "s1", "libraries": {"numpy": "2.4.6"}}
    theirs = {name: dict(rec) for name, rec in mine.items()}
    theirs["render_table1"]["left"] = "0000000000000000"
    base = _baseline(tmp_path / "b.json", {**code, "stages": theirs})
    monkeypatch.setattr(stages, "stage_fingerprints", lambda **kw: mine)
    text = "\n".join(check_run(_run(tmp_path / "run", code, fn=1), base).lines())
    assert "this machine computes other numbers" in text
    assert "stage 'render_table1' differs first" in text
    same = _baseline(tmp_path / "same.json", {**code, "stages": mine})
    text = "\n".join(check_run(_run(tmp_path / "run2", code, fn=1), same).lines())
    assert "not explained by the machine" in text
