"""The per-frame pipeline, on what a real system would have: the stereo pair.

left/right -> stereo disparity -> range -> hole filling -> scale map -> edges ->
candidates, for each method of an experiment. Ground-truth range is an ablation option
(``range = "truth"``), never the default.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from rangescale import (
    ScaleBank,
    baseline_edges,
    detect_edges,
    fill_holes,
    lindeberg_scale,
    range_from_disparity,
    scale_from_range,
    stereo_match,
    stereo_metrics,
)
from rangescale.ordnance import Candidates, Cues, find_ordnance, merge_duplicates
from scenes.frame import Frame


@dataclass(frozen=True)
class Method:
    """One row of a results table.

    ``sigma`` is a number (constant scale), ``"variable"`` (``K / R`` from the range),
    ``"lindeberg"`` (scale selection from the image); or ``union`` names the methods whose
    candidates are pooled (the paper's "all"); or ``baseline`` names a classical operator
    of :func:`rangescale.baseline_edges` (edge experiments only); or ``detector`` is a
    plug-in ``"module:callable"`` called with the keyword arguments ``params`` (a sorted
    tuple of (key, value) pairs, so that the method stays hashable).
    """

    name: str
    sigma: float | str | None = None
    union: tuple[str, ...] = ()
    baseline: str = ""
    detector: str = ""
    params: tuple[tuple[str, object], ...] = ()

    def __post_init__(self) -> None:
        kinds = ((self.sigma is not None) + bool(self.union) + bool(self.baseline)
                 + bool(self.detector))
        if kinds != 1:
            raise ValueError(f"method {self.name!r}: give exactly one of `sigma`, `union`, "
                             "`baseline` or `detector`")
        if isinstance(self.sigma, str) and self.sigma not in ("variable", "lindeberg"):
            raise ValueError(f"method {self.name!r}: unknown sigma {self.sigma!r}; use a "
                             "number, 'variable' or 'lindeberg'")
        if isinstance(self.sigma, int | float) and not self.sigma > 0:
            raise ValueError(f"method {self.name!r}: sigma must be positive, got {self.sigma}")


@dataclass(frozen=True)
class PipelineConfig:
    """Everything the pipeline needs besides the frame.

    ``size_fraction``: the world scale of smoothing as a fraction of the sought
    diameter, ``K = fx * size_fraction * D``.
    """

    bank: ScaleBank = field(default_factory=ScaleBank)
    size_fraction: float = 0.25
    range_source: str = "stereo"
    fill: str = "nearest"
    max_disparity: int = 128
    stereo_window: int = 7
    high_quantile: float = 0.7
    low_ratio: float = 0.4
    cues: Cues = field(default_factory=Cues)

    def __post_init__(self) -> None:
        if self.range_source not in ("stereo", "truth"):
            raise ValueError(f"`range_source` must be 'stereo' or 'truth', got "
                             f"{self.range_source!r}")


def frame_range(frame: Frame, cfg: PipelineConfig) -> tuple[np.ndarray, dict]:
    """The range map the detector uses, holes filled, and stereo quality figures."""
    rig = frame.stereo_rig
    if cfg.range_source == "truth":
        r = frame.range.astype(np.float64)
        return fill_holes(r, np.isfinite(r), method=cfg.fill), {}
    disp = stereo_match(frame.left, frame.right, cfg.max_disparity, window=cfg.stereo_window)
    r = range_from_disparity(disp.values, rig)
    filled = fill_holes(r, disp.valid & np.isfinite(r), method=cfg.fill)
    quality = stereo_metrics(disp.values, frame.disparity, frame.valid, valid=disp.valid,
                             rig=rig, filled_range=filled)
    return filled, {f"stereo_{k}": v for k, v in quality.items()}


def scale_constant(frame: Frame, cfg: PipelineConfig) -> float:
    """``K = fx * size_fraction * D`` in pixel-metres."""
    return frame.rig["fx"] * cfg.size_fraction * cfg.cues.diameter


def method_sigma(frame: Frame, m: Method, cfg: PipelineConfig, range_m: np.ndarray):
    """The scale a method smooths with: a float or a per-pixel map."""
    if m.sigma == "variable":
        return scale_from_range(range_m, scale_constant(frame, cfg), bank=cfg.bank).sigma
    if m.sigma == "lindeberg":
        return lindeberg_scale(frame.left, bank=cfg.bank)
    return float(m.sigma)


def method_edges(frame: Frame, m: Method, cfg: PipelineConfig, range_m: np.ndarray):
    """A method's edge result (:class:`rangescale.EdgeResult`) or, for a baseline, its
    binary edge map."""
    if m.baseline:
        return baseline_edges(frame.left, m.baseline)
    return detect_edges(frame.left, method_sigma(frame, m, cfg, range_m), bank=cfg.bank,
                        high_quantile=cfg.high_quantile, low_ratio=cfg.low_ratio)


def run_methods(frame: Frame, methods: list[Method], cfg: PipelineConfig,
                ) -> tuple[dict[str, Candidates], dict[str, float], dict]:
    """Candidates of every method on one frame, the time each took, and frame facts."""
    t0 = time.perf_counter()
    range_m, facts = frame_range(frame, cfg)
    facts["time_range_s"] = time.perf_counter() - t0
    fx = frame.rig["fx"]
    sm = scale_from_range(range_m, scale_constant(frame, cfg), bank=cfg.bank)
    facts["sigma_clamped_fraction"] = (sm.n_below + sm.n_above) / sm.sigma.size
    out: dict[str, Candidates] = {}
    times: dict[str, float] = {}
    for m in methods:
        if m.union:
            continue
        if m.baseline:
            raise ValueError(f"method {m.name!r}: baselines give no gradients to recognise "
                             "ordnance from; use them in edge experiments")
        t = time.perf_counter()
        res = method_edges(frame, m, cfg, range_m)
        out[m.name] = find_ordnance(res.edges, res.orientation, range_m, fx,
                                    magnitude=res.magnitude, cues=cfg.cues)
        times[m.name] = time.perf_counter() - t
    for m in methods:
        if m.union:
            missing = [n for n in m.union if n not in out]
            if missing:
                raise ValueError(f"method {m.name!r} pools unknown methods {missing}")
            t = time.perf_counter()
            out[m.name] = merge_duplicates(Candidates.concatenate([out[n] for n in m.union]),
                                           cfg.cues)
            times[m.name] = time.perf_counter() - t
    return out, times, facts
