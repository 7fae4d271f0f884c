"""Why each item was missed: the stage that lost it, per object and method.

The detection-analysis idea of Hoiem et al. (ECCV 2012) and the COCO analysis tool: every
miss is put down to one cause, so that a report can say what share of the errors is
which. For one object and one method (:func:`analyse`):

- ``outline_coverage``: the share of the object's outline (the boundary pixels of its
  mask) that has one of the method's edge pixels within :data:`EDGE_REACH_PX`;
- ``miss_cause``: ``""`` for a hit; ``"edges"`` when less than :data:`EDGE_COVERAGE` of the
  outline has edges (the detector lost it); otherwise the recognizer's cue that rejected
  the pair of sides that got furthest (:func:`rangescale.ordnance.explain_miss`), or,
  when a pair passed every cue, ``"merged"`` (a better candidate swallowed it) or
  ``"localisation"`` (a candidate survived on the object but its centre or axis missed
  the scoring tolerance);
- ``end_on``: the object's axis within :data:`END_ON_DEG` of the line of sight;
- ``truth_range_hit``: whether the same method finds it with the true range (its scale
  map and the recognizer's expected widths), or ``None`` when the method already had it.

A pooled method ("all") missed an object that each member missed; its cause is the one
of the member that got furthest, in :data:`CAUSES` order.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage as ndi

from harness.pipeline import Method, PipelineConfig, run_method, true_range
from harness.scoring import score_frame
from rangescale.edges import EdgeResult
from rangescale.ordnance import MISS_CAUSES, Candidates, explain_miss, find_ordnance
from scenes.frame import Frame

#: An outline pixel is covered when an edge pixel lies within this many pixels.
EDGE_REACH_PX = 2
#: Below this share of its outline covered, an object was lost by the edges.
EDGE_COVERAGE = 0.5
#: An object within this angle of the line of sight is seen end-on (degrees).
END_ON_DEG = 20.0
#: Every cause, in pipeline order ("" is a hit).
CAUSES = ("edges", *MISS_CAUSES)


def _zones(frame: Frame, record: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The object's mask, its outline, and the zone its sides may lie in (the mask grown
    by a third of the expected width, at least two pixels)."""
    mask = frame.instance == record["id"]
    outline = mask & ~ndi.binary_erosion(mask)
    width = frame.rig["fx"] * record["diameter"] / record["range_m"]
    near = ndi.binary_dilation(mask, iterations=max(2, math.ceil(width / 3)))
    return mask, outline, near


def outline_coverage(edges: np.ndarray, outline: np.ndarray) -> float:
    """The share of ``outline`` pixels with an edge pixel within :data:`EDGE_REACH_PX`
    (NaN for an empty outline)."""
    if not outline.any():
        return float("nan")
    reach = ndi.binary_dilation(edges, iterations=EDGE_REACH_PX)
    return float(reach[outline].mean())


def _cause(res: EdgeResult, r: np.ndarray, frame: Frame, record: dict, cand: Candidates,
           cfg: PipelineConfig, coverage: float) -> str:
    if not coverage >= EDGE_COVERAGE:
        return "edges"
    _mask, _outline, near = _zones(frame, record)
    cause = explain_miss(res.edges, res.orientation, r, frame.rig["fx"], near,
                         magnitude=res.magnitude, cues=cfg.cues)["cause"]
    if cause == "merged" and len(cand):
        h, w = near.shape
        x = np.clip(np.rint(cand.centre[:, 0]).astype(int), 0, w - 1)
        y = np.clip(np.rint(cand.centre[:, 1]).astype(int), 0, h - 1)
        if near[y, x].any():
            return "localisation"
    return cause


def _truth_hit(m: Method, res: EdgeResult, frame: Frame, record: dict,
               cfg: PipelineConfig, truth: np.ndarray) -> bool:
    """Whether ``m`` finds ``record`` with the true range: its edges are the same unless
    its scale or detector depends on range (``variable``, plug-ins)."""
    fx = frame.rig["fx"]
    if m.edges or (m.sigma is not None and m.sigma != "variable"):
        edges = res
    else:
        edges = run_method(m, cfg, frame.left, truth, fx, need_gradients=True)
    cand = find_ordnance(edges.edges, edges.orientation, truth, fx,
                         magnitude=edges.magnitude, cues=cfg.cues)
    score = score_frame(cand, frame.instance, frame.records, fx)
    k = score.object_ids.index(record["id"])
    return bool(score.matched[k])


def analyse(frame: Frame, methods: tuple[Method, ...], cfg: PipelineConfig,
            results: dict[str, tuple[EdgeResult, np.ndarray]],
            candidates: dict[str, Candidates], hits: dict[str, dict[int, bool]],
            ) -> dict[str, dict[int, dict]]:
    """The miss analysis of every object of ``frame`` for every method.

    Parameters
    ----------
    results : dict
        Per method (not the pooled ones), the edges its candidates came from and the
        range it used (:attr:`harness.pipeline.Recognition.results`).
    candidates : dict
        Per method, its final candidates.
    hits : dict
        Per method, object id -> whether it was found.

    Returns
    -------
    dict
        method -> object id -> ``{"outline_coverage", "miss_cause", "end_on",
        "truth_range_hit"}`` (see the module docstring).
    """
    targets = [r for r in frame.records if r.get("kind") == "ordnance"]
    truth: list[np.ndarray] = []
    out: dict[str, dict[int, dict]] = {}
    for m in methods:
        if m.union or m.name not in results:
            continue
        res, r = results[m.name]
        per = {}
        for rec in targets:
            _mask, outline, _near = _zones(frame, rec)
            coverage = outline_coverage(res.edges, outline)
            hit = hits[m.name][rec["id"]]
            cause = "" if hit else _cause(res, r, frame, rec, candidates[m.name], cfg,
                                          coverage)
            truth_hit = None
            if not hit and m.range != "truth":
                if not truth:
                    truth.append(true_range(frame, cfg))
                truth_hit = _truth_hit(m, res, frame, rec, cfg, truth[0])
            per[rec["id"]] = {"outline_coverage": coverage, "miss_cause": cause,
                              "truth_range_hit": truth_hit}
        out[m.name] = per
    for m in methods:
        if not m.union or not all(n in out for n in m.union):
            continue
        per = {}
        for rec in targets:
            members = [out[n][rec["id"]] for n in m.union]
            if hits[m.name][rec["id"]]:
                cause = ""
            else:
                causes = [x["miss_cause"] for x in members if x["miss_cause"]]
                cause = max(causes, key=CAUSES.index) if causes else "merged"
            th = [x["truth_range_hit"] for x in members if x["truth_range_hit"] is not None]
            per[rec["id"]] = {"outline_coverage": max(x["outline_coverage"] for x in members),
                              "miss_cause": cause,
                              "truth_range_hit": (any(th) if th else None)
                              if not hits[m.name][rec["id"]] else None}
        out[m.name] = per
    for per in out.values():
        for rec in targets:
            a = abs(float(rec["yaw_deg"])) % 180.0
            per[rec["id"]]["end_on"] = min(a, 180.0 - a) < END_ON_DEG
    return out
