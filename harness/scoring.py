"""Recognition scoring: candidates against ground-truth objects (DESIGN section 5).

A candidate is correct for an object when its centre falls inside the object's mask grown
by a tolerance and its axis is within an angle tolerance of the object's projected axis
(the axis test is skipped when the object is seen nearly end-on, where its projected axis
is shorter than twice its width and has no reliable direction). Each object counts once:
several correct candidates on one object are duplicates, not false positives. False
negatives are objects no candidate matches; false positives are candidates matching no
object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from rangescale.ordnance import Candidates


@dataclass(frozen=True)
class MatchTolerance:
    """``grow_px``: mask growth in pixels, at least; ``grow_fraction``: growth as a
    fraction of the object's apparent width; ``angle_deg``: axis tolerance."""

    grow_px: float = 3.0
    grow_fraction: float = 0.25
    angle_deg: float = 20.0


@dataclass(frozen=True)
class FrameScore:
    """Per object: ``matched`` and ``matches`` (which candidates are correct for it);
    per candidate: ``correct`` (correct for some object)."""

    matched: list[bool]
    correct: NDArray[np.bool_]
    object_ids: list[int]
    matches: list[NDArray[np.bool_]]

    @property
    def false_negatives(self) -> int:
        return sum(not m for m in self.matched)

    @property
    def false_positives(self) -> int:
        return int(np.count_nonzero(~self.correct))

    @property
    def true_positives(self) -> int:
        return sum(self.matched)


def candidate_matches(cand: Candidates, mask: NDArray[np.bool_], axis_px, fx: float,
                      diameter: float, range_m: float,
                      tol: MatchTolerance = MatchTolerance()) -> NDArray[np.bool_]:
    """Which candidates are correct for one object (mask, projected axis end points)."""
    if not len(cand):
        return np.zeros(0, bool)
    width = fx * diameter / range_m
    grow = max(tol.grow_px, tol.grow_fraction * width)
    r = math.ceil(grow)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    grown = cv2.dilate(mask.astype(np.uint8), kernel) > 0
    h, w = mask.shape
    cx = np.clip(np.rint(cand.centre[:, 0]).astype(int), 0, w - 1)
    cy = np.clip(np.rint(cand.centre[:, 1]).astype(int), 0, h - 1)
    inside = grown[cy, cx]
    (u0, v0), (u1, v1) = axis_px
    length = math.hypot(u1 - u0, v1 - v0)
    if length < 2 * width:
        return inside
    gt_angle = math.atan2(v1 - v0, u1 - u0)
    diff = np.abs(np.angle(np.exp(2j * (cand.axis_angle - gt_angle)))) / 2
    return inside & (diff <= math.radians(tol.angle_deg))


def score_frame(cand: Candidates, instance: NDArray, records: list[dict], fx: float,
                tol: MatchTolerance = MatchTolerance()) -> FrameScore:
    """Score one frame's candidates against its ordnance records."""
    objects = [r for r in records if r.get("kind") == "ordnance"]
    correct = np.zeros(len(cand), bool)
    matches = []
    for rec in objects:
        hit = candidate_matches(cand, instance == rec["id"], rec["axis_px"], fx,
                                rec["diameter"], rec["range_m"], tol)
        matches.append(hit)
        correct |= hit
    return FrameScore([bool(h.any()) for h in matches], correct, [r["id"] for r in objects],
                      matches)
