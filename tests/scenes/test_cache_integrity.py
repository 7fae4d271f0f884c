"""Every cache entry proves it is the one asked for (issue 22): a frame, a texture or a
stereo-range memo that was partly overwritten, or replaced by another entry's complete
file, is never served (it is built again), and ``harness cache verify`` lists each such
entry and exits 1. No GL: frames come from the counting fake renderer."""

from __future__ import annotations

import shutil
import subprocess
import sys

import numpy as np
import pytest

from harness.pipeline import PipelineConfig, frame_range
from rangescale.ordnance import Cues
from scenes.cache import FrameCache
from scenes.store import cached_array
from tests.scenes.test_cache import FakeRenderer, _spec


@pytest.fixture
def cache(tmp_path):
    return FrameCache(tmp_path, render=FakeRenderer())


def _rewrite_npz(path, change):
    """Rewrite a ``.npz`` with ``change(arrays)`` applied: a sound archive, other bytes."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _scribble(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    head = a.reshape(-1)[: max(1, a.size // 10)]  # a tenth overwritten: same dtype, shape
    head[...] = ~head if a.dtype == bool else head + 1
    return a


def _memo(root, prefix: str):
    """The one memo file of ``prefix`` (either format)."""
    (path,) = sorted((root / "arrays").glob(f"{prefix}-*"))
    return path


def _overwrite_memo(path):
    """Part of a memo's array overwritten, the file otherwise sound."""
    if path.suffix == ".npy":
        np.save(path, _scribble(np.load(path)))
    else:
        _rewrite_npz(path, lambda a: a.update(value=_scribble(a["value"])))


@pytest.mark.parametrize("how", ["npz of another entry", "both files of another entry",
                                 "array partly overwritten"])
def test_a_frame_entry_that_is_not_the_one_asked_for_is_never_served(cache, how):
    a, b = _spec(1), _spec(2)
    good = cache.get(a)
    cache.get(b)
    pa, pb = cache.path(a), cache.path(b)
    if how == "npz of another entry":
        shutil.copyfile(pb.with_suffix(".npz"), pa.with_suffix(".npz"))
    elif how == "both files of another entry":
        for suffix in (".npz", ".json"):
            shutil.copyfile(pb.with_suffix(suffix), pa.with_suffix(suffix))
    else:
        _rewrite_npz(pa.with_suffix(".npz"), lambda x: x.update(left=_scribble(x["left"])))
    assert cache.load(a) is None
    again = cache.get(a)
    assert cache.render.calls == 3 and np.array_equal(again.left, good.left)
    bad = [s for s in cache.verify() if not s.ok]
    assert bad == [] and cache.load(a) is not None  # replaced by a sound entry


@pytest.mark.parametrize("how", ["partly overwritten", "another entry's file"])
def test_a_memoised_array_that_is_not_the_one_asked_for_is_built_again(tmp_path, how):
    builds = []

    def build(v):
        builds.append(v)
        return np.full((8, 8), float(v), np.float32)

    a = cached_array("range", lambda: build(1), fingerprint="frame A|code", root=tmp_path)
    cached_array("other", lambda: build(2), fingerprint="frame B|code", root=tmp_path)
    path_a = _memo(tmp_path, "range")
    if how == "partly overwritten":
        _overwrite_memo(path_a)
    else:
        shutil.copyfile(_memo(tmp_path, "other"), path_a)
    again = cached_array("range", lambda: build(1), fingerprint="frame A|code", root=tmp_path)
    assert np.array_equal(again, a) and builds == [1, 2, 1]  # built again, not served


@pytest.mark.parametrize("how", ["partly overwritten", "another frame's range"])
def test_a_damaged_stereo_range_memo_does_not_change_the_range(cache, tmp_path, how):
    cfg = PipelineConfig(cues=Cues(length=1.0, diameter=0.1), max_disparity=8)
    for s in (1, 2):
        cache.get(_spec(s))
    frames = {s: cache.load(_spec(s)) for s in (1, 2)}  # as loaded: with range, disparity
    keys = {s: cache.key(_spec(s)) for s in (1, 2)}
    fresh, facts = frame_range(frames[1], cfg, frame_key=keys[1], cache_root=str(tmp_path))
    frame_range(frames[2], cfg, frame_key=keys[2], cache_root=str(tmp_path))
    memos = sorted((tmp_path / "arrays").glob("range-*"))
    assert len(memos) == 2
    (mine,) = [p for p in memos if np.array_equal(_stored(p)[1], fresh.astype(np.float32))]
    if how == "partly overwritten":
        _overwrite_memo(mine)
    else:
        (other,) = [p for p in memos if p != mine]
        shutil.copyfile(other, mine)
    again, facts_again = frame_range(frames[1], cfg, frame_key=keys[1],
                                     cache_root=str(tmp_path))
    assert np.array_equal(again, fresh)
    assert facts_again == pytest.approx(facts, nan_ok=True)


def _stored(path) -> np.ndarray:
    if path.suffix == ".npy":
        return np.load(path)
    with np.load(path) as z:
        return z["value"]


def test_cache_verify_lists_one_bad_entry_of_each_kind_and_exits_1(cache, tmp_path):
    for seed in (1, 2, 3):
        cache.get(_spec(seed))
    cfg = PipelineConfig(cues=Cues(length=1.0, diameter=0.1), max_disparity=8)
    for seed in (1, 2):
        frame_range(cache.load(_spec(seed)), cfg, frame_key=cache.key(_spec(seed)),
                    cache_root=str(tmp_path))
    cached_array("gravel-0-64", lambda: np.arange(64.0), fingerprint="texture code",
                 root=tmp_path)
    p1, p2, p3 = (cache.path(_spec(s)) for s in (1, 2, 3))
    shutil.copyfile(p2.with_suffix(".npz"), p1.with_suffix(".npz"))  # another frame's
    _rewrite_npz(p3.with_suffix(".npz"), lambda x: x.update(depth=_scribble(x["depth"])))
    _overwrite_memo(_memo(tmp_path, "gravel"))  # a texture partly overwritten
    ranges = sorted((tmp_path / "arrays").glob("range-*"))
    shutil.copyfile(ranges[1], ranges[0])  # another frame's stereo range in its place
    out = subprocess.run([sys.executable, "-m", "harness", "cache", "verify", "--cache",
                          str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1, out.stdout + out.stderr
    bad = [line for line in out.stdout.splitlines() if " bad " in line]
    names = {cache.key(_spec(1)), cache.key(_spec(3)), _memo(tmp_path, "gravel").stem,
             ranges[0].stem}
    assert len(bad) == 4 and all(any(n in line for line in bad) for n in names), out.stdout
    assert "4 unsound" in out.stdout.splitlines()[-1]


def test_cache_verify_on_a_file_is_one_line_and_exit_2(tmp_path):
    (tmp_path / "afile").write_text("x")
    out = subprocess.run([sys.executable, "-m", "harness", "cache", "verify", "--cache",
                          str(tmp_path / "afile")], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1
    assert "is a file, not a folder" in out.stderr and "Traceback" not in out.stderr
