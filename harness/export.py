"""``harness export``: an experiment's frames in the layouts other stereo tools read.

Middlebury 2014 style, one folder per frame (``NAME`` = the scene's name and seed,
``table1-07-s0``)::

    OUT/NAME/im0.png, im1.png     8-bit grey, as the matcher sees them (noise included)
    OUT/NAME/disp0.pfm            left disparity, float32, inf where there is no truth
    OUT/NAME/mask0nocc.png        255 seen by both cameras, 128 occluded in the right
                                  view, 0 no ground truth
    OUT/NAME/calib.txt            cam0, cam1, doffs, baseline (mm), width, height,
                                  ndisp, isint, vmin, vmax

KITTI 2015 style (``NNNNNN`` = the frame's index)::

    OUT/image_2/NNNNNN_10.png, image_3/NNNNNN_10.png      left and right images
    OUT/disp_occ_0/NNNNNN_10.png, disp_noc_0/NNNNNN_10.png
                                  uint16 disparity * 256, 0 = invalid; occ: every pixel
                                  with ground truth, noc: those the right camera sees
    OUT/obj_map/NNNNNN_10.png     uint8, 0 ground, 1.. the objects (KITTI's foreground)
    OUT/calib_cam_to_cam/NNNNNN.txt   P_rect_02, P_rect_03 (rectified projections)

Beside both, what the harness knows and they do not: the range (PFM, metres, inf where
nothing was hit: ``range0.pfm`` / ``range_2/``), the instance mask (16-bit PNG, 0
nothing, 1 terrain, 2.. objects, ids as in the records: ``instance0.png`` /
``instance_2/``), and the spec, rig and object records (JSON: ``frame.json`` /
``frames/NNNNNN.json``, written last: a frame with its JSON is complete). The encodings
are those of :mod:`scenes.formats`.

``OUT/manifest.json`` has the experiment, its config hash, the seeds, the code
fingerprint, the renderer's fingerprint, the range bands, and one entry per frame (name,
scene, scene hash, seed, frame cache key). Frames are rendered or taken from the frame
cache by the executor's workers (local processes or Dask) with a progress bar; an export
resumes: a frame whose JSON names today's frame cache key and export code is kept.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from filelock import FileLock, Timeout

from harness.config import Experiment, load_experiment
from harness.executor import run_tasks
from scenes import frame_cache
from scenes.fingerprint import code_fingerprint, fingerprint, render_fingerprint
from scenes.formats import (
    KITTI,
    MASK_OCCLUDED,
    MASK_UNKNOWN,
    MASK_VISIBLE,
    MIDDLEBURY,
    Calibration,
    Layout,
    encode_image,
    encode_kitti_disparity,
    encode_pfm,
    encode_png,
    kitti_calib,
    layout,
    middlebury_calib,
)
from scenes.frame import Frame
from scenes.spec import SceneSpec
from scenes.store import atomic_write_bytes, atomic_write_text, cache_dir

#: Version of the exported layout; frames exported under another are written again.
EXPORT_SCHEMA = 1
#: Sources whose code decides an exported file's bytes (beside the rendered frame).
EXPORT_SOURCES = ("scenes/formats.py", "harness/export.py")
EXPORT_LIBRARIES = ("numpy", "opencv-python-headless")
#: Instance ids at or above this are objects (0 is nothing, 1 the terrain).
FIRST_OBJECT_ID = 2


class ExportFailed(RuntimeError):
    """Some frames could not be exported; the others were written."""


@dataclass(frozen=True)
class ExportJob:
    """One frame to export: its spec, the frame cache, the layout, its name there and
    the disparity search bound of the experiment (for ``ndisp``)."""

    spec: SceneSpec
    cache_root: str
    layout: str
    name: str
    max_disparity: int


def export_code() -> str:
    """Digest of the code and libraries that turn a frame into files."""
    return fingerprint(EXPORT_SOURCES, EXPORT_LIBRARIES)


def _calibration(frame: Frame, max_disparity: int) -> Calibration:
    """The frame's calibration with Middlebury's bounds: ``vmin`` / ``vmax`` the true
    disparities' floor and ceiling, ``ndisp`` at least the experiment's search range
    and above the largest true disparity."""
    d = frame.disparity[np.isfinite(frame.disparity)]
    lo, hi = (math.floor(float(d.min())), math.ceil(float(d.max()))) if d.size else (0, 0)
    return Calibration.of_rig(frame.rig, ndisp=max(int(max_disparity), hi + 1), vmin=lo,
                              vmax=hi)


def _pfm_or_inf(values: np.ndarray, where: np.ndarray) -> bytes:
    return encode_pfm(np.where(where, values, np.float32(np.inf)).astype(np.float32))


def frame_files(frame: Frame, lay: Layout, name: str, *,
                max_disparity: int = 128) -> tuple[dict[str, bytes], dict]:
    """Every file of one frame in layout ``lay``, and what its record should say.

    Parameters
    ----------
    frame : Frame
        A rendered frame with its ground truth.
    lay : Layout
        :data:`scenes.formats.MIDDLEBURY` or :data:`scenes.formats.KITTI`.
    name : str
        The frame's name in the layout (folder or ``NNNNNN``).
    max_disparity : int
        The experiment's disparity search bound (Middlebury's ``ndisp`` is at least it).

    Returns
    -------
    files : dict of str to bytes
        Path relative to the set's folder -> contents; the frame's JSON record is not
        among them (the caller writes it last).
    facts : dict
        ``unrepresentable`` (KITTI: pixels whose disparity a uint16 cannot hold, stored
        as invalid) and ``obj_map`` (KITTI: obj_map value -> instance id).
    """
    hit = np.isfinite(frame.disparity)
    visible = frame.valid & hit
    instance = np.where(hit, frame.instance, 0)
    if instance.min() < 0:
        raise ValueError(f"frame {name}: negative instance ids cannot be written as PNG")
    cal = _calibration(frame, max_disparity)
    files = {lay.path("left", name): encode_png(encode_image(frame.left)),
             lay.path("right", name): encode_png(encode_image(frame.right)),
             lay.path("range", name): _pfm_or_inf(frame.range, hit),
             lay.path("instance", name): encode_png(instance.astype(np.uint16))}
    facts: dict = {}
    if lay is MIDDLEBURY:
        mask = np.full(hit.shape, MASK_UNKNOWN, np.uint8)
        mask[hit] = MASK_OCCLUDED
        mask[visible] = MASK_VISIBLE
        files[lay.path("disparity", name)] = _pfm_or_inf(frame.disparity, hit)
        files[lay.path("mask", name)] = encode_png(mask)
        files[lay.path("calib", name)] = middlebury_calib(cal).encode()
    else:
        occ, lost_occ = encode_kitti_disparity(frame.disparity, hit)
        noc, _ = encode_kitti_disparity(frame.disparity, visible)
        ids = [int(i) for i in np.unique(instance) if i >= FIRST_OBJECT_ID]
        if len(ids) > 255:
            raise ValueError(f"frame {name}: {len(ids)} objects do not fit KITTI's 8-bit "
                             "obj_map")
        lut = np.zeros(int(instance.max()) + 1, np.uint8)
        lut[ids] = np.arange(1, len(ids) + 1)
        files[lay.path("disparity", name)] = encode_png(occ)
        files[lay.path("disparity_noc", name)] = encode_png(noc)
        files[lay.path("objects", name)] = encode_png(lut[instance])
        files[lay.path("calib", name)] = kitti_calib(cal).encode()
        facts = {"unrepresentable": lost_occ,
                 "obj_map": {str(k): i for k, i in enumerate(ids, start=1)}}
    return files, facts


def export_frame(job: ExportJob) -> dict:
    """A worker's part: the frame (rendered on a miss) as ``{"files", "record"}``."""
    cache = frame_cache(job.cache_root)
    frame = cache.get(job.spec)
    lay = layout(job.layout)
    files, facts = frame_files(frame, lay, job.name, max_disparity=job.max_disparity)
    record = {"spec": frame.spec, "rig": frame.rig, "records": frame.records, **facts}
    return {"files": files, "record": record}


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-.") or "frame"


def frame_names(lay: Layout, frames: Sequence[tuple[int, SceneSpec]]) -> list[str]:
    """Names of the frames in the layout: KITTI's running index ``000000``; Middlebury's
    folder ``SCENE-sSEED`` (``table1-07-s0``), made unique by the index if needed."""
    if lay is KITTI:
        return [f"{i:06d}" for i in range(len(frames))]
    names, seen = [], set()
    for i, (seed, spec) in enumerate(frames):
        name = f"{_slug(spec.name or spec.content_hash())}-s{seed}"
        if name in seen:
            name = f"{name}-{i:06d}"
        seen.add(name)
        names.append(name)
    return names


def _record_path(out: Path, lay: Layout, name: str) -> Path:
    return out / lay.path("record", name)


def _finished(out: Path, lay: Layout, name: str, key: str, code: str) -> bool:
    """Whether a frame's export is complete and made by today's frame and export code."""
    try:
        rec = json.loads(_record_path(out, lay, name).read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(rec, dict):
        return False
    files = rec.get("files")
    return (rec.get("export_schema") == EXPORT_SCHEMA and rec.get("cache_key") == key
            and rec.get("export_code") == code and rec.get("layout") == lay.name
            and isinstance(files, list) and bool(files)
            and all(isinstance(f, str) and (out / f).is_file() for f in files))


def _claim(out: Path, lay: Layout, hashes: list[str], force: bool) -> None:
    """Make ``out`` this export's, refusing a folder that holds another set."""
    manifest = out / "manifest.json"
    if manifest.exists():
        try:
            held = json.loads(manifest.read_text())
        except ValueError:
            held = None
        same = (isinstance(held, dict) and held.get("layout") == lay.name
                and [f.get("scene_hash") for f in held.get("frames", [])] == hashes)
        if same:
            return
        if not force:
            what = (f"{held.get('experiment')!r} in the {held.get('layout')} layout"
                    if isinstance(held, dict) else "an unreadable manifest")
            raise ValueError(f"{out} holds another export ({what}); choose another --out or "
                             "pass --force to replace it")
    elif out.is_dir() and any(p.name != ".lock" for p in out.iterdir()) and not force:
        raise ValueError(f"{out} is not empty and is not an export folder; choose another "
                         "--out or pass --force to replace its contents")
    for p in out.iterdir():
        if p.name != ".lock":
            shutil.rmtree(p) if p.is_dir() else p.unlink()


def export_experiment(experiment: str | Path, *, format: str, out: str | Path,
                      seed: int | None = None, seeds: Sequence[int] | None = None,
                      workers: int | None = None, dask: str | None = None,
                      cache_root: str | Path | None = None, quiet: bool = False,
                      force: bool = False) -> Path:
    """Export (or resume exporting) an experiment's frames; return the folder.

    Parameters
    ----------
    experiment : str or Path
        A shipped experiment's name or a ``.toml`` file (rendered scenes only).
    format : {"middlebury", "kitti"}
        The layout.
    out : str or Path
        The folder; it belongs to one set of frames in one layout (another is refused
        unless ``force``).
    seed, seeds : optional
        Scene seeds replacing the file's, as for ``harness run``.
    workers, dask, quiet
        As for :func:`harness.executor.run_tasks`.
    cache_root : optional
        The frame cache (default :func:`scenes.store.cache_dir`).

    Raises
    ------
    ExportFailed
        After writing everything else, when frames failed.
    ValueError
        For a bad experiment or layout, a folder holding another set, or one in use.
    """
    lay = layout(format)
    if seed is not None and seeds is not None:
        raise ValueError("give `seed` or `seeds`, not both")
    if not isinstance(out, str | Path) or not str(out).strip():
        raise ValueError(f"`--out` must name a folder, got {out!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"`--out` {str(out)!r} is an existing file, not a folder")
    first = load_experiment(experiment, seed=seed)
    if first.pairs_dir is not None:
        raise ValueError(f"experiment {first.name!r} reads its pairs from files "
                         f"({first.pairs_dir}); only rendered scenes are exported")
    seed_list = tuple(seeds) if seeds is not None else tuple(first.seeds)
    if not seed_list:
        raise ValueError("`seeds` is empty")
    exps = {s: load_experiment(experiment, seed=s) for s in seed_list}
    exp = exps[seed_list[0]]
    frames = [(s, spec) for s in seed_list for spec in exps[s].scene_specs()]
    names = frame_names(lay, frames)
    root = str(Path(cache_root) if cache_root is not None else cache_dir())
    cache = frame_cache(root)
    keys = [cache.key(spec) for _, spec in frames]
    code = export_code()
    out.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(out / ".lock"))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise ValueError(f"another `harness export` is writing {out}; wait for it or "
                         "choose another --out") from None
    try:
        _claim(out, lay, [spec.content_hash() for _, spec in frames], force)
        return _export(exp, experiment, lay, out, frames, names, keys, code, root,
                       workers=workers, dask=dask, quiet=quiet)
    finally:
        lock.release()


def _export(exp: Experiment, source, lay: Layout, out: Path, frames, names, keys, code,
            root: str, *, workers, dask, quiet) -> Path:
    todo = [i for i, (name, key) in enumerate(zip(names, keys, strict=True))
            if not _finished(out, lay, name, key, code)]
    jobs = [ExportJob(frames[i][1], root, lay.name, names[i], exp.pipeline.max_disparity)
            for i in todo]
    failures: list[dict] = []
    t0 = time.perf_counter()
    manifest = _manifest(exp, source, lay, frames, names, keys, code, root)
    atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=1))
    interrupted = False
    results = run_tasks(export_frame, jobs, workers=workers, dask=dask,
                        desc=f"export {exp.name}", quiet=quiet)
    try:
        for j, value, err in results:
            i = todo[j]
            seed, spec = frames[i]
            if err is not None:
                failures.append({"name": names[i], "scene": spec.name, **err.as_dict()})
                continue
            for rel, data in value["files"].items():
                atomic_write_bytes(out / rel, data)
            record = {"export_schema": EXPORT_SCHEMA, "layout": lay.name, "name": names[i],
                      "index": i, "scene": spec.name, "scene_hash": spec.content_hash(),
                      "seed": seed, "frame_seed": spec.seed, "cache_key": keys[i],
                      "export_code": code, "files": sorted(value["files"]),
                      **value["record"]}
            atomic_write_text(_record_path(out, lay, names[i]),
                              json.dumps(record, indent=1, sort_keys=True))
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        results.close()
        done = [n for n, k in zip(names, keys, strict=True) if _finished(out, lay, n, k, code)]
        manifest.update({
            "finished": done, "failures": failures, "interrupted": interrupted,
            "complete": len(done) == len(names),
            "timings": {"wall_s": round(time.perf_counter() - t0, 3),
                        "frames_written": len(todo) - len(failures),
                        "frames_reused": len(names) - len(todo)}})
        atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=1))
    if failures:
        f = failures[0]
        raise ExportFailed(f"{len(failures)} of {len(names)} frames failed ({f['name']}: "
                           f"{f['type']}: {f['message']})".splitlines()[0]
                           + f"; the others are in {out}; run the same command to resume")
    return out


def _manifest(exp: Experiment, source, lay: Layout, frames, names, keys, code: str,
              root: str) -> dict:
    return {
        "export_schema": EXPORT_SCHEMA, "layout": lay.name, "experiment": exp.name,
        "kind": exp.kind, "experiment_source": str(source), "config": exp.raw,
        "config_hash": exp.config_hash, "seeds": sorted({s for s, _ in frames}),
        "code": code_fingerprint(), "export_code": code,
        "render_fingerprint": render_fingerprint(),
        "range_bands": list(exp.evaluation.range_bands),
        "max_disparity": exp.pipeline.max_disparity, "frame_cache": root,
        "encoding": {
            "images": "8-bit grey PNG, round(255 * clip(I, 0, 1) ** (1 / 2.2)) of the "
                      "linear grey image I, noise included",
            "disparity": ("PFM float32 (rows bottom to top), inf = no ground truth"
                          if lay is MIDDLEBURY else
                          "uint16 PNG, round(disparity * 256), 0 = invalid"),
            "range": "PFM float32, metres along the ray, inf = nothing hit",
            "instance": "uint16 PNG: 0 nothing, 1 terrain, 2.. objects (ids of the records)",
        },
        "frames": [{"index": i, "name": n, "scene": spec.name,
                    "scene_hash": spec.content_hash(), "seed": s, "frame_seed": spec.seed,
                    "cache_key": k}
                   for i, ((s, spec), n, k) in enumerate(zip(frames, names, keys,
                                                             strict=True))],
    }
