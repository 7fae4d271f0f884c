"""Shared fixtures: fixed seeds, small real images."""

from __future__ import annotations

# isort: off
# Before numpy: fixes numpy's CPU dispatch for the whole suite (rangescale._dispatch).
import rangescale  # noqa: F401
# isort: on

import numpy as np
import pytest
from skimage import data


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20001)


@pytest.fixture(scope="session")
def camera_image() -> np.ndarray:
    """``skimage.data.camera`` as float32 in [0, 1]."""
    return data.camera().astype(np.float32) / 255.0


@pytest.fixture(scope="session")
def frame_cache_root() -> str:
    """The one frame cache every end-to-end test shares: ``$RANGESCALE_CACHE`` (CI points
    it at a new empty folder, so the suite starts cold and renders each frame once), else
    the user's cache. Entries are keyed by the renderer's code fingerprint, so a warm
    cache can never serve a frame of other code."""
    from scenes.store import cache_dir

    return str(cache_dir())


# --- the count of hostile inputs (bad, damaged or adversarial), printed after a run ------
#
# Each hostile case expects one of three outcomes: a clear one-line error ("error"), the
# right answer (a damaged entry computed again, a BOM read past, an escaped name:
# "answer"), or the other methods' and tasks' results kept ("kept"). A failing "error"
# case is a crash or a silent wrong answer, a failing "answer" case a silent wrong answer,
# a failing "kept" case lost results. Rules: (node id prefix, the case id's first word or
# None for any, expectation); the first match wins.
_HOSTILE = [
    ("tests/test_bad_inputs.py::", "cli-cache-verify-empty-folder", "answer"),
    ("tests/test_bad_inputs.py::", "err-", "error"),
    ("tests/test_bad_inputs.py::", "cli-", "error"),
    ("tests/test_bad_inputs.py::", "degenerate-", "answer"),
    ("tests/test_bad_inputs.py::", "view-", "answer"),
    ("tests/rangescale/test_magnitude.py::test_beyond", None, "error"),
    ("tests/rangescale/test_magnitude.py::", None, "answer"),
    ("tests/scenes/test_cache_integrity.py::test_cache_verify", None, "error"),
    ("tests/scenes/test_cache_integrity.py::", None, "answer"),
    ("tests/scenes/test_cache.py::test_a_bad_entry", None, "answer"),
    ("tests/scenes/test_cache.py::test_verify", None, "error"),
    ("tests/harness/test_safe_writes.py::test_compare_follows", None, "answer"),
    ("tests/harness/test_safe_writes.py::", None, "error"),
    ("tests/harness/test_isolation.py::test_a_failing", None, "error"),
    ("tests/harness/test_isolation.py::test_a_daemonic", None, "answer"),
    ("tests/harness/test_isolation.py::", None, "kept"),
    ("tests/harness/test_run_tables.py::test_a_manifest_with", None, "answer"),
    ("tests/harness/test_run_tables.py::test_every_report", None, "answer"),
    ("tests/harness/test_run_tables.py::test_compare_into", None, "answer"),
    ("tests/harness/test_run_tables.py::", None, "error"),
    ("tests/harness/test_disk_errors.py::", None, "error"),
    ("tests/harness/test_config.py::test_bad_input_names", None, "error"),
    ("tests/harness/test_run_folder.py::test_a_task_file_failing", None, "answer"),
    ("tests/harness/test_run_folder.py::test_cache_verify", None, "error"),
    ("tests/harness/test_run_folder.py::test_another_config", None, "error"),
    ("tests/harness/test_runner.py::test_a_task_that_kills", None, "kept"),
    ("tests/harness/test_plugins.py::test_a_broken_detector", None, "kept"),
    ("tests/harness/test_plugins.py::test_a_plugin_that_cannot", None, "error"),
    ("tests/reports/test_tables.py::test_names", None, "answer"),
    ("tests/reports/test_tables.py::test_csv", None, "answer"),
]
_FAILED_AS = {"error": "crashes or silent wrong answers", "answer": "silent wrong answers",
              "kept": "results lost"}
_seen: dict[str, tuple[str, bool]] = {}


def _hostile(nodeid: str) -> str | None:
    case = nodeid.partition("[")[2]
    for prefix, word, expect in _HOSTILE:
        if nodeid.startswith(prefix) and (word is None or case.startswith(word)):
            return expect
    return None


def pytest_runtest_logreport(report) -> None:
    expect = _hostile(report.nodeid)
    if expect is not None and (report.when == "call" or report.failed):  # setup too
        was_ok = _seen.get(report.nodeid, (expect, True))[1]
        _seen[report.nodeid] = (expect, was_ok and not report.failed)


def pytest_terminal_summary(terminalreporter) -> None:
    if not _seen:
        return
    n = {k: sum(e == k for e, _ in _seen.values()) for k in _FAILED_AS}
    bad = {k: sum(e == k and not ok for e, ok in _seen.values()) for k in _FAILED_AS}
    terminalreporter.write_line(
        f"hostile inputs: {len(_seen)} tried: {n['error']} clear errors, {n['answer']} right "
        f"answers, {n['kept']} with the others' results kept; "
        + ", ".join(f"{_FAILED_AS[k]} {bad[k]}" for k in _FAILED_AS))
