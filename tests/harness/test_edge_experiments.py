"""CI-size dotplane and corners experiments through the runner and the report."""

import json

import numpy as np
import pandas as pd
import pytest

from harness.reporting import photograph_panel, report_run
from harness.runner import run_experiment
from harness.tasks import ground_area_per_pixel
from scenes.render import render


def test_dotplane_ci_runs_and_reports(tmp_path):
    run = run_experiment("dotplane-ci", out=tmp_path / "run", workers=1,
                         cache_root=tmp_path / "cache", quiet=True)
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    assert set(results["method"]) >= {"1.0", "2.0", "4.0", "variable", "lindeberg", "sobel"}
    assert results["f"].between(0, 1).all() and (results["f"] > 0.2).all()
    sweep = np.asarray(json.loads(results["sweep"].iloc[0]))
    assert sweep.shape == (9, 4)
    assert (np.diff(sweep[:, 3]) <= 0).all()  # fewer predictions at higher thresholds
    report = report_run(run)
    text = report.read_text()
    assert "ods" in text and "F per range band" in text
    for name in ("edges.md", "bands.md", "f_vs_range.png", "panel.png", "photographs.png"):
        assert (run / name).stat().st_size > 0


def test_corners_ci_runs_and_reports(tmp_path):
    run = run_experiment("corners-ci", out=tmp_path / "run", workers=1,
                         cache_root=tmp_path / "cache", quiet=True)
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    assert (results["corners"] > 0).all()
    text = report_run(run).read_text()
    assert "flatness_sd_log" in text


def test_ground_area_is_the_footprint_of_flat_ground():
    from scenes import NoiseSpec, SceneSpec

    frame = render(SceneSpec("rockfield", 1, relief=0.0, rocks=0, noise=NoiseSpec(0, 0, 0)))
    area = ground_area_per_pixel(frame)
    rig = frame.rig
    pose = np.asarray(rig["left_pose"])

    def ground(u, v):  # where the ray through (u, v) meets z = 0
        ray = pose[:3, :3] @ np.array([(u - rig["cx"]) / rig["fx"],
                                       (v - rig["cy"]) / rig["fy"], 1.0])
        return pose[:3, 3] + ray * (-pose[2, 3] / ray[2])

    for v, u in ((480, 100), (300, 375), (60, 600)):
        q = [ground(u + du, v + dv) for du, dv in ((-.5, -.5), (.5, -.5), (.5, .5), (-.5, .5))]
        x, y = np.array([p[0] for p in q]), np.array([p[1] for p in q])
        exact = 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))
        assert abs(area[v, u] - exact) <= 0.02 * exact, (v, u, area[v, u], exact)


def test_photograph_panel_has_every_method():
    panel = photograph_panel()
    assert len(panel["images"]) == 3 and len(panel["images"][0]) == 5
    assert all(im.any() for row in panel["images"] for im in row[1:])




def test_salience_ci_runs_and_reports(tmp_path):
    run = run_experiment("salience-ci", out=tmp_path / "run", workers=1,
                         cache_root=tmp_path / "cache", quiet=True)
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    assert results["object"].any() and (~results["object"]).any()
    text = report_run(run).read_text()
    assert "strength_m" in text and "(chance)" in text


def test_average_precision_hand_computed():
    from reports.salience import average_precision

    assert average_precision([3, 2, 1], [True, False, True]) == pytest.approx((1 + 2 / 3) / 2)
    assert average_precision([1, 2, 3], [True, False, False]) == pytest.approx(1 / 3)
    assert np.isnan(average_precision([1, 2], [False, False]))


def test_holes_ci_runs_reuses_frames_and_reports(tmp_path):
    import scenes.render as render_mod

    cache = tmp_path / "cache"
    run = run_experiment("holes-ci", out=tmp_path / "a", workers=1, cache_root=cache,
                         quiet=True)
    before = render_mod.RENDER_COUNT
    run_experiment("holes-ci", out=tmp_path / "b", workers=1, cache_root=cache, quiet=True)
    assert render_mod.RENDER_COUNT == before  # the second sweep renders nothing
    results = pd.read_csv(run / "results.csv")
    assert set(results["model"]) == {"dropout", "blobs", "texture", "occlusion", "margin",
                                     "matcher"}
    assert set(results["fill"]) == {"nearest", "inpaint", "diffusion", "none"}
    zero = results[(results["fraction"] == 0) & (results["model"] != "matcher")]
    assert (zero["scale_log2_error"] < 1e-6).all()
    text = report_run(run).read_text()
    assert "starts to hurt" in text
