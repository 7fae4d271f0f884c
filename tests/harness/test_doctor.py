import os
import subprocess
import sys


def _doctor(env_extra):
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"} | env_extra
    return subprocess.run([sys.executable, "-m", "harness", "doctor"], capture_output=True,
                          text=True, env=env, timeout=120)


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
