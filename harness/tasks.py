"""Top-level task functions (picklable, so worker processes and Dask can run them)."""

from __future__ import annotations

import itertools
import json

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


def _load(job: tuple[str, dict, dict, str]):
    """(experiment, spec, frame) of a task: the experiment with its seed override, and
    the frame from the cache (rendered on a miss)."""
    from harness.config import load_experiment

    experiment_ref, overrides, spec_dict, root = job
    exp = load_experiment(experiment_ref, **overrides)
    spec = SceneSpec.from_dict(spec_dict)
    return exp, spec, FrameCache(root).get(spec)


def recognition_task(job: tuple[str, dict, dict, str]) -> dict:
    """One frame of a recognition experiment: every method's candidates and scores.

    ``job`` is (experiment name or path, experiment seed override dict, spec dict, cache
    root). Returns ``{"rows": [...], "candidates": {method: records}}``.
    """
    import time

    from harness.pipeline import run_methods
    from harness.scoring import score_frame

    t0 = time.perf_counter()
    exp, spec, frame = _load(job)
    t_frame = time.perf_counter() - t0
    cands, times, facts = run_methods(frame, list(exp.methods), exp.pipeline)
    fx = frame.rig["fx"]
    target = [r for r in frame.records if r["kind"] == "ordnance"]
    scores = {m.name: score_frame(cands[m.name], frame.instance, frame.records, fx)
              for m in exp.methods}
    rows = []
    for m in exp.methods:
        s = scores[m.name]
        rows.append({
            "experiment": exp.name, "scene": spec.name or spec.content_hash(),
            "scene_hash": spec.content_hash(), "frame_seed": spec.seed, "method": m.name,
            "sigma": str(m.sigma) if m.sigma is not None else "+".join(m.union),
            "objects": len(target),
            "range_m": target[0]["range_m"] if target else float("nan"),
            "yaw_deg": target[0]["yaw_deg"] if target else float("nan"),
            "buried": target[0]["buried"] if target else float("nan"),
            "object_pixels": target[0]["pixels"] if target else 0,
            "candidates": len(cands[m.name]), "true_positives": s.true_positives,
            "false_negatives": s.false_negatives, "false_positives": s.false_positives,
            "time_method_s": times[m.name], "time_frame_s": t_frame, **facts,
        })
    return {"rows": rows,
            "candidates": {m: c.to_records() for m, c in cands.items()},
            "correct": {m: s.correct.tolist() for m, s in scores.items()}}


def edges_task(job: tuple[str, dict, dict, str]) -> dict:
    """One frame of an edge experiment: each method's edge map against the exact ground
    truth edges (one-to-one matching), per range band, and over a threshold sweep."""
    import numpy as np

    from harness.edge_eval import Counts, image_counts, match_edges, pratt_fom
    from harness.pipeline import frame_range, method_edges
    from rangescale.baselines import baseline_response
    from rangescale.edges import nonmax_suppression

    exp, spec, frame = _load(job)
    metrics = exp.metrics
    tol = float(metrics.get("tolerance_px", 2.0))
    bands = list(metrics.get("range_bands", [2, 5, 10, 20, 40]))
    sweep = int(metrics.get("thresholds", 9))
    range_m, facts = frame_range(frame, exp.pipeline)
    gt = frame.edges
    r_gt = np.nan_to_num(frame.range, nan=np.inf)
    rows = []
    for m in exp.methods:
        res = method_edges(frame, m, exp.pipeline, range_m)
        if m.baseline:
            edges, soft = res, baseline_response(frame.left, m.baseline)
        else:
            edges = res.edges
            soft = np.where(nonmax_suppression(res.gx, res.gy, res.magnitude),
                            res.magnitude, 0.0)
        on = soft > 0
        scale = float(np.quantile(soft[on], 0.98)) if on.any() else 1.0
        soft = np.clip(soft / scale, 0, 1)
        mp, mg = match_edges(edges, gt, tol)
        c = Counts(int(mg.sum()), int(gt.sum()), int(mp.sum()), int(edges.sum()))
        per_band = []
        for lo, hi in itertools.pairwise(bands):
            sel = (r_gt >= lo) & (r_gt < hi)
            per_band.append([int((mg & sel).sum()), int((gt & sel).sum()),
                             int((mp & sel).sum()), int((edges & sel).sum())])
        counts = image_counts(soft, [gt], n_thresholds=sweep, max_dist_fraction=tol / float(
            np.hypot(*gt.shape)), thin_maps=False)
        rows.append({"experiment": exp.name, "scene": spec.name,
                     "scene_hash": spec.content_hash(), "method": m.name,
                     "precision": c.precision, "recall": c.recall,
                     "f": c.f, "pratt": pratt_fom(edges, gt), "edge_pixels": int(edges.sum()),
                     "gt_pixels": int(gt.sum()), "bands": json.dumps(per_band),
                     "sweep": json.dumps(counts.tolist()), **facts})
    return {"rows": rows}


def corners_task(job: tuple[str, dict, dict, str]) -> dict:
    """One frame of a corner experiment: Foerstner corners per square metre of visible
    ground, per range band."""
    import numpy as np

    from harness.pipeline import frame_range, method_sigma
    from rangescale import detect_corners

    exp, spec, frame = _load(job)
    bands = list(exp.metrics.get("range_bands", [3, 6, 10, 15, 22, 32]))
    range_m, facts = frame_range(frame, exp.pipeline)
    area = ground_area_per_pixel(frame)
    r_gt = np.nan_to_num(frame.range, nan=np.inf)
    rows = []
    for m in exp.methods:
        sigma = method_sigma(frame, m, exp.pipeline, range_m)
        corners = detect_corners(frame.left, sigma, bank=exp.pipeline.bank,
                                 q_min=float(exp.metrics.get("q_min", 0.5)))
        cr = r_gt[corners[:, 0], corners[:, 1]] if len(corners) else np.zeros(0)
        density = []
        for lo, hi in itertools.pairwise(bands):
            sel = (r_gt >= lo) & (r_gt < hi)
            n = int(((cr >= lo) & (cr < hi)).sum())
            a = float(area[sel].sum())
            density.append(n / a if a > 0 else float("nan"))
        rows.append({"experiment": exp.name, "scene": spec.name,
                     "scene_hash": spec.content_hash(), "method": m.name,
                     "corners": len(corners), "density": json.dumps(density), **facts})
    return {"rows": rows}


def ground_area_per_pixel(frame):
    """World area (m^2) each pixel covers on the surface it sees, taking the surface as
    horizontal: ``R**2 * solid_angle / cos(incidence)`` with the pixel's solid angle
    ``cos(a)**3 / (fx fy)`` (``a`` its angle off the optical axis), which is
    ``Z**2 cos(a) / (fx fy cos(incidence))``; 0 where nothing was hit."""
    import numpy as np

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


def salience_task(job: tuple[str, dict, dict, str]) -> dict:
    """One frame of the salience experiment: chains of the variable-scale edges, labelled
    object boundary (most pixels within 2 px of an object's silhouette) or terrain
    texture (none), with every salience measure."""
    import cv2
    import numpy as np

    from harness.pipeline import frame_range, method_edges
    from rangescale.chains import link_edges
    from rangescale.salience import chain_salience

    exp, spec, frame = _load(job)
    range_m, _facts = frame_range(frame, exp.pipeline)
    rows = []
    objects = frame.edges_occluding & (frame.instance >= 2)
    # Silhouettes of objects: the object-side contour and the ground pixels beside it.
    near = cv2.dilate(objects.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    for m in exp.methods:
        res = method_edges(frame, m, exp.pipeline, range_m)
        chains = link_edges(res.edges)
        keep = chains.sizes >= int(exp.metrics.get("min_chain", 8))
        sal = chain_salience(chains, res.magnitude, res.orientation, range_m, frame.rig["fx"])
        frac = np.bincount(chains.label, chains.sample(near).astype(float),
                           minlength=len(chains)) / np.maximum(chains.sizes, 1)
        for k in np.flatnonzero(keep & ((frac >= 0.5) | (frac == 0))):
            rows.append({"experiment": exp.name, "scene": spec.name,
                         "scene_hash": spec.content_hash(), "method": m.name, "chain": int(k),
                         "object": bool(frac[k] >= 0.5), "pixels": int(chains.sizes[k]),
                         **{name: float(v[k]) for name, v in sal.items()}})
    return {"rows": rows}


def holes_task(job: tuple[str, dict, dict, str]) -> dict:
    """One frame of the hole-filling stress test: for every hole model, fraction and fill
    method, holes punched into the ground-truth range, filled, and the damage measured:
    range error and scale-map error on the holes, edge F (frames with albedo edges) and
    recognition errors (frames with ordnance)."""
    import numpy as np

    from harness.edge_eval import precision_recall
    from harness.pipeline import scale_constant
    from harness.scoring import score_frame
    from rangescale import detect_edges, fill_holes, scale_from_range
    from rangescale.holes import make_holes
    from rangescale.ordnance import find_ordnance

    exp, spec, frame = _load(job)
    cfg = exp.pipeline
    met = exp.metrics
    truth = frame.range.astype(np.float64)
    hit = np.isfinite(truth)
    truth_filled = fill_holes(truth, hit)
    K = scale_constant(frame, cfg)
    sigma_true = scale_from_range(truth_filled, K, bank=cfg.bank).sigma
    has_edges = bool(frame.edges_albedo.any())
    has_targets = any(r["kind"] == "ordnance" for r in frame.records)
    fx = frame.rig["fx"]
    matcher_valid = None
    points = [(m, f) for m in met.get("hole_models", ["dropout"])
              for f in met.get("fractions", [0.0, 0.2])]
    if met.get("matcher", True):
        from rangescale import stereo_match

        disp = stereo_match(frame.left, frame.right, cfg.max_disparity)
        matcher_valid = disp.valid
        points.append(("matcher", float(1 - disp.valid[hit].mean())))
    rows = []
    for model, fraction in points:
        if model == "matcher":
            valid = matcher_valid & hit
        else:
            valid = make_holes(truth.shape, model, fraction, seed=spec.seed, image=frame.left,
                               range_m=truth) & hit
        holes = hit & ~valid
        for fill in met.get("fills", ["nearest"]):
            if fill == "none":
                r = np.where(valid, truth, np.nan)
            else:
                r = fill_holes(truth, valid, method=fill)
            sm = scale_from_range(r, K, bank=cfg.bank)
            row = {"experiment": exp.name, "scene": spec.name, "scene_hash": spec.content_hash(),
                   "model": model, "fraction": round(float(fraction), 4),
                   "measured_fraction": float(holes.sum() / max(hit.sum(), 1)), "fill": fill}
            if holes.any() and fill != "none":
                row["range_rel_error"] = float(np.median(np.abs(r[holes] - truth[holes])
                                                         / truth[holes]))
            row["scale_log2_error"] = float(np.mean(np.abs(
                np.log2(sm.sigma[hit]) - np.log2(sigma_true[hit]))))
            res = detect_edges(frame.left, sm.sigma, bank=cfg.bank,
                               high_quantile=cfg.high_quantile, low_ratio=cfg.low_ratio)
            if has_edges:
                row["edge_f"] = precision_recall(res.edges, frame.edges,
                                                 float(met.get("tolerance_px", 2.0)))["f"]
            if has_targets and fill != "none":
                cand = find_ordnance(res.edges, res.orientation, r, fx,
                                     magnitude=res.magnitude, cues=cfg.cues)
                s = score_frame(cand, frame.instance, frame.records, fx)
                row["false_negatives"] = s.false_negatives
                row["false_positives"] = s.false_positives
            rows.append(row)
    return {"rows": rows}
