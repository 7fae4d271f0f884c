"""scenes: synthetic stereo frames with exact ground truth, rendered off-screen.

Scene specs (:mod:`scenes.spec`) are frozen dataclasses hashed to a content key;
:func:`scenes.render.render` turns one into a :class:`scenes.frame.Frame` with pyrender on
OSMesa (warped dot planes, ordnance on gravel, rock fields; world-scale textures,
range-dependent noise); :class:`scenes.cache.FrameCache` keeps frames by that key and the
renderer's code fingerprint, and :func:`frame_cache` wires the two together. Knows
nothing of detectors; shares only :mod:`rangescale.camera` with the method.
"""

from __future__ import annotations

# isort: off
# First: importing rangescale fixes numpy's CPU dispatch before numpy loads
# (rangescale._dispatch); the camera model is the piece scenes shares anyway.
import rangescale.camera  # noqa: F401
# isort: on

import os

from scenes import render as _render_module  # as a module: `scenes.render` stays one
from scenes.cache import FrameCache
from scenes.families import FAMILIES, family_specs
from scenes.frame import Frame, load_frame, save_frame
from scenes.spec import NoiseSpec, ObjectSpec, RigSpec, SceneSpec
from scenes.store import cache_dir


def frame_cache(root: str | os.PathLike | None = None) -> FrameCache:
    """A :class:`FrameCache` at ``root`` (default :func:`cache_dir`) that renders on a miss."""
    return FrameCache(root, render=_render_module.render)


__all__ = [
    "FAMILIES",
    "Frame",
    "FrameCache",
    "NoiseSpec",
    "ObjectSpec",
    "RigSpec",
    "SceneSpec",
    "cache_dir",
    "family_specs",
    "frame_cache",
    "load_frame",
    "save_frame",
]
