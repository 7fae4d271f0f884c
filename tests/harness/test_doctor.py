import os
import subprocess
import sys

from tests.limits import SHORT_S


def _doctor(env_extra):
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"} | env_extra
    return subprocess.run([sys.executable, "-m", "harness", "doctor"], capture_output=True,
                          text=True, env=env, timeout=SHORT_S)


def test_doctor_renders_here():
    proc = _doctor({})
    assert proc.returncode == 0, proc.stderr
    for word in ("numpy", "pyrender", "PyOpenGL", "GL renderer", "GL version", "ms"):
        assert word in proc.stdout


def test_doctor_fails_in_one_line_on_a_bad_platform():
    proc = _doctor({"PYOPENGL_PLATFORM": "no-such-platform"})
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "PYOPENGL_PLATFORM" in lines[0] and "Traceback" not in proc.stderr


def test_doctor_reports_versions_that_differ_from_the_lock(tmp_path):
    from importlib import metadata

    from harness.doctor import lock_differences

    lock = tmp_path / "requirements.lock"
    lock.write_text(f"numpy=={metadata.version('numpy')}\n    # via x\n"
                    "scipy==0.0.1\nnot-a-real-package==1.0\n")
    diffs = lock_differences(lock)
    assert diffs == [f"scipy {metadata.version('scipy')} (lock: 0.0.1)",
                     "not-a-real-package not installed (lock: 1.0)"]
    assert lock_differences(tmp_path / "missing.lock") is None
