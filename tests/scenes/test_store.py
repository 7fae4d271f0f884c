"""The on-disk store and the fingerprints its keys follow (cold caches, code changes)."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import numpy as np
import pytest

import scenes.fingerprint as fp
import scenes.textures as textures
from scenes.store import atomic_write_text, cached_array, memo_key
from tests.limits import SHORT_S


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    """Point every cache at a new empty folder and forget the in-process memos."""
    monkeypatch.setenv("RANGESCALE_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    textures.gravel_texture.cache_clear()
    textures.dot_texture.cache_clear()
    yield tmp_path / "cache"
    textures.gravel_texture.cache_clear()
    textures.dot_texture.cache_clear()


def test_every_texture_builds_from_an_empty_cache(empty_cache):
    # The gravel is drawn (not read from a warm cache), tileable, and memoised on disk.
    gravel = textures.gravel_texture(0)
    size = round(textures.GRAVEL_TILE_M / textures.GRAVEL_TEXEL_M)
    assert gravel.shape == (size, size, 3) and gravel.dtype == np.uint8
    assert gravel.std() > 10  # pebbles, not a flat fill
    assert len(list((empty_cache / "arrays").glob("gravel-*.npz"))) == 1
    textures.gravel_texture.cache_clear()
    assert np.array_equal(textures.gravel_texture(0), gravel)  # from disk, same bytes
    albedo, label = textures.dot_texture(0.06)
    assert albedo.shape[:2] == label.shape and set(np.unique(label)) == {0, 255}
    # Periodic: the tile's opposite borders continue each other (no seam to detect).
    # Unrelated columns differ about twice as much as neighbours (measured 46 vs 24).
    g = gravel.astype(int)
    step = np.abs(np.diff(g, axis=1)).mean()
    seam = np.abs(g[:, 0] - g[:, -1]).mean()
    far = np.abs(g[:, 0] - g[:, size // 2]).mean()
    assert seam < 1.3 * step < far


def test_a_changed_fingerprint_gives_a_new_key_and_the_same_one_reuses(tmp_path):
    calls = []

    def build():
        calls.append(1)
        return np.arange(5.0)

    a = cached_array("x", build, fingerprint="code v1", root=tmp_path)
    b = cached_array("x", build, fingerprint="code v1", root=tmp_path)
    assert np.array_equal(a, b) and len(calls) == 1  # unchanged: reused
    cached_array("x", build, fingerprint="code v2", root=tmp_path)
    assert len(calls) == 2  # changed: built again under a new key
    assert memo_key("x", "code v1") != memo_key("x", "code v2")
    assert len(list((tmp_path / "arrays").glob("x-*.npz"))) == 2


def test_a_damaged_memo_is_built_again(tmp_path):
    cached_array("y", lambda: np.ones(3), fingerprint="f", root=tmp_path)
    path = next((tmp_path / "arrays").glob("y-*.npz"))
    path.write_bytes(path.read_bytes()[:20])  # truncated
    assert np.array_equal(cached_array("y", lambda: np.full(3, 2.0), fingerprint="f",
                                       root=tmp_path), np.full(3, 2.0))


def test_source_digest_follows_the_bytes_of_the_sources(tmp_path, monkeypatch):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    monkeypatch.setattr(fp, "ROOT", tmp_path)
    before = fp.source_digest(["pkg/a.py"])
    assert fp.source_digest(["pkg/a.py"]) == before
    (tmp_path / "pkg" / "a.py").write_text("x = 2\n")
    assert fp.source_digest(["pkg/a.py"]) != before
    assert fp.source_digest(["pkg/a.py", "pkg/gone.py"]) != fp.source_digest(["pkg/a.py"])


def test_render_fingerprint_covers_the_generators_and_pixel_libraries():
    assert {"scenes/render.py", "scenes/meshes.py", "scenes/textures.py"} <= set(
        fp.RENDER_SOURCES)
    assert {"pyrender", "Mesa", "opencv-python-headless", "numpy"} <= set(fp.RENDER_LIBRARIES)
    versions = fp.library_versions(fp.RENDER_LIBRARIES)
    assert versions["numpy"] == np.__version__ and versions["Mesa"] != "not found"


def test_code_fingerprint_records_revision_and_uncommitted_changes():
    code = fp.code_fingerprint()
    assert len(code["digest"]) == 16 and code["files"] > 30
    assert code["uncommitted_changes"] in (True, False, None)
    assert set(fp.CODE_LIBRARIES) <= set(code["libraries"])


def test_atomic_writes_honour_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        os.umask(0o077)
        atomic_write_text(tmp_path / "b.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "b.txt").stat().st_mode) == 0o600
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_numpy_alias_exists_after_importing_the_gl_door():
    # pyrender 0.1.45 needs np.infty, which numpy 2 removed; the shim must survive lint.
    code = "import numpy as np; import scenes.gl; assert np.infty == np.inf; print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=SHORT_S, env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert out.stdout.strip() == "ok", out.stderr
