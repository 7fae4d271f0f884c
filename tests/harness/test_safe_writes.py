"""Nothing the harness writes lands outside the run folder or replaces what is not a
regular file (issue 22): device nodes and pipes are refused, symbolic links given as
outputs are followed deliberately (the link stays), a run folder's own links are refused,
``--force`` never empties a folder that holds no run of this harness, and a refused folder
gets no lock file."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest

from harness.cli import main
from scenes.store import atomic_write_text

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


def _special(path: Path) -> Path:
    """A character device like /dev/full in a temporary folder (a FIFO where mknod is
    not allowed): never the machine's own /dev nodes."""
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 7))
    except (PermissionError, OSError):
        os.mkfifo(path)
    return path


def _cli(argv, capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, frame_cache_root):
    from harness.runner import run_experiment

    root = tmp_path_factory.mktemp("safe")
    (root / "tiny.toml").write_text(TINY)
    return run_experiment(str(root / "tiny.toml"), out=root / "run", workers=1,
                          cache_root=frame_cache_root, quiet=True)


@pytest.mark.parametrize("option", ["--json", "--html"])
def test_compare_refuses_to_replace_a_device(run_dir, tmp_path, capsys, option):
    node = _special(tmp_path / "node")
    kind = os.stat(node, follow_symlinks=False).st_mode
    code, _out, err = _cli(["compare", f"{run_dir}:2.0", f"{run_dir}:2.0", option, node],
                           capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "not a regular file" in err and "Traceback" not in err
    assert os.stat(node, follow_symlinks=False).st_mode == kind  # still the device


def test_compare_follows_a_symlinked_output_and_keeps_the_link(run_dir, tmp_path, capsys):
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    code, _out, err = _cli(["compare", f"{run_dir}:2.0", f"{run_dir}:2.0", "--json", link],
                           capsys)
    assert code == 0, err
    assert link.is_symlink() and json.loads(target.read_text())["exit_code"] == 0


def test_a_symlink_to_a_device_is_refused(run_dir, tmp_path, capsys):
    link = tmp_path / "link.html"
    link.symlink_to(_special(tmp_path / "node"))
    code, _out, err = _cli(["compare", f"{run_dir}:2.0", f"{run_dir}:2.0", "--html", link],
                           capsys)
    assert code == 2 and "not a regular file" in err


def test_check_write_refuses_a_device(run_dir, tmp_path, capsys):
    node = _special(tmp_path / "node")
    code, _out, err = _cli(["check", run_dir, "--baseline", node, "--write"], capsys)
    assert code == 2 and "not a regular file" in err and len(err.strip().splitlines()) == 1


def _toml(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def test_force_never_empties_a_folder_that_holds_no_run(tmp_path, frame_cache_root, capsys):
    out = tmp_path / "mine"
    (out / "sub").mkdir(parents=True)
    (out / "notes.txt").write_text("keep me")
    (out / "sub" / "data.csv").write_text("1,2\n")
    code, _o, err = _cli(["run", _toml(tmp_path), "--out", out, "--force", "--workers", "1",
                          "--cache", frame_cache_root, "--quiet"], capsys)
    assert code == 2 and "holds no run of this harness" in err and "--force" in err
    assert (out / "notes.txt").read_text() == "keep me" and (out / "sub" / "data.csv").exists()
    assert not (out / ".lock").exists() and not (out / "run.json").exists()


def test_a_folder_of_another_config_is_refused_without_a_lock(tmp_path, frame_cache_root,
                                                              capsys):
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "run.json").write_text(json.dumps({"experiment": "other", "config_hash": "0" * 16}))
    code, _o, err = _cli(["run", _toml(tmp_path), "--out", out, "--workers", "1", "--cache",
                          frame_cache_root, "--quiet"], capsys)
    assert code == 2 and "another config" in err
    assert sorted(p.name for p in out.iterdir()) == ["run.json"]  # no .lock left behind


@pytest.mark.parametrize("where", ["tasks", "figures", ".lock"])
def test_a_run_folders_own_links_are_refused_and_force_removes_only_the_link(
        tmp_path, frame_cache_root, capsys, where):
    outside = tmp_path / "outside"
    outside.mkdir()
    victim = outside / "victim.txt"
    victim.write_text("untouched")
    out = tmp_path / "run"
    argv = ["run", _toml(tmp_path), "--out", out, "--workers", "1", "--cache",
            frame_cache_root, "--quiet"]
    assert _cli(argv, capsys)[0] == 0
    if (out / where).is_dir():
        import shutil

        shutil.rmtree(out / where)
    else:
        (out / where).unlink()
    (out / where).symlink_to(victim if where == ".lock" else outside)
    code, _o, err = _cli(argv, capsys)
    assert code == 2 and "symbolic link" in err, err
    assert victim.read_text() == "untouched" and sorted(os.listdir(outside)) == ["victim.txt"]
    code, _o, err = _cli([*argv, "--force"], capsys)
    assert code == 0, err
    assert victim.read_text() == "untouched" and sorted(os.listdir(outside)) == ["victim.txt"]
    assert not (out / where).is_symlink() and (out / "results.csv").is_file()


def test_writes_inside_a_folder_stay_inside(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (tmp_path / "elsewhere").mkdir()
    (run / "figures").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(ValueError, match="symbolic link"):
        atomic_write_text(run / "figures" / "a.png", "x", inside=run)
    with pytest.raises(ValueError, match=r"'\.\.'"):
        atomic_write_text(run / "sub" / ".." / ".." / "x.txt", "x", inside=run)
    with pytest.raises(ValueError, match="outside"):
        atomic_write_text(tmp_path / "x.txt", "x", inside=run)
    assert not list((tmp_path / "elsewhere").iterdir()) and not (tmp_path / "x.txt").exists()
