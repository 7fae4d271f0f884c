"""The per-frame pipeline, on what a real system would have: the stereo pair.

left/right -> stereo disparity -> range -> hole filling -> scale map -> edges ->
candidates, for each method of an experiment. Ground-truth range is an ablation option
(``range_source = "truth"``), never the default; ``range_source = "disparity-files"``
takes an outside matcher's disparity files instead of the stereo matcher
(:mod:`harness.disparity_files`).

Every method is a detector of the protocol in :mod:`rangescale.detectors`
(``detect(image, range_m, *, fx, **params)``): the paper's methods are the registered
built-ins (``sigma = 2.0`` is the ``constant`` detector, ``sigma = "variable"`` the
``variable`` one, ...), and ``detector = "module:callable"`` brings a user's own.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from harness import plugins, sandbox
from rangescale import (
    FILL_METHODS,
    ScaleBank,
    gaussian_gradient,
    lindeberg_scale,
    range_from_disparity,
    scale_from_range,
    stereo_metrics,
)
from rangescale._validate import positive
from rangescale.detectors import check_output
from rangescale.edges import (
    HIGH_QUANTILE,
    LOW_RATIO,
    EdgeResult,
    hysteresis,
    nonmax_suppression,
)
from rangescale.ordnance import Candidates, Cues, find_ordnance, merge_duplicates
from scenes.fingerprint import fingerprint
from scenes.frame import Frame
from scenes.store import cached_array

#: Sources whose code decides a frame's stereo range (for the range cache's key).
RANGE_SOURCES = ("rangescale/stereo.py", "rangescale/_stereo_kernels.py",
                 "rangescale/holes.py", "rangescale/camera.py",
                 "rangescale/_validate.py", "harness/pipeline.py", "harness/plugins.py")
RANGE_LIBRARIES = ("numpy", "scipy", "opencv-python-headless", "scikit-image", "numba",
                   "llvmlite")


_RULE_KEYS = ("high_quantile", "high_threshold", "low_ratio")
#: Where the range comes from: the stereo matcher, the ground truth (an ablation), or an
#: outside matcher's disparity files.
RANGE_SOURCE_NAMES = ("stereo", "truth", "disparity-files")


def _check_rule(high_quantile: float | None, high_threshold: float | None,
                low_ratio: float | None, where: str) -> None:
    """The bounds of a threshold rule's parameters (``None``: not given)."""
    if high_quantile is not None and high_threshold is not None:
        raise ValueError(f"{where}: give `high_quantile` or `high_threshold`, not both; got "
                         f"{high_quantile!r} and {high_threshold!r}")
    if high_quantile is not None and not 0 < high_quantile < 1:
        raise ValueError(f"{where}: `high_quantile` must be in (0, 1), got {high_quantile!r}")
    if high_threshold is not None and not (0 < high_threshold < math.inf):
        raise ValueError(f"{where}: `high_threshold` must be positive and finite, got "
                         f"{high_threshold!r}")
    if low_ratio is not None and not 0 < low_ratio <= 1:
        raise ValueError(f"{where}: `low_ratio` must be in (0, 1], got {low_ratio!r}")


@dataclass(frozen=True)
class Thresholds:
    """A hysteresis threshold rule: the high threshold is the ``high_quantile`` quantile
    of the frame's normalised gradient magnitude (adaptive), or ``high_threshold`` in the
    magnitude's own units (absolute, independent of what else the image holds); the low
    threshold is ``low_ratio`` times the high one.

    Exactly one of ``high_quantile`` and ``high_threshold`` is given.
    """

    high_quantile: float | None = HIGH_QUANTILE
    high_threshold: float | None = None
    low_ratio: float = LOW_RATIO

    def __post_init__(self) -> None:
        if (self.high_quantile is None) == (self.high_threshold is None):
            raise ValueError("a threshold rule needs exactly one of `high_quantile` and "
                             f"`high_threshold`, got {self.high_quantile!r} and "
                             f"{self.high_threshold!r}")
        _check_rule(self.high_quantile, self.high_threshold, self.low_ratio, "thresholds")

    @property
    def absolute(self) -> bool:
        return self.high_threshold is not None

    def label(self) -> str:
        """``q0.7/0.4`` (quantile rule) or ``t0.03/0.4`` (absolute rule)."""
        high = f"t{self.high_threshold:g}" if self.absolute else f"q{self.high_quantile:g}"
        return f"{high}/{self.low_ratio:g}"


def apply_thresholds(res: EdgeResult, rule: Thresholds, *,
                     suppressed: np.ndarray | None = None) -> EdgeResult:
    """``res`` with its edges recomputed under another threshold rule.

    The same steps as :func:`rangescale.detect_edges` after filtering: non-maximum
    suppression of ``res.magnitude`` along ``(res.gx, res.gy)``, then hysteresis with
    ``high`` from ``rule`` (its quantile of ``res.magnitude`` over the whole image, or its
    absolute value) and ``low = low_ratio * high``. Equal, pixel for pixel, to the
    detector run with that rule on a float image in [0, 1], as the harness's frames are
    (a test holds it; ``detect_edges`` would scale an absolute threshold for an integer
    image, which this does not); the filtering is not repeated, so a threshold sweep
    costs one filtering.

    Parameters
    ----------
    res : EdgeResult
        A detector's full result (unmasked).
    rule : Thresholds
    suppressed : (H, W) ndarray of bool, optional
        ``nonmax_suppression(res.gx, res.gy, res.magnitude)``, when already computed.

    Returns
    -------
    EdgeResult
        ``edges``, ``low_threshold`` and ``high_threshold`` replaced.
    """
    if not isinstance(res, EdgeResult):
        raise TypeError(f"`res` must be an EdgeResult, got {type(res).__name__}")
    if not isinstance(rule, Thresholds):
        raise TypeError(f"`rule` must be a Thresholds, got {type(rule).__name__}")
    if suppressed is None:
        suppressed = nonmax_suppression(res.gx, res.gy, res.magnitude)
    high = (float(rule.high_threshold) if rule.absolute
            else float(np.quantile(res.magnitude, rule.high_quantile)))
    low = rule.low_ratio * high
    edges = hysteresis(np.where(suppressed, res.magnitude, np.float32(0)), low, high)
    return replace(res, edges=edges, low_threshold=float(low), high_threshold=high)


@dataclass(frozen=True)
class Method:
    """One row of a results table.

    ``sigma`` is a number (constant scale), ``"variable"`` (``K / R`` from the range),
    ``"lindeberg"`` (scale selection from the image); or ``union`` names the methods whose
    candidates are pooled (the paper's "all"); or ``baseline`` names a classical operator
    of :func:`rangescale.baseline_edges` (edge experiments only); or ``detector`` is a
    plug-in ``"module:callable"`` called with the keyword arguments ``params`` (a sorted
    tuple of (key, value) pairs, so that the method stays hashable).

    ``high_quantile``, ``high_threshold`` and ``low_ratio`` override the pipeline's
    threshold rule for this method (``sigma`` methods only; ``None``: the pipeline's).
    ``high_threshold`` is the absolute rule (a high threshold on the sigma-normalised
    gradient magnitude, where an ideal step of contrast ``c`` gives ``c / sqrt(2 pi)``),
    exclusive with ``high_quantile``; see :func:`method_thresholds`.

    Oracles, the ceilings of a stage: ``range = "truth"`` gives the method the ground-truth
    range instead of the experiment's range source (the scale map and the recognizer's
    expected widths); ``edges = "truth"`` is a method of its own whose edges are the
    frame's ground-truth edges (occluding contours and albedo edges), with the image
    gradient at sigma 1 for their directions and strength: the recognizer alone.
    """

    name: str
    sigma: float | str | None = None
    union: tuple[str, ...] = ()
    baseline: str = ""
    detector: str = ""
    params: tuple[tuple[str, object], ...] = ()
    high_quantile: float | None = None
    high_threshold: float | None = None
    low_ratio: float | None = None
    edges: str | None = None
    range: str | None = None

    def __post_init__(self) -> None:
        kinds = ((self.sigma is not None) + bool(self.union) + bool(self.baseline)
                 + bool(self.detector) + bool(self.edges))
        if kinds != 1:
            raise ValueError(f"method {self.name!r}: give exactly one of `sigma`, `union`, "
                             "`baseline`, `detector` or `edges`")
        for key in ("edges", "range"):
            if getattr(self, key) not in (None, "truth"):
                raise ValueError(f"method {self.name!r}: `{key}` must be 'truth' or unset, "
                                 f"got {getattr(self, key)!r}")
        if isinstance(self.sigma, str) and self.sigma not in ("variable", "lindeberg"):
            raise ValueError(f"method {self.name!r}: unknown sigma {self.sigma!r}; use a "
                             "number, 'variable' or 'lindeberg'")
        if isinstance(self.sigma, int | float) and not self.sigma > 0:
            raise ValueError(f"method {self.name!r}: sigma must be positive, got {self.sigma}")
        given = [k for k in _RULE_KEYS if getattr(self, k) is not None]
        if given and self.sigma is None:
            raise ValueError(f"method {self.name!r}: threshold rules ({', '.join(given)}) "
                             "apply to `sigma` methods only; a plug-in takes its own in "
                             "`params`")
        _check_rule(self.high_quantile, self.high_threshold, self.low_ratio,
                    f"method {self.name!r}")


@dataclass(frozen=True)
class PipelineConfig:
    """Everything the pipeline needs besides the frame.

    ``size_fraction``: the world scale of smoothing as a fraction of the sought
    diameter, ``K = fx * size_fraction * D``. ``fill`` and ``matcher`` are built-in
    names or ``"module:callable"`` plug-ins. The default threshold rule of the ``sigma``
    methods: ``high_quantile`` and ``low_ratio`` (adaptive), or, when ``high_threshold``
    is given, that absolute high threshold instead of the quantile (see
    :class:`Thresholds`); methods may override it. ``disparity_dir`` and ``export_dir``
    (absolute paths) are the outside matcher's files and the exported set they were
    computed on, for ``range_source = "disparity-files"``.
    """

    cues: Cues
    bank: ScaleBank = field(default_factory=ScaleBank)
    size_fraction: float = 0.25
    range_source: str = "stereo"
    fill: str = "nearest"
    matcher: str = "rangescale"
    max_disparity: int = 128
    stereo_window: int = 7
    high_quantile: float = 0.7
    low_ratio: float = 0.4
    high_threshold: float | None = None
    disparity_dir: str | None = None
    export_dir: str | None = None

    def __post_init__(self) -> None:
        if self.range_source not in RANGE_SOURCE_NAMES:
            raise ValueError(f"`range_source` must be one of {list(RANGE_SOURCE_NAMES)}, got "
                             f"{self.range_source!r}")
        if (self.range_source == "disparity-files") != (self.disparity_dir is not None):
            raise ValueError("`disparity_dir` is given exactly when `range_source` is "
                             f"'disparity-files', got range_source = {self.range_source!r}, "
                             f"disparity_dir = {self.disparity_dir!r}")
        _check_rule(self.high_quantile, None, self.low_ratio, "pipeline")
        _check_rule(None, self.high_threshold, None, "pipeline")


class MethodError(RuntimeError):
    """A method failed on a frame; the message is one line naming the method."""


def method_thresholds(m: Method, cfg: PipelineConfig) -> Thresholds:
    """The threshold rule of a ``sigma`` method: its own ``high_threshold`` or
    ``high_quantile`` if it gives one, else the pipeline's (``high_threshold`` if given,
    else ``high_quantile``); its own ``low_ratio`` if given, else the pipeline's."""
    low = m.low_ratio if m.low_ratio is not None else cfg.low_ratio
    if m.high_threshold is not None:
        return Thresholds(None, m.high_threshold, low)
    if m.high_quantile is not None:
        return Thresholds(m.high_quantile, None, low)
    if cfg.high_threshold is not None:
        return Thresholds(None, cfg.high_threshold, low)
    return Thresholds(cfg.high_quantile, None, low)


def method_call(m: Method, cfg: PipelineConfig) -> tuple[Callable, dict]:
    """The detector a method runs and the keyword arguments it passes.

    A ``sigma`` method gets its threshold rule here (:func:`method_thresholds`).
    """
    rule = method_thresholds(m, cfg) if m.sigma is not None else Thresholds()
    common = {"bank": cfg.bank, "low_ratio": rule.low_ratio,
              **({"high_threshold": rule.high_threshold} if rule.absolute
                 else {"high_quantile": rule.high_quantile})}
    if m.detector:
        return plugins.resolve(m.detector, "detector"), dict(m.params)
    if m.baseline:
        return plugins.resolve("classical"), {"operator": m.baseline}
    if m.sigma == "variable":
        return plugins.resolve("variable"), {**common, "diameter": cfg.cues.diameter,
                                             "size_fraction": cfg.size_fraction}
    if m.sigma == "lindeberg":
        return plugins.resolve("lindeberg"), common
    if m.union:
        raise ValueError(f"method {m.name!r} pools other methods; it has no detector")
    if m.edges:
        raise ValueError(f"method {m.name!r} takes the frame's true edges; it has no "
                         "detector")
    return plugins.resolve("constant"), {**common, "sigma": float(m.sigma)}


def check_methods(methods: tuple[Method, ...], cfg: PipelineConfig) -> None:
    """Resolve every plug-in of an experiment now, so that a typo fails before rendering."""
    for m in methods:
        if not m.union and not m.edges:
            try:
                method_call(m, cfg)
            except ValueError as exc:
                raise ValueError(f"method {m.name!r}: {exc}") from None
    if cfg.fill not in FILL_METHODS:
        plugins.resolve(cfg.fill, "fill")
    plugins.resolve(cfg.matcher, "matcher")


def _digest(fns: list[Callable]) -> str:
    """Digest of the source of the modules of ``fns`` ("" for none)."""
    if not fns:
        return ""
    return hashlib.sha256("\0".join(plugins.source_of(f) for f in fns).encode()).hexdigest()[:16]


def _stereo_plugins(cfg: PipelineConfig) -> list[Callable]:
    """The plug-in hole filler and matcher of a config (the built-ins are not plug-ins)."""
    return [plugins.resolve(ref, kind) for ref, kind in ((cfg.fill, "fill"),
                                                         (cfg.matcher, "matcher"))
            if ref not in FILL_METHODS and ref not in plugins.BUILTINS[kind]]


def plugin_sources(methods: tuple[Method, ...], cfg: PipelineConfig) -> str:
    """Digest of the source of every plug-in an experiment uses ("" when none): plug-ins
    live outside the fingerprinted packages, so their code must count on its own; so do
    an outside matcher's disparity files (their bytes)."""
    digest = _digest([method_call(m, cfg)[0] for m in methods if m.detector]
                     + _stereo_plugins(cfg))
    if cfg.range_source == "disparity-files":
        from harness.disparity_files import files_digest

        digest = f"{digest}+files-{files_digest(cfg)}"
    return digest


def run_method(m: Method, cfg: PipelineConfig, image: np.ndarray, range_m: np.ndarray,
               fx: float, *, need_gradients: bool):
    """One method's output on one frame, checked against the protocol.

    Raises :class:`MethodError` (one line naming the method) when the detector raises,
    writes into its (read-only) inputs, breaks the protocol (NaN or infinite magnitudes
    included), or, for a plug-in, kills its process or passes its time limit
    (:mod:`harness.sandbox`).
    """
    # Every method gets its own read-only copies: one that writes into its inputs fails
    # in its own name and cannot change what the methods after it see.
    image, range_m = _readonly_copy(image, image.dtype), _readonly_copy(range_m, np.float32)
    try:
        fn, params = method_call(m, cfg)
        name = f"detector {m.detector or fn.__name__!r}"
        if m.detector:  # a user's code: in the plug-in process, with a time limit
            out = sandbox.call(fn, image, range_m, fx=fx, **params)
        else:
            out = fn(image, range_m, fx=fx, **params)
        return check_output(out, image.shape, need_gradients=need_gradients, name=name)
    except sandbox.PluginError as exc:
        raise MethodError(f"method {m.name!r} failed: {exc}") from exc
    except Exception as exc:
        text = f"{type(exc).__name__}: {exc}".splitlines()[0]
        raise MethodError(f"method {m.name!r} failed: {text}") from exc


def _readonly_copy(a: np.ndarray, dtype) -> np.ndarray:
    out = np.array(a, dtype=dtype, copy=True, order="C")
    out.flags.writeable = False
    return out


def _range_key(frame_key: str, cfg: PipelineConfig) -> str:
    """What decides a frame's stereo range: the frame, the code (plug-ins included) and
    the parameters."""
    params = {"matcher": cfg.matcher, "fill": cfg.fill, "max_disparity": cfg.max_disparity,
              "window": cfg.stereo_window, "plugins": _digest(_stereo_plugins(cfg))}
    return f"{frame_key}|{fingerprint(RANGE_SOURCES, RANGE_LIBRARIES)}|" + json.dumps(
        params, sort_keys=True)


def frame_range(frame: Frame, cfg: PipelineConfig, *, frame_key: str | None = None,
                cache_root: str | None = None) -> tuple[np.ndarray, dict]:
    """The range map the detector uses, holes filled, and stereo quality figures.

    With ``frame_key`` (the frame's cache key) the matcher's output is memoised in the
    store at ``cache_root``, keyed by the frame, the matcher's code and its parameters:
    it does not depend on the method, so a warm run never recomputes it.
    """
    if cfg.range_source == "truth":
        r = frame.range.astype(np.float64)
        return plugins.fill(r, np.isfinite(r), cfg.fill), {}
    rig = frame.stereo_rig

    def fill(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
        r = range_from_disparity(values, rig)
        filled = plugins.fill(r, valid & np.isfinite(r), cfg.fill)
        return np.stack([values, filled]).astype(np.float32)

    def build() -> np.ndarray:
        disp = plugins.match(cfg.matcher, frame.left, frame.right, cfg.max_disparity,
                             window=cfg.stereo_window)
        return fill(np.where(disp.valid, disp.values, np.nan), disp.valid)

    if cfg.range_source == "disparity-files":
        from harness.disparity_files import frame_disparity

        values = frame_disparity(frame, cfg, frame_key=frame_key)
        stacked = fill(values, np.isfinite(values))
    elif frame_key is None:
        stacked = build()
    else:
        stacked = cached_array("range", build, fingerprint=_range_key(frame_key, cfg),
                               root=cache_root)
    values, filled = stacked[0], stacked[1].astype(np.float64)
    valid = np.isfinite(values)
    quality = stereo_metrics(values, frame.disparity, frame.valid, valid=valid, rig=rig,
                             filled_range=filled)
    return filled, {f"stereo_{k}": v for k, v in quality.as_dict().items()}


def scale_constant(frame: Frame, cfg: PipelineConfig) -> float:
    """``K = fx * size_fraction * D`` in pixel-metres."""
    return frame.rig["fx"] * cfg.size_fraction * cfg.cues.diameter


def cover_bank(K: float, near: float, far: float, *, ratio: float = 2.0) -> ScaleBank:
    """The bank whose scales span ``sigma = K / R`` for ranges ``R`` in ``[near, far]``.

    Parameters
    ----------
    K : float
        Scale constant ``fx * size_fraction * D`` (pixel-metres).
    near, far : float
        The objects' range interval in metres, ``0 < near < far``.
    ratio : float, default 2
        Ratio between neighbouring scales (> 1).

    Returns
    -------
    ScaleBank
        ``sigma0 = K / far`` (the farthest object's scale, exactly) and the fewest levels
        (at least 3, the parabola's) with ``sigma0 * ratio**(levels - 1) >= K / near``:
        no pixel of an object inside the interval is clamped.

    Raises
    ------
    ValueError
        For non-positive or misordered arguments, or a bank beyond
        :class:`~rangescale.ScaleBank`'s bounds.

    Examples
    --------
    Table 1 (fx 700, a quarter of 0.23 m, 4-30 m): K = 40.25, scales 1.34-10.06 px.

    >>> b = cover_bank(40.25, 4.0, 30.0)
    >>> b.levels, round(b.sigma0, 3), round(b.sigma_max, 2)
    (4, 1.342, 10.73)
    """
    K = positive(K, "K")
    near, far = positive(near, "near"), positive(far, "far")
    if not near < far:
        raise ValueError(f"`near` must be less than `far`, got near={near!r}, far={far!r}")
    ratio = positive(ratio, "ratio")
    if not ratio > 1:
        raise ValueError(f"`ratio` must exceed 1, got {ratio!r}")
    span = math.log(far / near) / math.log(ratio)
    # 1e-9: an interval spanning a whole number of ratios exactly needs no extra level.
    levels = max(3, math.ceil(span - 1e-9) + 1)
    return ScaleBank(K / far, levels, ratio)


def method_scale(frame: Frame, m: Method, cfg: PipelineConfig, range_m: np.ndarray):
    """The scale a method smooths with, for operators that take a scale rather than a
    detector (the corner experiment): a float, or a per-pixel map."""
    if m.sigma == "variable":
        return scale_from_range(range_m, scale_constant(frame, cfg), bank=cfg.bank)
    if m.sigma == "lindeberg":
        return lindeberg_scale(frame.left, bank=cfg.bank)
    if m.sigma is None:
        raise ValueError(f"method {m.name!r} has no scale; this experiment needs `sigma` "
                         "(a number, 'variable' or 'lindeberg')")
    return float(m.sigma)


def scale_facts(frame: Frame, cfg: PipelineConfig, range_m: np.ndarray, *,
                bands=None) -> dict:
    """How much of the frame the bank's clamp touches, below and above the bank.

    The wanted scale is ``K / R`` with ``R`` the range the methods use (``range_m``:
    stereo, holes filled, or the truth in the ablation); it is *low* where it falls below
    the bank's smallest scale (far pixels, smoothed more than asked) and *high* where it
    rises above its largest (near pixels, smoothed less than asked). Pixels are counted
    where the ground truth sees a surface (finite true range); where ``range_m`` is
    invalid (the methods then smooth at the bank's largest scale) the wanted scale is
    taken from the true range, since the used range asks for none.

    Parameters
    ----------
    frame : Frame
        Its ground-truth range picks each pixel's band; its instance mask and
        ``ordnance`` records give the object pixels.
    cfg : PipelineConfig
        ``K = fx * size_fraction * D`` and the bank.
    range_m : (H, W) ndarray
        The range the methods used, in metres.
    bands : sequence of float, optional
        Band edges in metres (``[evaluation] range_bands``); a band holds the pixels with
        ``lo <= R_true < hi``.

    Returns
    -------
    dict
        ``scale_K`` (pixel-metres); ``sigma_clamped_fraction`` and
        ``sigma_clamped_object_fraction`` (low + high, all pixels / object pixels);
        ``clamp_low``, ``clamp_high``, ``clamp_object_low``, ``clamp_object_high`` (the
        same split); ``scale_pixels`` and ``scale_object_pixels`` (the denominators); and
        per band ``B`` (``"4-10m"``) the same six with the suffix ``_B``. A fraction over
        no pixel is NaN.
    """
    from itertools import pairwise

    K = scale_constant(frame, cfg)
    r = np.asarray(range_m, np.float64)
    truth = np.asarray(frame.range, np.float64)
    seen = np.isfinite(truth) & (truth > 0)
    valid = np.isfinite(r) & (r > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        wanted = np.where(valid, K / np.where(valid, r, 1.0), K / np.where(seen, truth, 1.0))
    low = seen & (wanted < cfg.bank.sigma_min)
    high = seen & (wanted > cfg.bank.sigma_max)
    objects = seen & np.isin(frame.instance, [rec["id"] for rec in frame.records
                                              if rec.get("kind") == "ordnance"])

    def split(where: np.ndarray, suffix: str) -> dict:
        n, n_obj = int(where.sum()), int((where & objects).sum())

        def frac(mask: np.ndarray, total: int) -> float:
            return float(mask.sum() / total) if total else float("nan")

        return {f"scale_pixels{suffix}": n, f"scale_object_pixels{suffix}": n_obj,
                f"clamp_low{suffix}": frac(low & where, n),
                f"clamp_high{suffix}": frac(high & where, n),
                f"clamp_object_low{suffix}": frac(low & where & objects, n_obj),
                f"clamp_object_high{suffix}": frac(high & where & objects, n_obj)}

    out = {"scale_K": float(K), **split(seen, "")}
    out["sigma_clamped_fraction"] = out["clamp_low"] + out["clamp_high"]
    out["sigma_clamped_object_fraction"] = out["clamp_object_low"] + out["clamp_object_high"]
    for lo, hi in pairwise(bands or ()):
        out.update(split(seen & (truth >= lo) & (truth < hi), f"_{lo:g}-{hi:g}m"))
    return out


@dataclass
class Recognition:
    """What :func:`recognise` found on one frame.

    ``candidates``, ``times`` (seconds) and ``errors`` (one line each) by method name;
    ``results`` (only when asked for) the edges each method's candidates came from and
    the range it used, for the miss analysis (:mod:`harness.misses`).
    """

    candidates: dict[str, Candidates]
    times: dict[str, float]
    errors: dict[str, str]
    results: dict[str, tuple[EdgeResult, np.ndarray]] = field(default_factory=dict)


def true_range(frame: Frame, cfg: PipelineConfig) -> np.ndarray:
    """The frame's ground-truth range, holes (the sky) filled as the pipeline fills."""
    r = frame.range.astype(np.float64)
    return plugins.fill(r, np.isfinite(r), cfg.fill)


def true_edges(frame: Frame) -> EdgeResult:
    """The frame's ground-truth edges (occluding contours and albedo edges) with the
    image's normalised gradient at sigma 1 for their directions and strengths."""
    g = gaussian_gradient(frame.left, 1.0)
    magnitude = np.sqrt(g.x * g.x + g.y * g.y)
    return EdgeResult(np.ascontiguousarray(frame.edges, dtype=bool), magnitude, g.x, g.y,
                      1.0, 0.0, 0.0)


def recognise(frame: Frame, methods: tuple[Method, ...], cfg: PipelineConfig,
              range_m: np.ndarray, *, keep_results: bool = False) -> Recognition:
    """Candidates of every method on one frame, the time each took, and the methods that
    failed (name -> one-line error); a failing method does not stop the others. Methods
    with ``range = "truth"`` get the ground-truth range instead of ``range_m``; an
    ``edges = "truth"`` method, the frame's true edges."""
    fx = frame.rig["fx"]
    out: dict[str, Candidates] = {}
    times: dict[str, float] = {}
    errors: dict[str, str] = {}
    results: dict[str, tuple[EdgeResult, np.ndarray]] = {}
    truth: list[np.ndarray] = []  # computed once, when some method asks for it
    for m in methods:
        if m.union:
            continue
        if m.baseline:
            errors[m.name] = (f"method {m.name!r}: baselines give no gradients to recognise "
                              "ordnance from; use them in edge experiments")
            continue
        t = time.perf_counter()
        if m.range == "truth" and not truth:
            truth.append(true_range(frame, cfg))
        r = truth[0] if m.range == "truth" else range_m
        try:
            res = true_edges(frame) if m.edges else run_method(m, cfg, frame.left, r, fx,
                                                               need_gradients=True)
            out[m.name] = find_ordnance(res.edges, res.orientation, r, fx,
                                        magnitude=res.magnitude, cues=cfg.cues)
        except MethodError as exc:
            errors[m.name] = str(exc)
            continue
        except (ValueError, TypeError) as exc:  # its output, refused by the recognizer
            errors[m.name] = (f"method {m.name!r} failed: {type(exc).__name__}: "
                              f"{exc}".splitlines()[0])
            continue
        times[m.name] = time.perf_counter() - t
        if keep_results:
            results[m.name] = (res, r)
    for m in methods:
        if m.union:
            missing = [n for n in m.union if n not in out]
            if missing:
                errors[m.name] = f"method {m.name!r} pools methods without results {missing}"
                continue
            t = time.perf_counter()
            out[m.name] = merge_duplicates(Candidates.concatenate([out[n] for n in m.union]),
                                           cfg.cues)
            times[m.name] = time.perf_counter() - t
    return Recognition(out, times, errors, results)
