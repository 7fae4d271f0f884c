"""``[scenes] source = "files"``: the edge and corner kinds on real rectified pairs, with
ground-truth-free measures."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pandas as pd
import pytest
from skimage import data

from harness.config import load_experiment
from harness.real_pairs import surface_area_per_pixel
from harness.reporting import report_run
from harness.runner import run_experiment
from harness.tasks import ground_area_per_pixel
from rangescale.camera import PinholeCamera
from scenes.formats import (
    KITTI,
    MIDDLEBURY,
    Calibration,
    encode_png,
    kitti_calib,
    middlebury_calib,
)
from scenes.frame import Frame
from scenes.pairs import load_pair, pair_specs
from scenes.rig import build_rig
from scenes.spec import RigSpec


def test_surface_area_of_flat_ground_is_its_footprint():
    rig = build_rig(RigSpec(width=160, height_px=120, fx=150.0, tilt_deg=25.0))
    cam = rig.camera
    dz = (cam.rays() @ rig.left_pose[:3, :3].T)[..., 2]
    depth = np.where(dz < 0, -rig.left_pose[2, 3] / np.minimum(dz, -1e-9), np.nan)
    frame = Frame({"depth": depth.astype(np.float32)}, {},
                  {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy,
                   "width": cam.width, "height": cam.height, "baseline": 0.3,
                   "left_pose": rig.left_pose.tolist()})
    exact = ground_area_per_pixel(frame)
    estimate = surface_area_per_pixel(depth * cam.ray_norm(), cam)
    inner = (slice(10, -10), slice(10, -10))  # the smoothing reaches the border
    assert np.allclose(estimate[inner], exact[inner], rtol=0.01)
    assert estimate[inner].max() / estimate[inner].min() > 20  # far pixels cover more
    # Constant range is a sphere around the camera: each pixel covers R^2 times its solid
    # angle; across the step from 2 to 20 m the difference is the step, so it is capped.
    step = np.where(np.arange(160)[None, :] < 80, 2.0, 20.0) * np.ones((120, 1))
    sphere = step**2 / (cam.ray_norm() ** 3 * cam.fx * cam.fy)
    cap = sphere / math.cos(math.radians(85))
    for smoothing in (0.0, 2.0):
        area = surface_area_per_pixel(step, cam, smoothing=smoothing)
        assert (area <= cap * (1 + 1e-12)).all()
        assert np.allclose(area[5:-5, 5:70], sphere[5:-5, 5:70], rtol=0.01)
        assert np.allclose(area[5:-5, 90:-5], sphere[5:-5, 90:-5], rtol=0.01)
    assert np.isclose(surface_area_per_pixel(step, cam, smoothing=0)[60, 80], cap[60, 80])


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    """Middlebury's Motorcycle (scikit-image's copy) at half size, in both layouts."""
    left, right, disp = data.stereo_motorcycle()
    size = (disp.shape[1] // 2, disp.shape[0] // 2)
    left, right = (cv2.resize(cv2.cvtColor(x, cv2.COLOR_RGB2BGR), size,
                              interpolation=cv2.INTER_AREA) for x in (left, right))
    disp = cv2.resize(np.where(np.isfinite(disp), disp, 0), size,
                      interpolation=cv2.INTER_NEAREST) / 2
    disp = np.where(disp > 0, disp, np.nan).astype(np.float32)
    cal = Calibration(994.978 / 2, 994.978 / 2, 311.193 / 2, 254.877 / 2,
                      (311.193 + 31.086) / 2, 0.193001, size[0], size[1], ndisp=32)
    root = tmp_path_factory.mktemp("pairs")
    for lay, calib in ((MIDDLEBURY, middlebury_calib(cal)), (KITTI, kitti_calib(cal))):
        name = "moto" if lay is MIDDLEBURY else "000000"
        files = {"left": encode_png(left), "right": encode_png(right),
                 "calib": calib.encode(), "disparity": lay.encode_disparity(disp)}
        for role, content in files.items():
            path = root / lay.name / lay.path(role, name)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(content)
    return {"root": root, "disparity": disp, "calibration": cal}


EDGES = """include = "dotplane"
name = "{name}"
[scenes]
source = "files"
dir = "{dir}"
[pipeline]
range_source = "{source}"
max_disparity = 32
[cues]
diameter = 0.04
length = 0.04
[evaluation]
range_bands = [2.0, 3.0, 4.0, 6.0]
[[methods]]
name = "2.0"
sigma = 2.0
[[methods]]
name = "variable"
sigma = "variable"
[[methods]]
name = "sobel"
baseline = "sobel"
"""


def edges_toml(tmp_path, name: str, folder, source: str = "stereo") -> str:
    path = tmp_path / f"{name}.toml"
    path.write_text(EDGES.format(name=name, dir=folder, source=source))
    return str(path)


def test_a_pair_loads_from_either_layout(pairs):
    (m,) = pair_specs(pairs["root"] / "middlebury")
    (k,) = pair_specs(pairs["root"] / "kitti")
    fm, fk = load_pair(m), load_pair(k)
    assert np.array_equal(fm.left, fk.left) and np.array_equal(fm.right, fk.right)
    kitti_rig = {**fk.rig, "ndisp": fm.rig["ndisp"]}  # KITTI's calibration has no ndisp
    assert fm.rig == kitti_rig and fm.rig["doffs"] == pytest.approx(31.086 / 2, abs=1e-12)
    assert np.array_equal(fm.disparity, pairs["disparity"], equal_nan=True)
    assert np.nanmax(np.abs(fk.disparity - pairs["disparity"])) <= 1 / 512
    assert m.content_hash() != k.content_hash() and m.name == "moto"


def test_edges_on_real_pairs_are_ground_truth_free(pairs, tmp_path):
    runs = {}
    for lay in ("middlebury", "kitti"):
        toml = edges_toml(tmp_path, f"edges-{lay}", pairs["root"] / lay)
        runs[lay] = run_experiment(toml, out=tmp_path / lay, workers=1, quiet=True)
    a, b = (pd.read_csv(runs[k] / "results.csv", dtype={"method": str}) for k in runs)
    assert list(a["method"]) == ["2.0", "variable", "sobel"]
    assert (a["ground_truth"] == "none").all()
    assert not {"precision", "recall", "f"} & set(a.columns)
    # The same pixels and calibration in either layout: the same numbers.
    for col in ("edge_pixels", "density", "range_valid_fraction", "clamp_high"):
        assert a[col].tolist() == b[col].tolist()
    for _, row in a.iterrows():
        bands = np.array(json.loads(row["density"]))
        assert bands.shape == (3, 3) and (bands[:, 2] > 0).all()
        assert bands[:, 0].sum() <= row["edge_pixels"] and (bands[:, 0] > 0).all()
    assert 0.3 < a["range_valid_fraction"].iloc[0] < 1
    text = report_run(runs["middlebury"]).read_text()
    assert "ground-truth-free" in text and "No ground truth" in text
    assert (runs["middlebury"] / "density.md").is_file()
    assert (runs["middlebury"] / "panel.png").stat().st_size > 0
    truth = run_experiment(edges_toml(tmp_path, "edges-truth", pairs["root"] / "middlebury",
                                      "truth"), out=tmp_path / "truth", workers=1, quiet=True)
    t = pd.read_csv(truth / "results.csv", dtype={"method": str})
    assert t["range_valid_fraction"].iloc[0] == pytest.approx(
        np.isfinite(pairs["disparity"]).mean())


def test_corners_on_real_pairs(pairs, tmp_path):
    path = tmp_path / "corners.toml"
    path.write_text(f'include = "corners"\nname = "c"\n[scenes]\nsource = "files"\n'
                    f'dir = "{pairs["root"] / "middlebury"}"\n[pipeline]\nmax_disparity = 32\n'
                    "[cues]\ndiameter = 0.04\nlength = 0.04\n[evaluation]\n"
                    "range_bands = [2.0, 3.0, 4.0, 6.0]\n")
    run = run_experiment(path, out=tmp_path / "run", workers=1, quiet=True)
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    assert (results["corners"] > 0).all()
    for _, row in results.iterrows():
        assert np.array(json.loads(row["density"]))[:, 0].sum() <= row["corners"]
    assert "Corners per m² of surface" in report_run(run).read_text()


@pytest.mark.parametrize("top, tables, match", [
    ('kind = "recognition"', "", r"\[scenes\]\.source: real pairs have no ground truth"),
    ("", '[pipeline]\nbank = "cover"', r"\[pipeline\]\.bank: `cover`"),
    ("", '[pipeline]\nrange_source = "disparity-files"\ndisparity_dir = "{tmp}"\n'
         'export_dir = "{tmp}"', r"\[pipeline\]\.export_dir: real pairs are named"),
])
def test_bad_real_pair_settings_fail_at_load(pairs, tmp_path, top, tables, match):
    path = tmp_path / "x.toml"
    path.write_text(f'include = "dotplane-ci"\nname = "x"\n{top}\n[scenes]\n'
                    f'source = "files"\ndir = "{pairs["root"] / "kitti"}"\n'
                    f"{tables.format(tmp=tmp_path)}\n")
    with pytest.raises(ValueError, match=match):
        load_experiment(path)


def test_real_pairs_have_no_seeds(pairs, tmp_path):
    path = tmp_path / "x.toml"
    path.write_text(f'include = "dotplane-ci"\nname = "x"\n[scenes]\nsource = "files"\n'
                    f'dir = "{tmp_path}"\n')
    with pytest.raises(ValueError, match=r"\[scenes\]\.dir: .* holds neither layout"):
        load_experiment(path)
    path.write_text(path.read_text().replace(str(tmp_path), str(pairs["root"] / "kitti")))
    with pytest.raises(ValueError, match="no seeds to vary"):
        run_experiment(path, seeds=[0, 1], out=tmp_path / "run", workers=1, quiet=True)


def test_missing_and_misshapen_pair_files_are_named(pairs, tmp_path):
    import shutil

    folder = tmp_path / "m"
    shutil.copytree(pairs["root"] / "middlebury", folder)
    (folder / "moto" / "im1.png").unlink()
    with pytest.raises(FileNotFoundError, match=r"moto/im1\.png"):
        pair_specs(folder)
    cv2.imwrite(str(folder / "moto" / "im1.png"), np.zeros((10, 12), np.uint8))
    (spec,) = pair_specs(folder)
    with pytest.raises(ValueError, match=r"im1\.png is 12x10 pixels"):
        load_pair(spec)
    with pytest.raises(ValueError, match="read only with `source` = 'files'"):
        p = tmp_path / "y.toml"
        p.write_text(f'include = "table1-ci"\nname = "y"\n[scenes]\ndir = "{folder}"\n')
        load_experiment(p)
    camera = PinholeCamera(100.0, 100.0, 5.0, 5.0, 10, 10)
    with pytest.raises(ValueError, match="range_m"):
        surface_area_per_pixel(np.ones((4, 4)), camera)
