"""``[pipeline] range_source = "disparity-files"``: an outside matcher's disparities as the
range every method uses, in place of :func:`rangescale.stereo_match`.

The files follow the benchmark's own convention for results, relative to
``disparity_dir``: Middlebury ``NAME/disp0.pfm`` (float32, ``inf`` = no value), KITTI
``disp_0/NNNNNN_10.png`` (uint16 disparity * 256, 0 = no value), ``NAME`` / ``NNNNNN``
being the frame's name in the set they were computed on:

- rendered scenes: the set ``harness export`` wrote (``export_dir``); its manifest maps
  each frame (by scene hash) to its name and records the frame cache key it was exported
  under, so disparities computed on images of other renderer code are refused;
- real pairs (``[scenes] source = "files"``): the pair's own name in its folder.

Invalid values become holes, filled by the pipeline's ``fill`` as the matcher's are. The
files' bytes enter the run's code digest (:func:`files_digest`), so a finished frame is
computed again when the matcher's output changes.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from scenes.formats import Layout, layout
from scenes.frame import Frame
from scenes.spec import SceneSpec

#: The result files a digest covers, by suffix.
RESULT_SUFFIXES = (".pfm", ".png")


@lru_cache(maxsize=8)
def _export_index(export_dir: str, mtime_ns: int) -> tuple[Layout, dict[str, dict]]:
    """An export's layout and its frames by scene hash (``mtime_ns``: re-read when the
    manifest changes)."""
    path = Path(export_dir) / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
        lay = layout(manifest["layout"])
        frames = {f["scene_hash"]: f for f in manifest["frames"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path} is not the manifest of `harness export` "
                         f"({type(exc).__name__}: {exc})".splitlines()[0]) from None
    return lay, frames


def export_index(export_dir: str | Path) -> tuple[Layout, dict[str, dict]]:
    """The layout of an exported set and its frame entries by scene hash."""
    path = Path(export_dir) / "manifest.json"
    try:
        mtime = path.stat().st_mtime_ns
    except OSError:
        raise FileNotFoundError(f"no export manifest {str(path)!r} (write the set with "
                                "`harness export`)") from None
    return _export_index(str(Path(export_dir)), mtime)


def disparity_path(frame: Frame, cfg) -> tuple[Path, Layout, dict | None]:
    """Where the matcher's disparity of ``frame`` is, its layout, and the export's entry
    for the frame (``None`` for a real pair)."""
    spec = frame.spec
    root = Path(cfg.disparity_dir)
    if spec.get("family") == "files":  # a real pair: named by its own folder
        lay = layout(spec["layout"])
        return lay.result_file(root, spec["name"]), lay, None
    if cfg.export_dir is None:
        raise ValueError("`export_dir` is needed to find the disparity files of rendered "
                         "scenes")
    lay, frames = export_index(cfg.export_dir)
    scene_hash = SceneSpec.from_dict(spec).content_hash()
    entry = frames.get(scene_hash)
    if entry is None:
        raise ValueError(f"frame {spec.get('name') or scene_hash} (scene hash {scene_hash}) "
                         f"is not in the export {cfg.export_dir}; export this experiment's "
                         "frames with `harness export` and run the matcher on them")
    return lay.result_file(root, entry["name"]), lay, entry


def frame_disparity(frame: Frame, cfg, *, frame_key: str | None = None) -> NDArray[np.float32]:
    """The outside matcher's disparity of ``frame``, float32, NaN where it has none.

    Parameters
    ----------
    frame : Frame
        A rendered frame (found through the export's manifest) or a real pair.
    cfg : PipelineConfig
        Its ``disparity_dir`` and ``export_dir``.
    frame_key : str, optional
        The frame's cache key; it must be the one the frame was exported under, else the
        matcher saw images of other renderer code.

    Raises
    ------
    FileNotFoundError
        When the frame's file is missing (naming it).
    ValueError
        When the file is unreadable or not of the frame's shape, or the frame is not in
        the export, or was exported by other renderer code.
    """
    path, lay, entry = disparity_path(frame, cfg)
    if entry is not None and frame_key is not None and entry.get("cache_key") != frame_key:
        raise ValueError(f"frame {entry['name']} of the export {cfg.export_dir} was rendered "
                         "by other renderer code than today's (frame cache key "
                         f"{entry.get('cache_key')} != {frame_key}); export it again and "
                         "rerun the matcher on it")
    if not path.is_file():
        raise FileNotFoundError(f"no disparity file {str(path)!r} for frame "
                                f"{entry['name'] if entry else frame.spec.get('name')}")
    values = lay.read_disparity(path)
    shape = (int(frame.rig["height"]), int(frame.rig["width"]))
    if values.shape != shape:
        raise ValueError(f"{path} is {values.shape[1]}x{values.shape[0]} pixels, the frame "
                         f"is {shape[1]}x{shape[0]}")
    return values


def files_digest(cfg) -> str:
    """Digest (hex, 16 chars) of the result files under ``cfg.disparity_dir`` (their
    relative paths and bytes) and of the export's frame entries (names, cache keys)."""
    root = Path(cfg.disparity_dir)
    h = hashlib.sha256()
    for p in sorted(p for p in root.rglob("*") if p.suffix in RESULT_SUFFIXES
                    and p.is_file()):
        h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    if cfg.export_dir is not None:  # its frames, not its timings
        _lay, frames = export_index(cfg.export_dir)
        h.update(json.dumps(frames, sort_keys=True).encode())
    return h.hexdigest()[:16]
