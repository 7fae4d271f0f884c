"""Top-level task functions (picklable, so worker processes and Dask can run them)."""

from __future__ import annotations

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


def recognition_task(job: tuple[str, dict, dict, str]) -> dict:
    """One frame of a recognition experiment: every method's candidates and scores.

    ``job`` is (experiment name or path, experiment seed override dict, spec dict, cache
    root). Returns ``{"rows": [...], "candidates": {method: records}}``.
    """
    import time

    from harness.config import load_experiment
    from harness.pipeline import run_methods
    from harness.scoring import score_frame

    experiment_ref, overrides, spec_dict, root = job
    exp = load_experiment(experiment_ref, **overrides)
    spec = SceneSpec.from_dict(spec_dict)
    t0 = time.perf_counter()
    frame = FrameCache(root).get(spec)
    t_frame = time.perf_counter() - t0
    cands, times, facts = run_methods(frame, list(exp.methods), exp.pipeline)
    fx = frame.rig["fx"]
    target = [r for r in frame.records if r["kind"] == "ordnance"]
    rows = []
    for m in exp.methods:
        s = score_frame(cands[m.name], frame.instance, frame.records, fx)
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
            "correct": {m.name: score_frame(cands[m.name], frame.instance, frame.records,
                                            fx).correct.tolist() for m in exp.methods}}
