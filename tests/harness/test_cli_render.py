import subprocess
import sys

import cv2

from tests.limits import PROCESS_S


def _harness(*args, **kw):
    return subprocess.run([sys.executable, "-m", "harness", *args], capture_output=True,
                          text=True, timeout=PROCESS_S, **kw)


def test_render_writes_frames_and_contact_sheet(tmp_path):
    out = tmp_path / "out"
    proc = _harness("render", "dotplane", "--count", "2", "--seed", "3", "--out", str(out),
                    "--cache", str(tmp_path / "cache"), "--workers", "2", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.glob("*.json")) == ["dotplane-00.json",
                                                            "dotplane-01.json"]
    sheet = cv2.imread(str(out / "contact_sheet.png"))
    assert sheet.shape[0] == 2 * 200 and sheet.shape[1] == 3 * 300


def test_unknown_family_is_one_line_exit_2(tmp_path):
    proc = _harness("render", "tabel1", "--out", str(tmp_path))
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "did you mean 'table1'" in proc.stderr and "Traceback" not in proc.stderr
