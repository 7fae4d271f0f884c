"""The file system refusing (issue 22): a read-only or full disk, a file-size limit, a
cache that cannot be written: one line at once, exit 2, no traceback, and what finished
is kept. The file-size limit is real (``RLIMIT_FSIZE``); read-only and full disks are
simulated by making the file system calls fail with their errors (the suite runs as root,
which no permission stops)."""

from __future__ import annotations

import errno
import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from harness.cli import main

TINY = """
include = "table1.toml"
name = "tiny"
[scenes]
count = 1
seed = 7
[[methods]]
name = "2.0"
sigma = 2.0
"""


@pytest.fixture
def toml(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def _cli(argv, capsys) -> tuple[int, str]:
    # "At once" is held by what was not written (no run folder, no task), not by a clock:
    # a loaded machine makes any time bound flaky.
    capsys.readouterr()
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return code, err


def _failing(monkeypatch, module, name: str, code: int, where: str) -> None:
    """``module.name`` raises ``OSError(code)`` for paths containing ``where``."""
    real = getattr(module, name)

    def fake(*args, **kwargs):
        text = " ".join(map(str, [*args, *kwargs.values()]))
        if where in text:
            raise OSError(code, os.strerror(code), where)
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, fake)


def test_a_read_only_out_is_one_line(toml, tmp_path, capsys, monkeypatch, frame_cache_root):
    import pathlib

    _failing(monkeypatch, pathlib.Path, "mkdir", errno.EROFS, "ro-out")
    code, err = _cli(["run", toml, "--out", tmp_path / "ro-out", "--cache", frame_cache_root,
                      "--workers", "1", "--quiet"], capsys)
    assert code == 2 and "Read-only file system" in err


@pytest.mark.parametrize("when", ["claim", "mid-run"])
def test_a_full_disk_is_one_line_and_the_run_resumes(toml, tmp_path, capsys, monkeypatch,
                                                     frame_cache_root, when):
    out = tmp_path / "run"
    where = str(out) if when == "claim" else str(out / "tasks")
    _failing(monkeypatch, tempfile, "mkstemp", errno.ENOSPC, where)
    argv = ["run", toml, "--out", out, "--cache", frame_cache_root, "--workers", "1",
            "--quiet"]
    code, err = _cli(argv, capsys)
    assert code == 2 and "No space left on device" in err
    if when == "mid-run":
        assert "run the same command again to resume" in err
        assert json.loads((out / "run.json").read_text())["state"] == "running"  # partial
    monkeypatch.undo()
    assert main([str(a) for a in argv]) == 0 and (out / "results.csv").is_file()


def test_a_file_size_limit_is_one_line(toml, tmp_path, frame_cache_root):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "harness", "run", str(toml), "--out", str(out), "--cache",
           frame_cache_root, "--workers", "1", "--quiet"]
    env = {**os.environ, "RANGESCALE_CACHE": frame_cache_root}
    subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=300)  # warm
    out2 = tmp_path / "run2"
    cmd[cmd.index(str(out))] = str(out2)

    def limit():  # 8 KB: a task file or a figure does not fit
        resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192))

    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300,
                          preexec_fn=limit)
    assert proc.returncode == 2, proc.stderr
    assert "File too large" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr


def test_check_write_to_a_read_only_place_is_one_line(tmp_path, capsys, monkeypatch,
                                                      toml, frame_cache_root):
    out = tmp_path / "run"
    assert main(["run", str(toml), "--out", str(out), "--cache", frame_cache_root,
                 "--workers", "1", "--quiet"]) == 0
    _failing(monkeypatch, os, "replace", errno.EROFS, "ro-baseline")
    code, err = _cli(["check", out, "--baseline", tmp_path / "ro-baseline.json", "--write"],
                     capsys)
    assert code == 2 and "Read-only file system" in err
    assert not (tmp_path / "ro-baseline.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".ro-baseline")]


@pytest.mark.parametrize("command", ["run", "render", "cache-clear"])
def test_a_read_only_cache_is_one_line_at_once(tmp_path, capsys, monkeypatch, toml, command):
    cache = tmp_path / "ro-cache"
    cache.mkdir()
    _failing(monkeypatch, tempfile, "TemporaryFile", errno.EROFS, "ro-cache")
    argv = {"run": ["run", toml, "--out", tmp_path / "out", "--workers", "1"],
            "render": ["render", "ordnance", "--count", "1", "--out", tmp_path / "r"],
            "cache-clear": ["cache", "clear"]}[command]
    code, err = _cli([*argv, "--cache", cache], capsys)
    assert code == 2 and "cannot be written: Read-only file system" in err
    assert not (tmp_path / "out").exists()
