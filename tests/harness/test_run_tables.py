"""Runs read back (issue 22): check, compare and report read the same validated tables,
so a damaged manifest, results.csv, outcomes.csv or run.json is one line naming the file
for each of them; and a partial run says so in every output, compare refusing it (exit 2)
unless --allow-partial."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

import harness.runner as runner
from harness.cli import main
from harness.runner import RunInterrupted, run_experiment

TINY = """
include = "table1.toml"
name = "tiny"
[scenes]
count = 2
seed = 7
[[methods]]
name = "2.0"
sigma = 2.0
[[methods]]
name = "variable"
sigma = "variable"
"""


def _cli(argv, capsys) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def made(tmp_path_factory, frame_cache_root):
    """A complete run, its baseline, and a run interrupted after its first task."""
    root = tmp_path_factory.mktemp("tables")
    toml = root / "tiny.toml"
    toml.write_text(TINY)
    full = run_experiment(str(toml), out=root / "full", workers=1,
                          cache_root=frame_cache_root, quiet=True)
    assert main(["check", str(full), "--baseline", str(root / "base.json"), "--write"]) == 0
    real = runner.TASKS["recognition"]
    calls = []

    def stops_after_one(job):
        calls.append(job)
        if len(calls) > 1:
            raise KeyboardInterrupt  # as SIGINT would, mid-run
        return real(job)

    mp = pytest.MonkeyPatch()
    mp.setitem(runner.TASKS, "recognition", stops_after_one)
    try:
        with pytest.raises(RunInterrupted):
            run_experiment(str(toml), out=root / "partial", workers=1,
                           cache_root=frame_cache_root, quiet=True)
    finally:
        mp.undo()
    return full, root / "partial", root / "base.json"


def _copy(run: Path, to: Path) -> Path:
    shutil.copytree(run, to)
    return to


def _damage(path: Path, how: str) -> None:
    text = path.read_bytes()
    if how == "deleted":
        path.unlink()
    elif how == "truncated":
        path.write_bytes(text[: len(text) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "duplicated":
        lines = text.decode().splitlines(keepends=True)
        path.write_text("".join([*lines, *lines[1:]]))
    elif how == "garbage":
        path.write_bytes(b"\x00\x9f PK garbage ,,,\n\x01\x02 \xff\xfe")
    elif how == "not utf-8":
        path.write_bytes(text.replace(b",", b"\xff,", 1))
    elif how == "a hit flipped":  # still a sound table: only results.csv disagrees
        t = pd.read_csv(path, dtype=str, keep_default_na=False)
        t.loc[0, "hit"] = "False" if t.loc[0, "hit"] == "True" else "True"
        t.to_csv(path, index=False)
    elif how == "counts edited":
        t = pd.read_csv(path, dtype={"method": str})
        t.loc[0, "false_negatives"] += 1
        t.to_csv(path, index=False)


OUTCOMES = ["deleted", "truncated", "empty", "duplicated", "garbage", "not utf-8",
            "a hit flipped"]


@pytest.mark.parametrize("how", OUTCOMES)
def test_check_and_compare_refuse_a_damaged_outcomes_table_alike(made, tmp_path, capsys, how):
    full, _partial, base = made
    run = _copy(full, tmp_path / "run")
    _damage(run / "outcomes.csv", how)
    for argv in (["check", run, "--baseline", base], ["compare", f"{run}:2.0", f"{run}:2.0"],
                 ["report", run]):
        code, _out, err = _cli(argv, capsys)
        assert code == 2, (argv[0], err)
        assert len(err.strip().splitlines()) == 1 and "outcomes.csv" in err, (argv[0], err)
        assert "Traceback" not in err


@pytest.mark.parametrize("how", ["truncated", "garbage", "not utf-8", "counts edited",
                                 "duplicated"])
def test_a_damaged_results_table_is_named(made, tmp_path, capsys, how):
    full, _partial, base = made
    run = _copy(full, tmp_path / "run")
    _damage(run / "results.csv", how)
    for argv in (["check", run, "--baseline", base], ["compare", f"{run}:2.0", f"{run}:2.0"],
                 ["report", run]):
        code, _out, err = _cli(argv, capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1, (argv[0], err)
        assert "results.csv" in err or "outcomes.csv" in err, (argv[0], err)
        assert "truth value" not in err and "Traceback" not in err


@pytest.mark.parametrize("how", ["truncated", "garbage", "not utf-8", "empty"])
def test_a_damaged_manifest_is_named(made, tmp_path, capsys, how):
    full, _partial, base = made
    run = _copy(full, tmp_path / "run")
    _damage(run / "manifest.json", how)
    for argv in (["check", run, "--baseline", base], ["compare", f"{run}:2.0", f"{run}:2.0"],
                 ["report", run]):
        code, _out, err = _cli(argv, capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1, (argv[0], err)
        assert "manifest.json is damaged" in err, (argv[0], err)


def test_a_manifest_with_a_byte_order_mark_is_read(made, tmp_path, capsys):
    full, _partial, base = made
    run = _copy(full, tmp_path / "run")
    (run / "manifest.json").write_bytes(b"\xef\xbb\xbf" + (run / "manifest.json").read_bytes())
    assert _cli(["check", run, "--baseline", base], capsys)[0] == 0


@pytest.mark.parametrize("how", ["truncated", "garbage", "not utf-8", "empty"])
def test_a_damaged_run_json_is_named_and_force_replaces_the_run(made, tmp_path, capsys,
                                                                frame_cache_root, how):
    full, _partial, _base = made
    run = _copy(full, tmp_path / "run")
    _damage(run / "run.json", how)
    toml = tmp_path / "tiny.toml"
    toml.write_text(TINY)
    argv = ["run", toml, "--out", run, "--workers", "1", "--cache", frame_cache_root,
            "--quiet"]
    code, _out, err = _cli(argv, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "run.json" in err, err
    assert "config hash None" not in err
    assert _cli([*argv, "--force"], capsys)[0] == 0  # the manifest shows a run of ours


def test_compare_refuses_a_partial_run_unless_allowed_and_says_so(made, tmp_path, capsys):
    full, partial, _base = made
    code, _out, err = _cli(["compare", f"{partial}:2.0", f"{partial}:variable"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "partial run" in err and "1 of 2 tasks finished" in err and "--allow-partial" in err
    code, _o, err = _cli(["compare", f"{full}:2.0", f"{partial}:2.0"], capsys)
    assert code == 2 and "partial run" in err
    js, html = tmp_path / "c.json", tmp_path / "c.html"
    code, out, err = _cli(["compare", f"{partial}:2.0", f"{partial}:variable",
                           "--allow-partial", "--json", js, "--html", html], capsys)
    assert code in (0, 1), err
    assert "Partial run: the run was interrupted; 1 of 2 tasks finished" in out
    assert "interrupted" in json.loads(js.read_text())["partial"][str(partial)]
    assert "Partial run" in html.read_text()


def test_every_report_output_of_a_partial_run_says_so(made, capsys):
    _full, partial, _base = made
    code, _out, err = _cli(["report", partial], capsys)
    assert code == 0, err
    for name in ("report.md", "table1.md", "bands.md", "angles.md"):
        assert (partial / name).read_text().startswith("> **Partial run: "), name
    assert "Partial run" in (partial / "report.html").read_text()
    assert "Partial run" in (partial / "table1.tex").read_text().split("\\caption{")[1]
    table = pd.read_csv(partial / "table1.csv")
    assert table["run_status"].str.startswith("Partial run").all()


def test_check_never_passes_a_partial_run(made, capsys):
    _full, partial, base = made
    code, out, _err = _cli(["check", partial, "--baseline", base], capsys)
    assert code == 1 and "partial" in out and "1 of 2 tasks finished" in out


def test_a_run_that_was_killed_is_partial(made, tmp_path, capsys):
    full, _partial, base = made
    run = _copy(full, tmp_path / "run")
    owner = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**owner, "state": "running"}))  # as SIGKILL
    code, _o, err = _cli(["compare", f"{run}:2.0", f"{run}:variable"], capsys)
    assert code == 2 and "did not finish" in err
    assert _cli(["check", run, "--baseline", base], capsys)[0] == 1


def test_compare_into_a_closed_pipe_keeps_its_exit_code(made, tmp_path):
    import subprocess
    import sys

    full, _partial, _base = made
    proc = subprocess.Popen([sys.executable, "-m", "harness", "compare", f"{full}:2.0",
                             f"{full}:2.0", "--json", str(tmp_path / "c.json")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # as `| head` does once it has its lines
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert "BrokenPipe" not in err and "Traceback" not in err
    assert json.loads((tmp_path / "c.json").read_text())["exit_code"] == 0
