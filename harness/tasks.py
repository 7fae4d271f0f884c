"""One task per frame and experiment kind: top-level functions of a picklable job.

A worker receives the parsed :class:`~harness.config.Experiment` and the frame's
:class:`~scenes.spec.SceneSpec` (frozen, picklable), never a name to re-read, so a remote
Dask worker and a file edited mid-run cannot change what is computed. Each kind's task
loads the frame, takes the shared range from :func:`harness.pipeline.frame_range` and
runs the methods through :func:`harness.pipeline.run_method` or
:func:`harness.pipeline.recognise`.

A task returns ``{"rows": [...], ...}``: ``rows`` become ``results.csv``; recognition
tasks also give ``outcomes`` (one per object and method) and ``false_positives``.
``figures`` (name -> PNG bytes) are written by the runner into ``RUN/figures/``, so that
``harness report`` reads only the run folder.
"""

from __future__ import annotations

import itertools
import json
import math
import resource
import time
from dataclasses import dataclass

import cv2
import numpy as np

from harness.config import Experiment
from harness.misses import analyse
from harness.pipeline import (
    MethodError,
    frame_range,
    recognise,
    run_method,
    scale_constant,
    scale_facts,
)
from harness.sandbox import DEFAULT_TIME_LIMIT, time_limit
from harness.scoring import score_frame
from reports._io import encode_png
from scenes import frame_cache
from scenes.frame import Frame
from scenes.spec import SceneSpec


@dataclass(frozen=True)
class TaskJob:
    """What a worker needs for one frame: the experiment, the frame's spec, the seed of
    the experiment it belongs to, the frame cache's root, whether to return the figure
    data of this frame, and the time limit of each plug-in call in seconds."""

    experiment: Experiment
    spec: SceneSpec
    seed: int
    cache_root: str
    artefacts: bool = False
    time_limit: float = DEFAULT_TIME_LIMIT


def render_frame(job: tuple[dict, str]) -> str:
    """Make sure the frame of a spec is in the cache at ``root``; return its path."""
    spec_dict, root = job
    cache = frame_cache(root)
    spec = SceneSpec.from_dict(spec_dict)
    cache.get(spec)
    return str(cache.path(spec))


def _load(job: TaskJob) -> tuple[Frame, str]:
    cache = frame_cache(job.cache_root)
    return cache.get(job.spec), cache.key(job.spec)


def _frame_range_scale(job: TaskJob) -> tuple[Frame, np.ndarray, dict]:
    """A frame, the range its methods use, and the stereo and scale-coverage facts per
    range band of the experiment (:func:`harness.pipeline.scale_facts`)."""
    exp = job.experiment
    frame, key = _load(job)
    range_m, facts = frame_range(frame, exp.pipeline, frame_key=key,
                                 cache_root=job.cache_root)
    facts.update(scale_facts(frame, exp.pipeline, range_m,
                             bands=exp.evaluation.range_bands))
    return frame, range_m, facts


def _base_row(job: TaskJob) -> dict:
    """The columns every row of a frame starts with; ``clutter`` is the scene's clutter
    density (NaN for specs that have none), so that a regime report can group by it."""
    clutter = getattr(job.spec, "clutter", None)
    return {"experiment": job.experiment.name, "scene": job.spec.name,
            "scene_hash": job.spec.content_hash(), "frame_seed": job.spec.seed,
            "clutter": float(clutter) if clutter is not None else float("nan")}


def _display(image: np.ndarray) -> np.ndarray:
    """Linear grey in [0, 1] to gamma-encoded 8-bit, for figures."""
    return (np.clip(image, 0, 1) ** (1 / 2.2) * 255).astype(np.uint8)


def los_angle(yaw_deg: float) -> float:
    """Angle in degrees (0-90) between an object's axis and the line of sight to it."""
    a = abs(float(yaw_deg)) % 180.0
    return min(a, 180.0 - a)


def object_crop(frame: Frame, record: dict, *, size: int = 128) -> tuple[list[int], bytes]:
    """A small PNG of the left image around an object, and its box ``[x0, y0, x1, y1]``."""
    h, w = frame.left.shape
    (u0, v0), (u1, v1) = record["axis_px"]
    width = frame.rig["fx"] * record["diameter"] / record["range_m"]
    pad = max(16.0, 1.5 * width)
    x0, x1 = int(max(0, min(u0, u1) - pad)), int(min(w, max(u0, u1) + pad + 1))
    y0, y1 = int(max(0, min(v0, v1) - pad)), int(min(h, max(v0, v1) + pad + 1))
    crop = _display(frame.left[y0:y1, x0:x1])
    scale = size / max(crop.shape)
    if scale < 1:
        crop = cv2.resize(crop, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return [x0, y0, x1, y1], encode_png(crop)


def recognition_task(job: TaskJob) -> dict:
    """One frame of a recognition experiment: every method's candidates and scores,
    one outcome per object and method, one row per false positive."""
    exp = job.experiment
    t0 = time.perf_counter()
    frame, key = _load(job)
    t_frame = time.perf_counter() - t0
    t0 = time.perf_counter()
    range_m, facts = frame_range(frame, exp.pipeline, frame_key=key,
                                 cache_root=job.cache_root)
    facts = {**facts, "time_range_s": time.perf_counter() - t0,
             **scale_facts(frame, exp.pipeline, range_m, bands=exp.evaluation.range_bands)}
    found = recognise(frame, exp.methods, exp.pipeline, range_m, keep_results=True)
    cands, times, errors = found.candidates, found.times, found.errors
    fx = frame.rig["fx"]
    targets = [r for r in frame.records if r["kind"] == "ordnance"]
    truth_range = np.nan_to_num(frame.range, nan=np.inf)
    base = _base_row(job)
    rows, outcomes, fps, records, figures = [], [], [], {}, {}
    crops = {r["id"]: object_crop(frame, r) for r in targets}
    for rid, (_box, png) in crops.items():
        figures[f"crops/{base['scene_hash']}-{job.seed}-{rid}.png"] = png
    scores = {m.name: score_frame(cands[m.name], frame.instance, frame.records, fx)
              for m in exp.methods if m.name in cands}
    hits = {name: dict(zip(s.object_ids, s.matched, strict=True))
            for name, s in scores.items()}
    why = analyse(frame, exp.methods, exp.pipeline, found.results, cands, hits)
    for m in exp.methods:
        if m.name not in cands:
            continue
        c = cands[m.name]
        s = scores[m.name]
        rows.append({
            **base, "method": m.name,
            "sigma": str(m.sigma) if m.sigma is not None else (
                "+".join(m.union) or m.detector or m.baseline or f"{m.edges} edges"),
            "range_used": m.range or exp.pipeline.range_source,
            "objects": len(targets),
            "range_m": targets[0]["range_m"] if targets else float("nan"),
            "yaw_deg": targets[0]["yaw_deg"] if targets else float("nan"),
            "buried": targets[0]["buried"] if targets else float("nan"),
            "object_pixels": targets[0]["pixels"] if targets else 0,
            "candidates": len(c), "true_positives": s.true_positives,
            "false_negatives": s.false_negatives, "false_positives": s.false_positives,
            "time_method_s": times[m.name], "time_frame_s": t_frame, **facts,
        })
        for rec, matches in zip(targets, s.matches, strict=True):
            idx = np.flatnonzero(matches)
            # The best score among the candidates on it: a cut-off of the candidates'
            # scores above it misses the object (the free-response curve, reports.froc).
            hit_score = float(c.score[idx].max()) if idx.size else float("nan")
            outcomes.append({**base, "method": m.name, "object_id": rec["id"],
                             "range_m": rec["range_m"], "yaw_deg": rec["yaw_deg"],
                             "los_angle_deg": los_angle(rec["yaw_deg"]),
                             "object_pixels": rec["pixels"], "hit": bool(idx.size),
                             "candidate": int(idx[0]) if idx.size else -1,
                             "hit_score": hit_score,
                             **why.get(m.name, {}).get(rec["id"], {}),
                             "crop_box": json.dumps(crops[rec["id"]][0])})
        h, w = truth_range.shape
        for i in np.flatnonzero(~s.correct):
            x, y = (float(v) for v in c.centre[i])
            r = truth_range[min(max(round(y), 0), h - 1), min(max(round(x), 0), w - 1)]
            fps.append({**base, "method": m.name, "candidate": int(i), "x": round(x, 2),
                        "y": round(y, 2), "range_m": float(r) if np.isfinite(r) else None,
                        "score": float(c.score[i])})
        records[m.name] = {"candidates": c.to_records(), "correct": s.correct.tolist()}
    if job.artefacts:
        figures[f"frames/{base['scene_hash']}.png"] = encode_png(_display(frame.left))
    return {"rows": rows, "outcomes": outcomes, "false_positives": fps,
            "candidates": {m: v["candidates"] for m, v in records.items()},
            "correct": {m: v["correct"] for m, v in records.items()},
            "truth": [r["axis_px"] for r in targets],
            "method_errors": errors, "figures": figures}


def _band_masks(range_gt: np.ndarray, bands) -> list[np.ndarray]:
    return [(range_gt >= lo) & (range_gt < hi) for lo, hi in itertools.pairwise(bands)]


def edges_task(job: TaskJob) -> dict:
    """One frame of an edge experiment: each method's edge map against the exact ground
    truth edges (one-to-one matching), per range band, and over a threshold sweep."""
    from harness.edge_eval import Counts, image_counts, match_edges, pratt_fom
    from rangescale.baselines import baseline_response
    from rangescale.edges import nonmax_suppression

    exp = job.experiment
    ev = exp.evaluation
    frame, range_m, facts = _frame_range_scale(job)
    gt = frame.edges
    masks = _band_masks(np.nan_to_num(frame.range, nan=np.inf), ev.range_bands)
    rows, errors, figures = [], {}, {}
    for m in exp.methods:
        try:
            res = run_method(m, exp.pipeline, frame.left, range_m, frame.rig["fx"],
                             need_gradients=False)
        except MethodError as exc:
            errors[m.name] = str(exc)
            continue
        if isinstance(res, np.ndarray):  # a bare edge map: its own soft map is itself
            edges = res
            soft = (baseline_response(frame.left, m.baseline) if m.baseline
                    else res.astype(np.float32))
        else:
            edges = res.edges
            soft = np.where(nonmax_suppression(res.gx, res.gy, res.magnitude),
                            res.magnitude, 0.0)
        on = soft > 0
        scale = float(np.quantile(soft[on], 0.98)) if on.any() else 1.0
        soft = np.clip(soft / scale, 0, 1)
        mp, mg = match_edges(edges, gt, ev.tolerance_px)
        c = Counts(int(mg.sum()), int(gt.sum()), int(mp.sum()), int(edges.sum()))
        per_band = [[int((mg & s).sum()), int((gt & s).sum()), int((mp & s).sum()),
                     int((edges & s).sum())] for s in masks]
        counts = image_counts(soft, [gt], n_thresholds=ev.thresholds,
                              max_dist_fraction=ev.tolerance_px / float(np.hypot(*gt.shape)),
                              thin_maps=False)
        rows.append({**_base_row(job), "method": m.name, "precision": c.precision,
                     "recall": c.recall, "f": c.f, "pratt": pratt_fom(edges, gt),
                     "edge_pixels": int(edges.sum()), "gt_pixels": int(gt.sum()),
                     "bands": json.dumps(per_band), "sweep": json.dumps(counts.tolist()),
                     **facts})
        if job.artefacts:
            figures[f"edges/{m.name}.png"] = encode_png(edges.astype(np.uint8) * 255)
    if job.artefacts:
        figures["left.png"] = encode_png(_display(frame.left))
        figures["edges/ground truth.png"] = encode_png(gt.astype(np.uint8) * 255)
        figures.update(_photograph_figures())
    return {"rows": rows, "method_errors": errors, "figures": figures}


def _photograph_figures(methods=(1.0, 2.0, 4.0, "variable"), K: float = 13.8) -> dict:
    """scikit-image's photographs with the range a ground plane seen by the default rig
    would have (fx scaled to the photo's height), edges at sigma 1, 2, 4 and K / R."""
    from skimage import color, data

    from rangescale import canny, scale_from_range
    from scenes.rig import build_rig
    from scenes.spec import RigSpec

    out = {}
    for name in ("camera", "astronaut", "coffee"):
        img = getattr(data, name)()
        grey = color.rgb2gray(img) if img.ndim == 3 else img / 255.0
        h, w = grey.shape
        rig = build_rig(RigSpec(width=w, height_px=h, fx=700.0 * h / 500.0))
        cam = rig.camera
        dz = (cam.rays() @ rig.left_pose[:3, :3].T)[..., 2]
        depth = np.where(dz < 0, -rig.left_pose[2, 3] / np.minimum(dz, -1e-9), np.nan)
        range_m = depth * cam.ray_norm()
        out[f"photographs/{name}/photograph.png"] = encode_png((grey * 255).astype(np.uint8))
        for m in methods:
            sigma = (scale_from_range(range_m, K * h / 500.0).sigma if m == "variable"
                     else float(m))
            edges = canny(grey, sigma)
            out[f"photographs/{name}/sigma {m}.png"] = encode_png(edges.astype(np.uint8) * 255)
    return out


def corners_task(job: TaskJob) -> dict:
    """One frame of a corner experiment: Foerstner corners per square metre of visible
    ground, per range band."""
    from harness.pipeline import method_scale
    from rangescale import detect_corners

    exp = job.experiment
    ev = exp.evaluation
    frame, range_m, facts = _frame_range_scale(job)
    area = ground_area_per_pixel(frame)
    r_gt = np.nan_to_num(frame.range, nan=np.inf)
    masks = _band_masks(r_gt, ev.range_bands)
    rows, figures = [], {}
    for m in exp.methods:
        sigma = method_scale(frame, m, exp.pipeline, range_m)
        corners = detect_corners(frame.left, sigma, bank=exp.pipeline.bank, q_min=ev.q_min)
        xs, ys = corners.xy[:, 0], corners.xy[:, 1]
        cr = r_gt[ys, xs] if len(corners) else np.zeros(0)
        lo_hi = list(itertools.pairwise(ev.range_bands))
        density = []
        for (lo, hi), sel in zip(lo_hi, masks, strict=True):
            n = int(((cr >= lo) & (cr < hi)).sum())
            a = float(area[sel].sum())
            density.append(n / a if a > 0 else float("nan"))
        rows.append({**_base_row(job), "method": m.name, "corners": len(corners),
                     "density": json.dumps(density), **facts})
        if job.artefacts:
            marked = (0.6 * _display(frame.left)).astype(np.uint8)
            for x, y in corners.xy:
                cv2.circle(marked, (int(x), int(y)), 3, 255, 1)
            figures[f"corners/{m.name}.png"] = encode_png(marked)
    if job.artefacts:
        figures["left.png"] = encode_png(_display(frame.left))
    return {"rows": rows, "figures": figures}


def ground_area_per_pixel(frame: Frame) -> np.ndarray:
    """World area (m^2) each pixel covers on the surface it sees, taking the surface as
    horizontal: ``R**2 * solid_angle / cos(incidence)`` with the pixel's solid angle
    ``cos(a)**3 / (fx fy)`` (``a`` its angle off the optical axis), which is
    ``Z**2 cos(a) / (fx fy cos(incidence))``; 0 where nothing was hit."""
    rig = frame.rig
    world = frame.stereo_rig.camera.rays() @ np.asarray(rig["left_pose"])[:3, :3].T
    norm = np.linalg.norm(world, axis=-1)
    cos_inc = np.abs(world[..., 2]) / norm
    cos_axis = 1.0 / norm  # the camera-frame ray has z = 1
    z = np.nan_to_num(frame.depth, nan=0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = z**2 * cos_axis / (rig["fx"] * rig["fy"]) / np.maximum(cos_inc, 1e-3)
    return np.where(z > 0, a, 0.0)


#: The measures compared by the salience experiment: (image version, range version);
#: higher ranks first, so curvatures are negated.
SALIENCE_PAIRS = {"strength": ("strength_px", "strength_m"),
                  "length": ("length_px", "length_m"),
                  "straightness": ("curvature_px", "curvature_m")}


def salience_task(job: TaskJob) -> dict:
    """One frame of the salience experiment: chains of the variable-scale edges, labelled
    object boundary (most pixels within 2 px of an ordnance item's silhouette) or
    terrain and clutter (none), with every salience measure."""
    from rangescale.chains import link_edges
    from rangescale.salience import chain_salience

    exp = job.experiment
    ev = exp.evaluation
    frame, key = _load(job)
    range_m, _facts = frame_range(frame, exp.pipeline, frame_key=key,
                                  cache_root=job.cache_root)
    # The sought objects only: rocks and distractors are the clutter they must outrank.
    sought = [r["id"] for r in frame.records if r.get("kind") == "ordnance"]
    objects = frame.edges_occluding & np.isin(frame.instance, sought)
    # Silhouettes of objects: the object-side contour and the ground pixels beside it.
    near = cv2.dilate(objects.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    rows, figures, errors = [], {}, {}
    for i, m in enumerate(exp.methods):
        try:
            res = run_method(m, exp.pipeline, frame.left, range_m, frame.rig["fx"],
                             need_gradients=True)
        except MethodError as exc:  # costs this method's rows only
            errors[m.name] = str(exc)
            continue
        chains = link_edges(res.edges)
        keep = chains.sizes >= ev.min_chain
        sal = chain_salience(chains, res.magnitude, res.orientation, range_m, frame.rig["fx"])
        frac = np.bincount(chains.label, chains.sample(near).astype(float),
                           minlength=len(chains)) / np.maximum(chains.sizes, 1)
        for k in np.flatnonzero(keep & ((frac >= 0.5) | (frac == 0))):
            rows.append({**_base_row(job), "method": m.name, "chain": int(k),
                         "object": bool(frac[k] >= 0.5), "pixels": int(chains.sizes[k]),
                         **{name: float(v[k]) for name, v in sal.to_dict().items()}})
        if job.artefacts and i == 0:
            figures.update(_salience_figures(frame, chains, sal))
    return {"rows": rows, "figures": figures, "method_errors": errors}


def _salience_figures(frame: Frame, chains, sal, top: int = 15) -> dict:
    """The top chains of a frame by image strength and by range strength."""
    base = (0.5 * _display(frame.left)).astype(np.uint8)
    out = {}
    for col in ("strength_px", "strength_m"):
        img = base.copy()
        for k in np.argsort(-getattr(sal, col))[:top]:
            p = chains.xy(int(k))
            img[p[:, 1], p[:, 0]] = 255
        out[f"salience/top {top} by {col}.png"] = encode_png(img)
    return out


def holes_task(job: TaskJob) -> dict:
    """One frame of the hole-filling stress test: for every hole model, fraction and fill
    method, holes punched into the ground-truth range, filled, and the damage measured:
    range error and scale-map error on the holes, edge F (frames with albedo edges) and
    recognition errors (frames with ordnance), through the same pipeline as Table 1.

    With ``range_source = "disparity-files"`` the outside matcher's holes are one more
    model (``outside``) beside the pipeline matcher's (``matcher``), and both keep their
    per-object outcomes for the paired comparison (:mod:`harness.holes_compare`)."""
    from harness import plugins
    from harness.edge_eval import precision_recall
    from harness.holes_compare import OURS, OUTSIDE, object_outcomes
    from rangescale import make_holes, scale_from_range

    exp = job.experiment
    ev = exp.evaluation
    cfg = exp.pipeline
    frame, _key = _load(job)
    truth = frame.range.astype(np.float64)
    hit = np.isfinite(truth)
    K = scale_constant(frame, cfg)
    sigma_true = scale_from_range(plugins.fill(truth, hit, "nearest"), K, bank=cfg.bank).sigma
    variable = next((m for m in exp.methods if m.sigma == "variable"), None)
    if variable is None:
        raise ValueError(f"experiment {exp.name!r}: the holes experiment needs a method "
                         "with sigma = 'variable'")
    has_edges = bool(frame.edges_albedo.any())
    has_targets = any(r["kind"] == "ordnance" for r in frame.records)
    fx = frame.rig["fx"]
    points = [(m, f) for m in ev.hole_models for f in ev.fractions]
    matcher_valid = outside_valid = None
    paired = cfg.range_source == "disparity-files"
    if ev.matcher_holes or paired:
        matcher_valid = plugins.match(cfg.matcher, frame.left, frame.right,
                                      cfg.max_disparity, window=cfg.stereo_window).valid
        points.append((OURS, float(1 - matcher_valid[hit].mean())))
    if paired:
        from harness.disparity_files import frame_disparity

        outside_valid = np.isfinite(frame_disparity(frame, cfg, frame_key=_key))
        points.append((OUTSIDE, float(1 - outside_valid[hit].mean())))
    rows, outcomes, fps = [], [], []
    for model, fraction in points:
        if model == OURS:
            valid = matcher_valid & hit
        elif model == OUTSIDE:
            valid = outside_valid & hit
        else:
            valid = make_holes(truth.shape, model, fraction, seed=job.spec.seed,
                               image=frame.left, range_m=truth) & hit
        holes = hit & ~valid
        for fill in ev.fills:
            r = (np.where(valid, truth, np.nan) if fill == "none"
                 else plugins.fill(truth, valid, fill))
            sm = scale_from_range(r, K, bank=cfg.bank)
            row = {**_base_row(job), "model": model, "fraction": round(float(fraction), 4),
                   "measured_fraction": float(holes.sum() / max(hit.sum(), 1)), "fill": fill}
            if holes.any() and fill != "none":
                row["range_rel_error"] = float(np.median(np.abs(r[holes] - truth[holes])
                                                         / truth[holes]))
            row["scale_log2_error"] = float(np.mean(np.abs(
                np.log2(sm.sigma[hit]) - np.log2(sigma_true[hit]))))
            # With no fill, holes are NaN: invalid range, smoothed at the bank's largest scale.
            res = run_method(variable, cfg, frame.left, r, fx, need_gradients=True)
            if has_edges:
                row["edge_f"] = precision_recall(res.edges, frame.edges, ev.tolerance_px)["f"]
            if has_targets and fill != "none":
                cands = recognise(frame, (variable,), cfg, r).candidates
                s = score_frame(cands[variable.name], frame.instance, frame.records, fx)
                row["false_negatives"] = s.false_negatives
                row["false_positives"] = s.false_positives
                if paired and model in (OURS, OUTSIDE):
                    o, f = object_outcomes(_base_row(job), f"{model}/{fill}", frame.records,
                                           cands[variable.name], s,
                                           np.nan_to_num(frame.range, nan=np.inf),
                                           los_angle=los_angle)
                    outcomes += o
                    fps += f
            rows.append(row)
    return {"rows": rows, "outcomes": outcomes, "false_positives": fps}


@dataclass(frozen=True)
class _Measured:
    """A task, with the worker's peak resident memory (MB) added to its result (a class,
    not a closure, so that it pickles for worker processes)."""

    task: object

    def __call__(self, job: TaskJob) -> dict:
        with time_limit(job.time_limit):
            out = self.task(job)
        out["peak_rss_mb"] = peak_rss_mb()
        return out


def peak_rss_mb() -> float:
    """This process's peak resident memory in MB: Linux's ``VmHWM``, which starts afresh
    at ``exec``. ``ru_maxrss`` (the fallback elsewhere) keeps the peak from before it, so
    a spawned worker reported the memory of the process that started it (a worker of a
    600 MB parent read 820 MB on a 6-frame run)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


#: The task function of each experiment kind.
TASKS = {kind: _Measured(fn) for kind, fn in (
    ("recognition", recognition_task), ("edges", edges_task), ("corners", corners_task),
    ("salience", salience_task), ("holes", holes_task))}


def panel_frames(kind: str, specs: list[SceneSpec]) -> set[int]:
    """Indices of the frames whose figure data a run keeps (see ``TaskJob.artefacts``):
    the first frame; for recognition the nearest object's frame and the one nearest
    15 m (the paper's Fig. 7: close range, and medium range)."""
    if not specs:
        return set()
    if kind != "recognition":
        return {0}
    ranges = [min((o.range_m for o in s.objects if o.kind == "ordnance"), default=math.inf)
              for s in specs]
    near = int(np.argmin(ranges))
    medium = int(np.argmin([abs(r - 15.0) for r in ranges]))
    return {near, medium}
