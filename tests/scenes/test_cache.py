"""The frame cache verifies every entry on load: a damaged or wrong entry is a miss, is
rendered again and replaced; `harness cache` reports and clears. No GL: a counting fake
renderer makes the frames."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from scenes.cache import FrameCache
from scenes.frame import ARRAYS, DERIVED, Frame
from scenes.spec import SceneSpec
from tests.limits import SHORT_S


class FakeRenderer:
    """Frames of the spec's rig size whose pixels depend on the seed; counts calls."""

    def __init__(self):
        self.calls = 0

    def __call__(self, spec: SceneSpec) -> Frame:
        self.calls += 1
        h, w = spec.rig.height_px, spec.rig.width
        rng = np.random.default_rng(spec.seed)
        arrays = {}
        for name, dtype in ARRAYS.items():
            if name in DERIVED:
                continue
            shape = (h, w, 3) if name.endswith("_rgb") else (h, w)
            arrays[name] = (rng.random(shape) * (255 if dtype == np.uint8 else 1)).astype(dtype)
        arrays["depth"] = np.full((h, w), 5.0, np.float32)
        rig = {"fx": spec.rig.fx, "fy": spec.rig.fx, "cx": (w - 1) / 2, "cy": (h - 1) / 2,
               "width": w, "height": h, "baseline": spec.rig.baseline}
        return Frame(arrays, spec.to_dict(), rig, [{"id": 2, "kind": "rock"}])


def _spec(seed: int = 1) -> SceneSpec:
    from scenes.spec import RigSpec

    return SceneSpec("rockfield", seed, rig=RigSpec(width=48, height_px=32, fx=40.0),
                     name=f"fake/{seed}")


@pytest.fixture
def cache(tmp_path):
    return FrameCache(tmp_path, render=FakeRenderer())


def test_a_sound_entry_is_served_without_rendering(cache):
    first = cache.get(_spec())
    again = cache.get(_spec())
    assert cache.render.calls == 1
    assert np.array_equal(first.left, again.left) and again.range.shape == (32, 48)


def _damage(path, how: str):
    npz, meta = path.with_suffix(".npz"), path.with_suffix(".json")
    data = npz.read_bytes()
    if how == "truncated":
        npz.write_bytes(data[: len(data) // 2])
    elif how == "zero-length":
        npz.write_bytes(b"")
    elif how == "bit-flipped":
        b = bytearray(data)
        for i in range(200, len(b) - 200, 97):
            b[i] ^= 0xFF
        npz.write_bytes(bytes(b))
    elif how == "bad json":
        meta.write_text("{not json")
    elif how == "json list":
        meta.write_text("[]")
    elif how == "other key":
        m = json.loads(meta.read_text())
        meta.write_text(json.dumps({**m, "key": "0" * 20}))
    elif how == "other spec":
        m = json.loads(meta.read_text())
        meta.write_text(json.dumps({**m, "spec": _spec(2).to_dict()}))
    elif how == "wrong shape":
        with np.load(npz) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["left"] = arrays["left"][:-1]
        np.savez(npz.with_suffix(""), **arrays)
    elif how == "missing array":
        with np.load(npz) as z:
            arrays = {k: z[k] for k in z.files if k != "instance"}
        np.savez(npz.with_suffix(""), **arrays)
    elif how == "wrong dtype":
        with np.load(npz) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["valid"] = arrays["valid"].astype(np.float64)
        np.savez(npz.with_suffix(""), **arrays)


DAMAGE = ["truncated", "zero-length", "bit-flipped", "bad json", "json list", "other key",
          "other spec", "wrong shape", "missing array", "wrong dtype"]


@pytest.mark.parametrize("how", DAMAGE)
def test_a_bad_entry_is_a_miss_rendered_again_and_replaced(cache, how):
    spec = _spec()
    good = cache.get(spec)
    _damage(cache.path(spec), how)
    assert cache.load(spec) is None  # never served
    again = cache.get(spec)
    assert cache.render.calls == 2 and np.array_equal(again.left, good.left)
    assert cache.load(spec) is not None  # replaced by a sound entry


@pytest.mark.parametrize("how", ["truncated", "bit-flipped", "wrong shape", "other key"])
def test_verify_finds_bad_entries_and_remove_deletes_them(cache, how):
    for seed in (1, 2, 3):
        cache.get(_spec(seed))
    _damage(cache.path(_spec(2)), how)
    statuses = cache.verify()
    assert sum(not s.ok for s in statuses) == 1 and len(statuses) == 3
    cache.verify(remove=True)
    assert len(list(cache.entries())) == 2 and all(s.ok for s in cache.verify())


def test_a_miss_without_a_renderer_is_a_clear_error(tmp_path):
    with pytest.raises(LookupError, match="no renderer"):
        FrameCache(tmp_path).get(_spec())


def test_the_cache_command_reports_verifies_and_clears(tmp_path):
    cache = FrameCache(tmp_path, render=FakeRenderer())
    for seed in (1, 2):
        cache.get(_spec(seed))
    _damage(cache.path(_spec(1)), "truncated")

    def harness(*args):
        return subprocess.run([sys.executable, "-m", "harness", "cache", *args,
                               "--cache", str(tmp_path)], capture_output=True, text=True,
                              timeout=SHORT_S)

    info = harness("info")
    assert info.returncode == 0 and "frames              2" in info.stdout
    bad = harness("verify")
    assert bad.returncode == 1 and "2 frames, 0 arrays, 1 unsound" in bad.stdout
    fixed = harness("verify", "--remove")
    assert fixed.returncode == 1 and "(removed)" in fixed.stdout  # damage is reported
    assert harness("verify").returncode == 0
    cleared = harness("clear")
    assert cleared.returncode == 0 and not list(cache.entries())
