"""``harness export`` and ``harness score-disparity``: every exported file read back with
an independent reader (OpenCV, and the bytes of the PFM header and rows) and compared with
the frame's arrays exactly; SGBM scored through the files agrees with ``stereo_metrics``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from harness.cli import main
from harness.config import load_experiment
from harness.disparity_scores import score_folder
from harness.export import export_experiment
from rangescale import stereo_metrics
from scenes import frame_cache

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def exported(tmp_path_factory, frame_cache_root):
    """One table1 frame exported in both layouts, and the frame itself."""
    root = tmp_path_factory.mktemp("export")
    toml = root / "one.toml"
    toml.write_text('include = "table1-ci"\nname = "one"\n[scenes]\ncount = 1\n')
    sets = {fmt: export_experiment(toml, format=fmt, out=root / fmt, workers=1,
                                   cache_root=frame_cache_root, quiet=True)
            for fmt in ("middlebury", "kitti")}
    spec = load_experiment(toml).scene_specs()[0]
    frame = frame_cache(frame_cache_root).get(spec)
    return {"toml": toml, "sets": sets, "frame": frame, "spec": spec,
            "root": frame_cache_root}


def imread(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert img is not None, path
    return img


def gamma_u8(image: np.ndarray) -> np.ndarray:
    """The export's image encoding, written out independently of scenes.formats."""
    return np.rint(255.0 * np.clip(image.astype(np.float32), 0, 1) ** (1 / 2.2)).astype(
        np.uint8)


def check_pfm_bytes(path: Path, expected: np.ndarray) -> None:
    """Header ``Pf / W H / -1.0`` and the rows stored bottom to top, little-endian."""
    data = path.read_bytes()
    h, w = expected.shape
    header = f"Pf\n{w} {h}\n-1.0\n".encode()
    assert data.startswith(header)
    rows = np.frombuffer(data[len(header):], "<f4").reshape(h, w)
    assert np.array_equal(rows[0], expected[-1]) and np.array_equal(rows[-1], expected[0])
    assert np.array_equal(imread(path), expected)  # OpenCV's own reader


def test_middlebury_files_read_back_as_the_frame(exported):
    frame, out = exported["frame"], exported["sets"]["middlebury"]
    manifest = json.loads((out / "manifest.json").read_text())
    (entry,) = manifest["frames"]
    folder = out / entry["name"]
    assert entry["name"] == "table1-00-s0" and entry["scene_hash"] == exported[
        "spec"].content_hash()
    hit = np.isfinite(frame.disparity)
    for name, image in (("im0.png", frame.left), ("im1.png", frame.right)):
        img = imread(folder / name)
        assert img.dtype == np.uint8 and np.array_equal(img, gamma_u8(image))
    check_pfm_bytes(folder / "disp0.pfm", np.where(hit, frame.disparity, np.inf))
    check_pfm_bytes(folder / "range0.pfm", np.where(hit, frame.range, np.inf))
    mask = imread(folder / "mask0nocc.png")
    expected = np.where(frame.valid & hit, 255, np.where(hit, 128, 0))
    assert mask.dtype == np.uint8 and np.array_equal(mask, expected)
    assert {0, 128, 255} >= set(np.unique(mask).tolist()) and (mask == 128).any()
    instance = imread(folder / "instance0.png")
    assert instance.dtype == np.uint16
    assert np.array_equal(instance, np.where(hit, frame.instance, 0))
    keys = dict(line.split("=", 1) for line in (folder / "calib.txt").read_text().splitlines())
    rig = frame.rig
    assert keys["cam0"] == keys["cam1"] == (f"[{rig['fx']:g} 0 {rig['cx']:g}; 0 "
                                            f"{rig['fy']:g} {rig['cy']:g}; 0 0 1]")
    assert float(keys["baseline"]) == rig["baseline"] * 1000 and float(keys["doffs"]) == 0
    assert (int(keys["width"]), int(keys["height"])) == (rig["width"], rig["height"])
    assert int(keys["vmin"]) <= np.nanmin(frame.disparity)
    assert np.nanmax(frame.disparity) <= int(keys["vmax"]) < int(keys["ndisp"])
    record = json.loads((folder / "frame.json").read_text())
    assert record["records"] == json.loads(json.dumps(frame.records))
    assert record["spec"] == frame.spec and record["cache_key"] == entry["cache_key"]
    for key in ("config_hash", "code", "seeds", "render_fingerprint", "range_bands"):
        assert key in manifest
    assert manifest["seeds"] == [0] and manifest["complete"]


def test_kitti_files_read_back_as_the_frame(exported):
    frame, out = exported["frame"], exported["sets"]["kitti"]
    hit = np.isfinite(frame.disparity)
    name = "000000"
    for sub, image in (("image_2", frame.left), ("image_3", frame.right)):
        assert np.array_equal(imread(out / sub / f"{name}_10.png"), gamma_u8(image))
    d256 = np.rint(np.nan_to_num(frame.disparity, nan=0.0).astype(np.float64) * 256)
    for sub, where in (("disp_occ_0", hit), ("disp_noc_0", hit & frame.valid)):
        png = imread(out / sub / f"{name}_10.png")
        assert png.dtype == np.uint16
        assert np.array_equal(png, np.where(where, d256, 0).astype(np.uint16))
    objects = imread(out / "obj_map" / f"{name}_10.png")
    record = json.loads((out / "frames" / f"{name}.json").read_text())
    assert objects.dtype == np.uint8 and record["unrepresentable"] == 0
    lut = {int(k): v for k, v in record["obj_map"].items()}
    assert set(np.unique(objects[objects > 0]).tolist()) == set(lut)
    for value, instance_id in lut.items():
        assert np.array_equal(objects == value, hit & (frame.instance == instance_id))
    assert np.array_equal(objects == 0, ~hit | (frame.instance < 2))
    check_pfm_bytes(out / "range_2" / f"{name}_10.pfm", np.where(hit, frame.range, np.inf))
    assert np.array_equal(imread(out / "instance_2" / f"{name}_10.png"),
                          np.where(hit, frame.instance, 0))
    keys = dict(line.split(": ") for line in
                (out / "calib_cam_to_cam" / f"{name}.txt").read_text().splitlines())
    rig = frame.rig
    p2 = np.array(keys["P_rect_02"].split(), float).reshape(3, 4)
    p3 = np.array(keys["P_rect_03"].split(), float).reshape(3, 4)
    k = [[rig["fx"], 0, rig["cx"]], [0, rig["fy"], rig["cy"]], [0, 0, 1]]
    assert np.array_equal(p2[:, :3], k) and np.array_equal(p3[:, :3], k)
    assert p2[0, 3] == 0 and p3[0, 3] == -rig["fx"] * rig["baseline"]
    assert keys["S_rect_02"] == f"{rig['width']} {rig['height']}"


def test_export_resumes_and_refuses_another_set(exported, tmp_path):
    toml, root = exported["toml"], exported["root"]
    out = exported["sets"]["kitti"]
    export_experiment(toml, format="kitti", out=out, workers=1, cache_root=root, quiet=True)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["timings"]["frames_reused"] == 1
    assert manifest["timings"]["frames_written"] == 0
    (out / "disp_noc_0" / "000000_10.png").unlink()  # a frame is complete with every file
    export_experiment(toml, format="kitti", out=out, workers=1, cache_root=root, quiet=True)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["timings"]["frames_written"] == 1
    assert (out / "disp_noc_0" / "000000_10.png").is_file()
    with pytest.raises(ValueError, match="holds another export"):
        export_experiment(toml, format="middlebury", out=out, workers=1, cache_root=root,
                          quiet=True)
    (tmp_path / "junk.txt").write_text("x")
    with pytest.raises(ValueError, match="not empty"):
        export_experiment(toml, format="kitti", out=tmp_path, workers=1, cache_root=root,
                          quiet=True)


@pytest.fixture(scope="module")
def sgbm(exported, tmp_path_factory):
    """SGBM's disparities on both exported sets, by the example script users run."""
    sys.path.insert(0, str(EXAMPLES))
    try:
        import sgbm as example
    finally:
        sys.path.remove(str(EXAMPLES))
    out = {}
    for fmt, folder in exported["sets"].items():
        results = tmp_path_factory.mktemp(f"sgbm-{fmt}")
        assert example.main([str(folder), "--out", str(results)]) == 0
        out[fmt] = results
    return out


def test_sgbm_scored_through_the_files_matches_stereo_metrics(exported, sgbm):
    frame = exported["frame"]
    hit = np.isfinite(frame.disparity)
    # Middlebury: float32 truth and float32 estimates, so the agreement is exact.
    est = cv2.imread(str(sgbm["middlebury"] / "table1-00-s0" / "disp0.pfm"),
                     cv2.IMREAD_UNCHANGED)
    est = np.where(np.isfinite(est), est, np.nan)
    report = score_folder(sgbm["middlebury"], exported["sets"]["middlebury"])
    pooled = report.pooled.set_index("region")
    noc = stereo_metrics(est, frame.disparity, frame.valid & hit)
    every = stereo_metrics(est, frame.disparity, hit)
    assert pooled.loc["noc", "bad2"] == noc.bad2 and pooled.loc["all", "bad2"] == every.bad2
    assert pooled.loc["noc", "bad1"] == noc.bad1
    assert pooled.loc["noc", "density"] == noc.coverage
    assert pooled.loc["noc", "avgerr"] == pytest.approx(noc.mae, rel=1e-12)
    assert pooled.loc["noc", "rms"] == pytest.approx(noc.rmse, rel=1e-12)
    assert 0 < noc.bad2 < 0.2 and 0.5 < noc.coverage < 1  # SGBM did run
    # KITTI: the truth is what the 16-bit files hold; scored on those same arrays.
    png = cv2.imread(str(sgbm["kitti"] / "disp_0" / "000000_10.png"), cv2.IMREAD_UNCHANGED)
    occ = cv2.imread(str(exported["sets"]["kitti"] / "disp_occ_0" / "000000_10.png"),
                     cv2.IMREAD_UNCHANGED)
    noc_png = cv2.imread(str(exported["sets"]["kitti"] / "disp_noc_0" / "000000_10.png"),
                         cv2.IMREAD_UNCHANGED)
    est_k = np.where(png > 0, png / 256.0, np.nan)
    gt_k = np.where(occ > 0, occ / 256.0, np.nan)
    kitti = score_folder(sgbm["kitti"], exported["sets"]["kitti"]).pooled.set_index("region")
    assert kitti.loc["noc", "bad2"] == stereo_metrics(est_k, gt_k, noc_png > 0).bad2
    assert kitti.loc["all", "bad2"] == stereo_metrics(est_k, gt_k, occ > 0).bad2
    # D1 by hand on the same arrays: error > 3 px and > 5 % of the truth.
    fg = cv2.imread(str(exported["sets"]["kitti"] / "obj_map" / "000000_10.png"),
                    cv2.IMREAD_UNCHANGED) > 0
    both = np.isfinite(est_k) & (occ > 0)
    err = np.abs(est_k - gt_k)
    out = both & (err > 3) & (err > 0.05 * gt_k)
    assert kitti.loc["all", "d1_all"] == out.sum() / both.sum()
    assert kitti.loc["all", "d1_fg"] == (out & fg).sum() / (both & fg).sum()
    assert kitti.loc["all", "d1_bg"] == (out & ~fg).sum() / (both & ~fg).sum()


def test_score_disparity_cli_writes_tables_and_names_bad_files(exported, sgbm, tmp_path,
                                                                capsys):
    truth = exported["sets"]["kitti"]
    out = tmp_path / "scores"
    code = main(["score-disparity", str(sgbm["kitti"]), "--truth", str(truth), "--json",
                 str(tmp_path / "s.json"), "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "d1_all" in text and "Per range band" in text
    data = json.loads((tmp_path / "s.json").read_text())
    assert [r["region"] for r in data["pooled"]] == ["all", "noc"]
    assert data["range_bands"] == json.loads((truth / "manifest.json").read_text())[
        "range_bands"]
    assert len(data["objects"]) == 1 and data["objects"][0]["kind"] == "ordnance"
    for name in ("scores.md", "scores.csv", "pooled.csv", "bands.csv", "objects.csv"):
        assert (out / name).stat().st_size > 0
    result = sgbm["kitti"] / "disp_0" / "000000_10.png"
    saved = result.read_bytes()
    try:
        result.unlink()
        assert main(["score-disparity", str(sgbm["kitti"]), "--truth", str(truth)]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "disp_0/000000_10.png" in err
        cv2.imwrite(str(result), np.ones((20, 30), np.uint16))
        assert main(["score-disparity", str(sgbm["kitti"]), "--truth", str(truth)]) == 2
        err = capsys.readouterr().err
        assert "000000_10.png is 30x20 pixels" in err and len(err.strip().splitlines()) == 1
    finally:
        result.write_bytes(saved)


def test_export_cli_is_one_line_on_bad_input(tmp_path, capsys):
    assert main(["export", "table1-ci", "--format", "kitti", "--out", str(tmp_path / "x"),
                 "--seeds", "0-x"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "seeds" in err
    assert main(["export", "tabel1", "--format", "kitti", "--out", str(tmp_path / "x")]) == 2
    assert "did you mean 'table1'" in capsys.readouterr().err


def test_dask_workers_export_the_same_bytes(exported, tmp_path):
    distributed = pytest.importorskip("distributed")
    local = exported["sets"]["kitti"]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        out = export_experiment(exported["toml"], format="kitti", out=tmp_path / "dask",
                                dask=cluster.scheduler_address, cache_root=exported["root"],
                                quiet=True)
    files = sorted(p.relative_to(local) for p in local.rglob("*")
                   if p.is_file() and p.name not in ("manifest.json", ".lock"))
    assert len(files) == 9  # 8 layout files and the frame's record
    for rel in files:
        assert (out / rel).read_bytes() == (local / rel).read_bytes(), rel
