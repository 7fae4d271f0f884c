"""Exact fingerprints of each stage of the pipeline on fixed inputs: where two machines,
or two versions of the code, part.

:func:`stage_fingerprints` runs the stages in pipeline order on inputs fixed by this
module (a seeded random image, the dot plane of seed 3, the first ``table1`` frame of
seed 0, the paper's methods with the ``table1`` configuration) and returns, per stage, a
short SHA-256 of its exact output and a few numbers that say how large a difference is.
``harness fingerprint`` prints them, compares them with a file (``--diff``) and writes
one (``--write``); ``harness/baselines/stages.json`` holds them for the code and lock of
this checkout, and the test suite compares against it, naming the first stage that
differs. :func:`digest` is one hash of them all, which a baseline records.

A result is meant to be a function of the code, the lock and the inputs only; this is
how that is checked (see docs/DESIGN.md, "The same numbers on every machine").
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from scenes.fingerprint import ROOT, code_fingerprint

#: The committed fingerprints of this checkout's code and lock.
GOLDEN = ROOT / "harness" / "baselines" / "stages.json"
#: The experiment whose frame, configuration and methods the recognition stages use.
EXPERIMENT = "table1"


def array_hash(a: np.ndarray) -> str:
    """16 hex digits of SHA-256 over ``a``'s dtype, shape and bytes (C order)."""
    a = np.ascontiguousarray(a)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()[:16]


def _numbers(a: np.ndarray) -> dict:
    f = np.asarray(a, np.float64)
    f = f[np.isfinite(f)]
    if f.size == 0:
        return {"finite": 0}
    return {"finite": int(f.size), "mean": round(float(f.mean()), 6),
            "p50": round(float(np.median(f)), 6)}


def _stages() -> Iterator[tuple[str, Callable[[dict], dict]]]:
    """``(name, fn)`` in pipeline order; ``fn(state)`` returns the stage's record and may
    leave what later stages need in ``state``."""
    import rangescale as rs
    from rangescale.scale import (
        _kernels,
        correlate_separable,
        hypot,
        laplacian_of_gaussian,
        level_response,
    )

    def filters(state: dict) -> dict:
        img = np.random.default_rng(12345).random((97, 131), dtype=np.float32)
        out = {}
        for sigma in (1.0, 2.0, 17.2):
            g, dg = _kernels(sigma)
            for border in (0, 1, 2, 4):
                out[f"dx{sigma:g}b{border}"] = array_hash(
                    correlate_separable(img, dg, g, border))
        out["log1"] = array_hash(laplacian_of_gaussian(img, 1.0))
        for sigma in (8.6, 17.2):  # bank levels on reduced grids of step 4 and 8
            for border in (0, 1, 2, 4):
                out[f"level{sigma:g}b{border}"] = array_hash(
                    level_response(img, sigma, "dx", border))
        gx, gy = img - 0.5, img[::-1].copy() - 0.25
        out["hypot"] = array_hash(hypot(gx, np.ascontiguousarray(gy)))
        return {"hash": _digest_of(out), **out}

    def textures(state: dict) -> dict:
        from scenes.textures import dot_texture, gravel_texture

        albedo, label = dot_texture(0.06)
        return {"dots": array_hash(albedo), "dot_labels": array_hash(label),
                "gravel": array_hash(gravel_texture(0))}

    def render_dotplane(state: dict) -> dict:
        from scenes.families import family_specs
        from scenes.render import render

        f = render(family_specs("dotplane", 1, seed=3)[0])
        return {"left_rgb": array_hash(f.left_rgb), "left": array_hash(f.left),
                "depth": array_hash(np.nan_to_num(f.depth)), **_numbers(f.left)}

    def render_table1(state: dict) -> dict:
        from harness.config import load_experiment
        from scenes.render import render

        exp = load_experiment(EXPERIMENT, seed=0)
        frame = render(exp.scene_specs()[0])
        state.update(exp=exp, frame=frame)
        return {"left_rgb": array_hash(frame.left_rgb), "right_rgb": array_hash(frame.right_rgb),
                "left": array_hash(frame.left), "right": array_hash(frame.right),
                "depth": array_hash(np.nan_to_num(frame.depth)),
                "instance": array_hash(frame.instance), **_numbers(frame.left)}

    def stereo(state: dict) -> dict:
        from harness.pipeline import frame_range

        frame, cfg = state["frame"], state["exp"].pipeline
        disp = rs.stereo_match(frame.left, frame.right, cfg.max_disparity,
                               window=cfg.stereo_window)
        range_m, quality = frame_range(frame, cfg)
        state["range_m"] = range_m
        return {"values": array_hash(np.where(disp.valid, disp.values, np.nan)),
                "valid": int(disp.valid.sum()), "range": array_hash(range_m),
                "bad2": round(float(quality["stereo_bad2"]), 6)}

    def scale_map(state: dict) -> dict:
        from harness.pipeline import scale_constant

        exp, frame = state["exp"], state["frame"]
        sm = rs.scale_from_range(state["range_m"], scale_constant(frame, exp.pipeline),
                                 bank=exp.pipeline.bank)
        return {"hash": array_hash(sm.sigma), **_numbers(sm.sigma)}

    yield "filters", filters
    yield "textures", textures
    yield "render_dotplane", render_dotplane
    yield "render_table1", render_table1
    yield "stereo", stereo
    yield "scale_map", scale_map

    def method_stage(name: str) -> Callable[[dict], dict]:
        def run(state: dict) -> dict:
            from harness.pipeline import run_method

            exp, frame = state["exp"], state["frame"]
            m = next(m for m in exp.methods if m.name == name)
            res = run_method(m, exp.pipeline, frame.left, state["range_m"], frame.rig["fx"],
                             need_gradients=True)
            cand = rs.find_ordnance(res.edges, res.orientation, state["range_m"],
                                    frame.rig["fx"], magnitude=res.magnitude,
                                    cues=exp.pipeline.cues)
            return {"edges": array_hash(res.edges), "magnitude": array_hash(res.magnitude),
                    "edge_pixels": int(res.edges.sum()),
                    "candidates": _digest_of({f: array_hash(np.asarray(getattr(cand, f)))
                                              for f in cand.__dataclass_fields__}),
                    "n_candidates": len(cand)}
        return run

    from harness.config import load_experiment

    for m in load_experiment(EXPERIMENT, seed=0).methods:
        if not (m.union or m.edges or m.range):  # the detectors (not pools or oracles)
            yield f"method {m.name}", method_stage(m.name)

    def corners(state: dict) -> dict:
        c = rs.detect_corners(state["frame"].left, 2.0)
        return {"xy": array_hash(c.xy), "w": array_hash(c.w), "n": len(c)}

    def synthetic_bar(state: dict) -> dict:
        # The find_ordnance doctest's image: exact ties everywhere, so that any change of
        # rounding moves pixels.
        im = np.full((120, 200), 0.6)
        im[56:64, 60:120] = 0.2
        res = rs.detect_edges(im, 1.0)
        r = np.full(im.shape, 700 * 0.23 / 8)
        c = rs.find_ordnance(res.edges, res.orientation, r, 700.0, magnitude=res.magnitude,
                             cues=rs.Cues.small_bomb())
        return {"edges": array_hash(res.edges), "magnitude": array_hash(res.magnitude),
                "centres": np.asarray(c.centre).round(3).tolist()}

    yield "corners", corners
    yield "synthetic_bar", synthetic_bar


def _digest_of(records: dict) -> str:
    text = json.dumps(records, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def stage_fingerprints(*, stop_at: str | None = None) -> dict[str, dict]:
    """Each stage's record, in pipeline order (up to and including ``stop_at``)."""
    state: dict = {}
    out: dict[str, dict] = {}
    for name, fn in _stages():
        out[name] = fn(state)
        if name == stop_at:
            break
    return out


def digest(stages: dict[str, dict]) -> str:
    """One hash of every stage's record."""
    return _digest_of(stages)


def first_difference(mine: dict[str, dict], theirs: dict[str, dict]) -> str | None:
    """A line naming the first stage (in ``mine``'s order, then ``theirs``') whose record
    differs, with both records; ``None`` when all agree."""
    for name in [*mine, *(n for n in theirs if n not in mine)]:
        a, b = mine.get(name), theirs.get(name)
        if a != b:
            keys = sorted(set(a or {}) | set(b or {}))
            parts = [f"{k}: {(a or {}).get(k)!r} here, {(b or {}).get(k)!r} there"
                     for k in keys if (a or {}).get(k) != (b or {}).get(k)]
            return f"stage {name!r} differs first ({'; '.join(parts)})"
    return None


def read(path: str | Path) -> dict:
    """The ``stages`` of a fingerprint file written by :func:`write`."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
        stages = data["stages"]
    except FileNotFoundError:
        raise ValueError(f"fingerprint file {str(p)!r} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"fingerprint file {str(p)!r} is not a stage fingerprint file "
                         f"({type(exc).__name__}: {exc})") from None
    if not isinstance(stages, dict):
        raise ValueError(f"fingerprint file {str(p)!r}: `stages` must be an object")
    return stages


def document(stages: dict[str, dict]) -> dict:
    """The file form: the stages, their digest, and the code and libraries that made
    them."""
    code = code_fingerprint()
    return {"digest": digest(stages), "code": code["digest"], "sources": code["sources"],
            "libraries": code["libraries"], "stages": stages}
