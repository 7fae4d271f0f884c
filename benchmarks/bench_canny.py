"""Adaptive Canny against scikit-image's single-scale Canny (sigma 2), the peer every row
is a ratio to, and OpenCV's Canny on the blurred image, with the two banks: 1, 2, 4 (sigma
= K / R for a 4-25 m range ramp, K 16) and the one ``table1`` runs (``bank = "cover"``:
K = 700 * 0.4 * 0.23 = 64.4 over 4-30 m, four scales 2.15-17.2 px; the same ramp, and a
rendered table1 frame with its stereo range); then each run's stages, the scaling with
size, and the compile time of the compiled loops (cold and warm numba cache, in fresh
processes). The issue's targets: both banks <= 0.4x scikit-image, the table1 bank <= 4x
OpenCV."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
from skimage import data, feature

from benchmarks.common import interleaved_times, row
from rangescale import _kernels, detect_edges, scale_from_range
from rangescale.edges import _flood, _quantile, _state
from rangescale.scale import ScaleBank, _filter_levels, bank_responses, grid_step, hypot

REPEAT = 11

#: One detect_edges call in a fresh interpreter; prints import and first-call seconds.
_FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np
from rangescale import detect_edges
t1 = time.perf_counter()
img = np.random.default_rng(0).random((64, 80)).astype(np.float32)
detect_edges(img, np.full(img.shape, 1.7, np.float32))
detect_edges(img, 2.0, mask=img > 0.2)
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def _image(height: int, width: int) -> np.ndarray:
    img = data.camera().astype(np.float32) / 255
    return cv2.resize(img, (width, height), interpolation=cv2.INTER_LINEAR)


def _sigma(height: int, width: int, K: float = 16.0, bank: ScaleBank | None = None,
           ) -> np.ndarray:
    r = np.tile(np.linspace(25.0, 4.0, height, dtype=np.float32)[:, None], (1, width))
    return scale_from_range(r, K, bank=bank).sigma


def _first_call_seconds(cache_dir: str) -> tuple[float, float]:
    """Import and first-call seconds of a fresh process whose numba cache is
    ``cache_dir``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(Path(__file__).parents[1]),
                                                      env.get("PYTHONPATH")]))
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, check=True,
                         capture_output=True, text=True, timeout=300)
    imp, first = (float(x) for x in out.stdout.split())
    return imp, first


#: The table1 bank's scale constant: fx 700 px, size_fraction 0.4, diameter 0.23 m.
TABLE1_K = 700.0 * 0.4 * 0.23


def _stages(img, sig, bank, peer: float, title: str) -> None:
    """The adaptive run's stages, interleaved, as ratios to ``peer``."""
    border = cv2.BORDER_REPLICATE
    kinds = ("dx", "dy")
    clamped = np.clip(sig, np.float32(bank.sigma_min), np.float32(bank.sigma_max))
    zf, need = bank._log_index(clamped)
    zf, need = zf.copy(), need.copy()  # workspace arrays are reused by every call
    stack, slot = _filter_levels(img, need, kinds, bank, border)
    stack = stack.copy()
    scales = np.array(bank.sigmas, np.float32)
    interp = np.empty((2, *img.shape), np.float32)
    (gx, gy), _ = bank_responses(img, sig, kinds, bank, border, normalized=True)
    mag = hypot(gx, gy)
    high = _quantile(mag, 0.7)
    low = 0.4 * high
    state = np.empty(img.shape, np.uint8)
    _, weak, n_weak = _state(gx, gy, mag, None, low, high, is_hypot=True, out=state)
    weak = weak[:n_weak].copy()
    out = (np.empty(img.shape, np.float32), np.empty(img.shape, np.float32),
           np.empty((bank.levels, img.shape[0]), bool))
    lo, hi = np.float32(bank.sigma_min), np.float32(bank.sigma_max)
    t = interleaved_times({
        "index": lambda: _kernels.clamp_log_index(
            sig, lo, hi, np.float32(bank.sigma0), np.float32(math.log(bank.ratio)),
            bank.levels, *out),
        "filters": lambda: _filter_levels(img, need, kinds, bank, border),
        "interpolate": lambda: _kernels.interpolate(zf, need, slot, stack, scales, interp),
        "magnitude": lambda: hypot(gx, gy, out=out[0]),
        "quantile": lambda: _quantile(mag, 0.7),
        "nms": lambda: _state(gx, gy, mag, None, low, high, is_hypot=True, out=state),
        "hysteresis": lambda: _flood(state.copy(), weak, n_weak),
    }, REPEAT)
    print(f"  stages of the adaptive run, {title} (ratios to skimage):")
    levels = ", ".join(f"{s:.3g} (grid {grid_step(s)}): {int(need[n].sum())}"
                       for n, s in enumerate(bank.sigmas))
    for name, key, extra in (
            ("clamp + log index + level rows", "index", ""),
            ("filters on needed rows", "filters", f"rows per level {levels}"),
            ("interpolation, 2 kinds (compiled)", "interpolate", ""),
            ("gradient magnitude (compiled)", "magnitude", ""),
            ("quantile threshold (sampled bracket)", "quantile", ""),
            ("non-maximum suppression + thresholds", "nms", ""),
            ("hysteresis (weak components)", "hysteresis", "")):
        print(row(f"  {name}", t[key], peer, extra))


def _table1_frame():
    """A rendered table1 frame's left image, its stereo range's scale map and the bank."""
    from harness.config import load_experiment
    from harness.pipeline import frame_range, scale_constant
    from scenes import frame_cache
    from scenes.families import family_specs

    cfg = load_experiment("table1").pipeline
    cache = frame_cache()
    spec = family_specs("table1", 1, seed=99)[0]
    frame = cache.get(spec)
    range_m, _ = frame_range(frame, cfg, frame_key=cache.key(spec))
    sig = scale_from_range(range_m, scale_constant(frame, cfg), bank=cfg.bank).sigma
    return frame.left, sig, cfg.bank


def main() -> None:
    from harness.pipeline import cover_bank

    print(f"canny: 750x500, adaptive sigma = K / R, medians of {REPEAT} round-robin runs; "
          "ratios to skimage.feature.canny(sigma=2)")
    img = _image(500, 750)
    u8 = (img * 255).astype(np.uint8)
    default, cover = ScaleBank(), cover_bank(TABLE1_K, 4.0, 30.0)
    sig = _sigma(500, 750)
    sig_cover = _sigma(500, 750, TABLE1_K, cover)
    f_img, f_sig, f_bank = _table1_frame()
    f_u8 = (np.clip(f_img, 0, 1) * 255).astype(np.uint8)
    t = interleaved_times({
        "skimage": lambda: feature.canny(img, 2.0),
        "adaptive": lambda: detect_edges(img, sig),
        "cover": lambda: detect_edges(img, sig_cover, bank=cover),
        "constant": lambda: detect_edges(img, 2.0),
        "opencv": lambda: cv2.Canny(cv2.GaussianBlur(u8, (0, 0), 2.0), 40, 100),
        "frame skimage": lambda: feature.canny(f_img, 2.0),
        "frame cover": lambda: detect_edges(f_img, f_sig, bank=f_bank),
        "frame opencv": lambda: cv2.Canny(cv2.GaussianBlur(f_u8, (0, 0), 2.0), 40, 100),
    }, REPEAT)
    sk, cv = t["skimage"], t["opencv"]
    print(row("skimage.feature.canny(sigma=2) [peer]", sk, sk))
    print(row("rangescale canny(sigma=K/R), bank 1-2-4", t["adaptive"], sk, target=0.4))
    print(row("rangescale canny(sigma=K/R), table1 bank", t["cover"], sk, target=0.4))
    print(row("cv2.Canny on cv2.GaussianBlur(sigma=2)", cv, sk))
    print(row("  table1 bank against OpenCV", t["cover"], cv, target=4.0))
    print(row("rangescale canny(sigma=2.0)", t["constant"], sk))
    print("  a rendered table1 frame (seed 99) with its stereo range, the table1 bank:")
    print(row("  skimage.feature.canny(sigma=2) [peer]", t["frame skimage"],
              t["frame skimage"]))
    print(row("  rangescale canny(sigma=K/R), table1 bank", t["frame cover"],
              t["frame skimage"]))
    print(row("  against OpenCV's blur + Canny", t["frame cover"], t["frame opencv"]))
    _stages(img, sig, default, sk, "bank 1-2-4")
    _stages(img, sig_cover, cover, sk, "table1 bank")
    print("  scaling (adaptive / skimage at the same size):")
    for mp, (h, w) in (("0.25 MP", (408, 612)), ("1 MP", (816, 1224)), ("4 MP", (1632, 2448))):
        im, sg = _image(h, w), _sigma(h, w)
        ts = interleaved_times({"ours": lambda im=im, sg=sg: detect_edges(im, sg),
                                "skimage": lambda im=im: feature.canny(im, 2.0)}, 5)
        print(row(f"  {mp} ({w}x{h})", ts["ours"], ts["skimage"],
                  f"skimage {ts['skimage'] * 1e3:.0f} ms"))
    print("  compiled loops, fresh process (import / first two calls):")
    with tempfile.TemporaryDirectory() as cache:
        for label in ("cold numba cache (compiles)", "warm numba cache"):
            imp, first = _first_call_seconds(cache)
            print(row(f"  {label}", first, None, f"import {imp:.2f} s"))
