"""scenes: synthetic stereo frames with exact ground truth, rendered off-screen.

Scene specs (:mod:`scenes.spec`) are frozen dataclasses hashed to a content key;
:func:`scenes.render.render` turns one into a :class:`scenes.frame.Frame` with pyrender on
OSMesa (warped dot planes, ordnance on gravel, rock fields; world-scale textures,
range-dependent noise); :class:`scenes.cache.FrameCache` keeps frames by hash. Knows
nothing of detectors; shares only :mod:`rangescale.camera` with the method.
"""

from scenes.cache import FrameCache, cache_dir
from scenes.families import FAMILIES, family_specs
from scenes.frame import Frame, load_frame, save_frame
from scenes.spec import NoiseSpec, ObjectSpec, RigSpec, SceneSpec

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
    "load_frame",
    "save_frame",
]
