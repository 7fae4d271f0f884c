"""Shared fixtures: fixed seeds, small real images."""

from __future__ import annotations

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
