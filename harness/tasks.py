"""Top-level task functions (picklable, so worker processes and Dask can run them)."""

from __future__ import annotations

from scenes.cache import FrameCache
from scenes.spec import SceneSpec


def render_frame(job: tuple[dict, str]) -> str:
    """Make sure the frame of a spec is in the cache at ``root``; return its path."""
    spec_dict, root = job
    cache = FrameCache(root)
    spec = SceneSpec.from_dict(spec_dict)
    if spec not in cache:
        cache.get(spec)
    return str(cache.path(spec))
