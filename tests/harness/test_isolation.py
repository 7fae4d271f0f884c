"""One method's failure costs only its own rows, and is named in one line (issue 22): a
plug-in that writes into its inputs, returns NaN, kills its process (``os._exit``, a
segfault) or hangs past the per-call time limit fails by name on each frame, and every
other method's results are those of a run without it."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from harness.runner import RunFailed, run_experiment

PLUGINS = '''
import ctypes
import os
import time

import numpy as np

import rangescale as rs


def mutate(image, range_m, *, fx):
    """Writes zeros into the image and the range it is given (before `variable` runs)."""
    image[...] = 0
    range_m[...] = 1.0
    return rs.detectors.constant_scale(image, range_m, fx=fx, sigma=2.0)


def sneaky(image, range_m, *, fx):
    """Makes its input writeable first, then writes into it."""
    image.setflags(write=True)
    image[...] = 0
    return rs.detectors.constant_scale(image, range_m, fx=fx, sigma=2.0)


def nan(image, range_m, *, fx):
    res = rs.detectors.constant_scale(image, range_m, fx=fx, sigma=2.0)
    return res.__class__(**{**res.__dict__, "magnitude": np.full_like(res.magnitude, np.nan)})


def exits(image, range_m, *, fx):
    os._exit(3)


def segfault(image, range_m, *, fx):
    ctypes.string_at(0)


def hangs(image, range_m, *, fx):
    time.sleep(120)
'''

#: method name -> (plug-in function, what its failure line must say)
BAD = {"mutate": ("mutate", "read-only"), "sneaky": ("sneaky", "WRITEABLE"),
       "nan": ("nan", "`magnitude` holds NaN"), "exits": ("exits", "died (exit code 3)"),
       "segv": ("segfault", "died (killed by SIGSEGV)"),
       "hangs": ("hangs", "passed its time limit of 3 s")}
GOOD = ('[[methods]]\nname = "variable"\nsigma = "variable"\n'
        '[[methods]]\nname = "2.0"\nsigma = 2.0\n')


def _toml(tmp_path: Path, name: str, bad: bool) -> Path:
    methods = "".join(f'[[methods]]\nname = "{m}"\ndetector = "iso_plugins:{fn}"\n'
                      for m, (fn, _) in BAD.items()) if bad else ""
    path = tmp_path / f"{name}.toml"
    # The bad plug-ins come first: nothing they do may reach the methods after them.
    path.write_text(f'include = "table1-ci"\nname = "{name}"\n[scenes]\ncount = 2\nseed = 3\n'
                    + methods + GOOD)
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory, frame_cache_root):
    tmp = tmp_path_factory.mktemp("iso")
    (tmp / "iso_plugins.py").write_text(PLUGINS)
    mp = pytest.MonkeyPatch()
    mp.syspath_prepend(str(tmp))
    try:
        with pytest.raises(RunFailed) as info:
            run_experiment(str(_toml(tmp, "iso", True)), out=tmp / "bad", workers=2,
                           cache_root=frame_cache_root, quiet=True, time_limit=3.0)
        run_experiment(str(_toml(tmp, "ref", False)), out=tmp / "good", workers=1,
                       cache_root=frame_cache_root, quiet=True)
    finally:
        mp.undo()
    return tmp / "bad", tmp / "good", str(info.value)


@pytest.mark.parametrize("method", list(BAD))
def test_a_failing_plugin_is_named_in_one_line_on_each_frame(runs, method):
    bad, _good, text = runs
    lines = [line for line in text.splitlines() if f"method {method!r} failed" in line]
    assert len(lines) == 1 and BAD[method][1] in lines[0], text
    assert f"{method} on 2 of 2 frames" in text.splitlines()[0]
    failures = json.loads((bad / "manifest.json").read_text())["failures"]
    assert sorted(f["scene"] for f in failures if f.get("method") == method) == [
        "table1/00", "table1/01"]


def test_the_other_methods_rows_are_those_of_a_run_without_the_plugins(runs):
    bad, good, _text = runs
    cols = ["scene_hash", "method", "candidates", "true_positives", "false_negatives",
            "false_positives"]
    a = pd.read_csv(bad / "results.csv", dtype={"method": str})
    b = pd.read_csv(good / "results.csv", dtype={"method": str})
    assert sorted(set(a["method"])) == ["2.0", "variable"]  # nothing of the failed ones
    a, b = (t[cols].sort_values(cols[:2]).reset_index(drop=True) for t in (a, b))
    pd.testing.assert_frame_equal(a, b)
    oa = pd.read_csv(bad / "outcomes.csv", dtype={"method": str})
    ob = pd.read_csv(good / "outcomes.csv", dtype={"method": str})
    key = ["scene_hash", "method", "object_id"]
    pd.testing.assert_frame_equal(oa[[*key, "hit"]].sort_values(key).reset_index(drop=True),
                                  ob[[*key, "hit"]].sort_values(key).reset_index(drop=True))


def _call_from_a_daemon(queue) -> None:
    import numpy as np

    from harness import sandbox

    image = np.zeros((8, 8), np.float32)
    try:
        from rangescale.detectors import constant_scale

        res = sandbox.call(constant_scale, image, np.ones((8, 8), np.float32), fx=100.0,
                           sigma=1.0)
        queue.put(("ok", res.edges.shape))
    except Exception as exc:  # reported to the test
        queue.put(("error", f"{type(exc).__name__}: {exc}"))


def test_a_daemonic_worker_runs_plugins_in_itself():
    """A Dask worker is daemonic and may not start a helper: the call runs in it."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_call_from_a_daemon, args=(queue,), daemon=True)
    proc.start()
    got = queue.get(timeout=120)
    proc.join(30)
    assert got == ("ok", (8, 8))
