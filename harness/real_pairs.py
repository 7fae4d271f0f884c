"""Edges and corners on real rectified pairs, without ground truth.

``[scenes] source = "files"`` with ``dir`` points an edge or corner experiment at a folder
of pairs (:mod:`scenes.pairs`). The range the methods use comes from ``[pipeline]
range_source``: ``"stereo"``, the pipeline's matcher on the pair; ``"truth"``, the
folder's own disparities (``disp0.pfm`` / ``disp_occ_0/``, where a benchmark keeps its
ground truth); ``"disparity-files"``, an outside matcher's files in ``disparity_dir``
named by the pair. Depth is ``fx * B / (d + doffs)``; holes are filled by ``fill``.

With no ground truth there is no precision or recall. What is measured, and labelled
*ground-truth-free* wherever it appears:

- per band of the range the methods used (``[evaluation] range_bands``): the pixels, the
  surface area they cover, estimated from that range (:func:`surface_area_per_pixel`),
  and the edge pixels or corners found there, so that density per square metre (the
  paper's Fig. 6 measure) and per pixel follow;
- the share of pixels whose wanted scale ``K / R`` falls below or above the bank;
- the share of pixels where the range source gave a value.

The first pair keeps its figures: the left image, the range, the scale map and each
method's edges or corners.
"""

from __future__ import annotations

import itertools
import json
import math
import resource

import cv2
import numpy as np
from numpy.typing import NDArray

from harness import plugins
from harness.pipeline import MethodError, method_scale, run_method, scale_constant
from harness.tasks import TaskJob
from rangescale import scale_from_range
from rangescale.camera import PinholeCamera
from reports._io import encode_png
from scenes.formats import encode_image
from scenes.frame import Frame
from scenes.pairs import PairSpec, load_pair, pair_calibration

#: Incidence (degrees from the surface normal) beyond which a pixel's area is capped: at
#: depth steps the range's derivative is the step, not a surface.
MAX_INCIDENCE_DEG = 85.0
#: Gaussian (pixels) applied to the inverse depth before differentiating it (inverse depth
#: is linear in the pixel coordinates on a plane, so planes keep their slope).
AREA_SMOOTHING_PX = 2.0


def surface_area_per_pixel(range_m: NDArray, camera: PinholeCamera, *,
                           smoothing: float = AREA_SMOOTHING_PX,
                           max_incidence_deg: float = MAX_INCIDENCE_DEG) -> NDArray[np.float64]:
    """World area (m^2) each pixel covers on the surface a range map describes.

    The pixel's 3-D point ``P(u, v) = Z (x, y, 1)`` (``x = (u - cx) / fx``, ``y = (v -
    cy) / fy``, ``Z`` the depth of ``range_m``) spans ``|dP/du x dP/dv|`` square metres,
    from central differences after a Gaussian of ``smoothing`` pixels on ``1 / Z``. The
    area is capped at the pixel's footprint on a surface inclined ``max_incidence_deg``
    to its ray, ``R^2 cos^3(a) / (fx fy cos(max_incidence))`` (``a`` the ray's angle off
    the axis), since across a depth step the difference is the step; 0 where the range
    is not finite and positive.

    Parameters
    ----------
    range_m : (H, W) ndarray
        Range along each pixel's ray, metres (holes filled).
    camera : PinholeCamera
        The left camera.
    smoothing : float
        Gaussian sigma in pixels (0: none).
    max_incidence_deg : float
        In (0, 90).

    Returns
    -------
    (H, W) ndarray of float64
    """
    r = np.asarray(range_m, np.float64)
    if r.shape != camera.shape:
        raise ValueError(f"`range_m` must have the camera's shape {camera.shape}, got "
                         f"{r.shape}")
    if not 0 < max_incidence_deg < 90:
        raise ValueError(f"`max_incidence_deg` must be in (0, 90), got {max_incidence_deg!r}")
    norm = camera.ray_norm()
    ok = np.isfinite(r) & (r > 0)
    inv = np.where(ok, norm / np.where(ok, r, 1.0), 0.0)  # 1 / Z
    if smoothing > 0:  # normalised: holes do not pull the surface towards infinity
        weight = cv2.GaussianBlur(ok.astype(np.float64), (0, 0), smoothing)
        inv = cv2.GaussianBlur(inv, (0, 0), smoothing) / np.maximum(weight, 1e-12)
    rays = camera.rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        points = rays / np.where(ok, inv, np.nan)[..., None]
    du = np.gradient(points, axis=1)
    dv = np.gradient(points, axis=0)
    area = np.linalg.norm(np.cross(du, dv), axis=-1)
    cap = r**2 / (norm**3 * camera.fx * camera.fy) / math.cos(math.radians(max_incidence_deg))
    return np.where(ok & np.isfinite(area), np.minimum(area, cap), 0.0)


def pair_range(frame: Frame, cfg) -> tuple[NDArray[np.float64], dict]:
    """The range the methods use on a pair (holes filled) and the share of pixels the
    range source gave a value for (``range_valid_fraction``)."""
    if cfg.range_source == "stereo":
        match = plugins.resolve(cfg.matcher, "matcher")
        disp = match(frame.left, frame.right, cfg.max_disparity, window=cfg.stereo_window)
        values = np.where(disp.valid, disp.values, np.nan)
    elif cfg.range_source == "truth":
        if "disparity" not in frame.arrays:
            raise ValueError(f"pair {frame.spec['name']} has no disparities of its own "
                             "(disp0.pfm / disp_occ_0/) for range_source = 'truth'")
        values = frame.disparity
    else:
        from harness.disparity_files import frame_disparity

        values = frame_disparity(frame, cfg)
    r = pair_calibration(frame.rig).range_from_disparity(values)
    valid = np.isfinite(r) & (r > 0)
    if not valid.any():
        raise ValueError(f"pair {frame.spec['name']}: the range source "
                         f"{cfg.range_source!r} gave no valid disparity")
    filled = plugins.fill(r, valid, cfg.fill)
    return np.asarray(filled, np.float64), {"range_valid_fraction": float(valid.mean())}


def _bands(range_m: NDArray, bands) -> list[NDArray[np.bool_]]:
    return [(range_m >= lo) & (range_m < hi) for lo, hi in itertools.pairwise(bands)]


def _setup(job: TaskJob):
    """The pair, its range, the area per pixel, the band masks and the row's columns."""
    exp = job.experiment
    if not isinstance(job.spec, PairSpec):
        raise TypeError(f"a real-pair task needs a PairSpec, got {type(job.spec).__name__}")
    frame = load_pair(job.spec)
    range_m, facts = pair_range(frame, exp.pipeline)
    area = surface_area_per_pixel(range_m, pair_calibration(frame.rig).camera)
    masks = _bands(range_m, exp.evaluation.range_bands)
    K = scale_constant(frame, exp.pipeline)
    wanted = K / range_m
    bank = exp.pipeline.bank
    base = {"experiment": exp.name, "scene": job.spec.name,
            "scene_hash": job.spec.content_hash(), "frame_seed": job.spec.seed,
            "clutter": float("nan"), "ground_truth": "none",
            "range_source": exp.pipeline.range_source, "scale_K": K,
            "clamp_low": float((wanted < bank.sigma_min).mean()),
            "clamp_high": float((wanted > bank.sigma_max).mean()), **facts}
    return frame, range_m, area, masks, base


def _counts(found: NDArray[np.bool_] | None, counts: NDArray | None, masks, area) -> str:
    """Per band ``[found, pixels, area m^2]`` as JSON; ``found`` a mask of pixels, or
    ``counts`` one count per band."""
    out = []
    for k, sel in enumerate(masks):
        n = int((found & sel).sum()) if found is not None else int(counts[k])
        out.append([n, int(sel.sum()), round(float(area[sel].sum()), 6)])
    return json.dumps(out)


def _figures(frame: Frame, range_m: NDArray, job: TaskJob) -> dict[str, bytes]:
    """The left image, the range (log scale, near bright) and the variable scale map."""
    exp = job.experiment
    figs = {"left.png": encode_png(encode_image(frame.left))}
    log_r = np.log(range_m)
    lo, hi = np.nanpercentile(log_r, [1, 99])
    figs["range.png"] = encode_png(np.rint(255 * np.clip((hi - log_r) / max(hi - lo, 1e-9),
                                                         0, 1)).astype(np.uint8))
    variable = next((m for m in exp.methods if m.sigma == "variable"), None)
    if variable is not None:
        sigma = scale_from_range(range_m, scale_constant(frame, exp.pipeline),
                                 bank=exp.pipeline.bank).sigma
        b = exp.pipeline.bank
        t = np.log(sigma / b.sigma_min) / math.log(b.sigma_max / b.sigma_min)
        figs["scale.png"] = encode_png(np.rint(255 * np.clip(t, 0, 1)).astype(np.uint8))
    return figs


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def pair_edges_task(job: TaskJob) -> dict:
    """One pair of a ground-truth-free edge experiment: each method's edge pixels per
    band of range, with the pixels and area there (``density`` JSON: ``[edge pixels,
    pixels, area m^2]`` per band)."""
    exp = job.experiment
    frame, range_m, area, masks, base = _setup(job)
    rows, errors, figures = [], {}, {}
    for m in exp.methods:
        try:
            res = run_method(m, exp.pipeline, frame.left, range_m, frame.rig["fx"],
                             need_gradients=False)
        except MethodError as exc:
            errors[m.name] = str(exc)
            continue
        edges = res if isinstance(res, np.ndarray) else res.edges
        rows.append({**base, "method": m.name, "edge_pixels": int(edges.sum()),
                     "density": _counts(edges, None, masks, area)})
        if job.artefacts:
            figures[f"edges/{m.name}.png"] = encode_png(edges.astype(np.uint8) * 255)
    if job.artefacts:
        figures.update(_figures(frame, range_m, job))
    return {"rows": rows, "method_errors": errors, "figures": figures,
            "peak_rss_mb": _peak_mb()}


def pair_corners_task(job: TaskJob) -> dict:
    """One pair of a ground-truth-free corner experiment: Foerstner corners per band of
    range, with the pixels and area there (``density`` as for edges)."""
    from rangescale import detect_corners

    exp = job.experiment
    frame, range_m, area, masks, base = _setup(job)
    rows, figures = [], {}
    for m in exp.methods:
        sigma = method_scale(frame, m, exp.pipeline, range_m)
        corners = detect_corners(frame.left, sigma, bank=exp.pipeline.bank,
                                 q_min=exp.evaluation.q_min)
        xs, ys = corners.xy[:, 0], corners.xy[:, 1]
        at = range_m[ys, xs] if len(corners) else np.zeros(0)
        counts = [int(((at >= lo) & (at < hi)).sum())
                  for lo, hi in itertools.pairwise(exp.evaluation.range_bands)]
        rows.append({**base, "method": m.name, "corners": len(corners),
                     "density": _counts(None, np.array(counts), masks, area)})
        if job.artefacts:
            marked = (0.6 * encode_image(frame.left)).astype(np.uint8)
            for x, y in corners.xy:
                cv2.circle(marked, (int(x), int(y)), 3, 255, 1)
            figures[f"corners/{m.name}.png"] = encode_png(marked)
    if job.artefacts:
        figures.update(_figures(frame, range_m, job))
    return {"rows": rows, "figures": figures, "peak_rss_mb": _peak_mb()}


#: The task of each kind that runs on real pairs.
PAIR_TASKS = {"edges": pair_edges_task, "corners": pair_corners_task}
