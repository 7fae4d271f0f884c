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
